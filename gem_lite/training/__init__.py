"""Few-shot training of GEM and the baselines (step 4 of the kit; this package is growing)."""
