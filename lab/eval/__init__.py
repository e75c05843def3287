"""Evaluation: the paper's metrics, plausibility measures, long-rollout statistics and the benchmark's targets."""
