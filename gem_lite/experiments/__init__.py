"""The paper's tables by one command: cells, running them (one machine or a cluster), the results page."""
