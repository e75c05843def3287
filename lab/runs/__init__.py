"""Runs: the paper's experiments and the ablation sweeps (runners, caches, stored results, their tables and plots)."""
