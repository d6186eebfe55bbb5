"""Few-shot training of GEM and the baselines: demonstrations -> examples -> trainer -> checkpoint -> agent."""
