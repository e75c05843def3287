"""Evaluation: the paper's metrics, plausibility measures and their calibration, long-rollout statistics, the
benchmark's targets and the blinded naturalness study."""
