"""Means with 95 % bootstrap intervals over training seeds and test clips, and verdicts from them.

A figure of a model is a matrix ``values`` (S, C): one row per training seed, one column per test
clip (a figure with no clip axis, e.g. a seed's active latent units, is (S, 1)). Its estimate is
the mean of all entries; its interval comes from a two-level bootstrap: draw S seeds with
replacement, and C clips with replacement, take the mean of that sub-matrix, repeat
``N_BOOT`` times, and read the 2.5th and 97.5th percentiles. A deterministic model (one row)
varies by clips only.

Two models are compared on the *difference* of their means, A - B, bootstrapped the same way
with one draw of clips shared by both (they were scored on the same clips: the comparison is
paired) and each model's seeds drawn on their own (they were trained apart). A claim "A is
lower than B" is

    reproduced    if the whole interval of A - B is below 0,
    contradicted  if the whole interval is above 0,
    undecided     otherwise (the seeds and clips at hand cannot tell them apart).

With 3 seeds, the seed level of the bootstrap has only 10 distinct draws; the intervals are
then a rough guide that errs on the narrow side for seed-to-seed spread (say so where it matters).
"""

from __future__ import annotations

import numpy as np

__all__ = ["N_BOOT", "LEVEL", "Estimate", "estimate", "difference", "verdict", "VERDICTS"]

N_BOOT = 2000
LEVEL = 0.95
VERDICTS = ("reproduced", "contradicted", "undecided")


def _matrix(values, name: str = "values") -> np.ndarray:
    v = np.asarray(values, dtype=np.float64)
    if v.ndim == 1:
        v = v[:, None]
    if v.ndim != 2 or v.size == 0:
        raise ValueError(f"{name}: expected a non-empty (seeds, clips) matrix, got shape {v.shape}")
    if not np.isfinite(v).all():
        raise ValueError(f"{name}: {int((~np.isfinite(v)).sum())} non-finite entries")
    return v


def _boot_means(v: np.ndarray, seeds: np.ndarray, clips: np.ndarray) -> np.ndarray:
    """(n,) means of v[seeds[b]][:, clips[b]] for index draws seeds (n, S), clips (n, C)."""
    # mean over a (seed draw x clip draw) sub-matrix = mean over drawn seeds of each seed's mean over drawn clips
    row_means = v[:, clips].mean(-1)  # (S, n): each seed's mean over each clip draw
    return row_means[seeds, np.arange(seeds.shape[0])[:, None]].mean(-1)


def _draws(rng: np.random.Generator, n_seeds: int, n_clips: int, n_boot: int) -> tuple[np.ndarray, np.ndarray]:
    return rng.integers(0, n_seeds, (n_boot, n_seeds)), rng.integers(0, n_clips, (n_boot, n_clips))


class Estimate(dict):
    """{"mean", "lo", "hi", "seeds", "clips"}: a mean and its bootstrap interval (a dict, for JSON)."""


def estimate(values, n_boot: int = N_BOOT, seed: int = 0, level: float = LEVEL) -> Estimate:
    """Mean of ``values`` (S, C) and its two-level bootstrap interval."""
    v = _matrix(values)
    rng = np.random.default_rng(seed)
    s, c = _draws(rng, *v.shape, n_boot)
    b = _boot_means(v, s, c)
    q = (1 - level) / 2
    return Estimate(mean=float(v.mean()), lo=float(np.quantile(b, q)), hi=float(np.quantile(b, 1 - q)),
                    seeds=int(v.shape[0]), clips=int(v.shape[1]))


def difference(a, b, n_boot: int = N_BOOT, seed: int = 0, level: float = LEVEL) -> Estimate:
    """mean(a) - mean(b) and its interval: clips drawn once for both (paired), seeds apart.
    a (Sa, C), b (Sb, C) scored on the same C clips."""
    va, vb = _matrix(a, "a"), _matrix(b, "b")
    if va.shape[1] != vb.shape[1]:
        raise ValueError(f"difference: a has {va.shape[1]} clips, b {vb.shape[1]}; "
                         "they must be scored on the same clips")
    rng = np.random.default_rng(seed)
    sa, c = _draws(rng, va.shape[0], va.shape[1], n_boot)
    sb = rng.integers(0, vb.shape[0], (n_boot, vb.shape[0]))
    d = _boot_means(va, sa, c) - _boot_means(vb, sb, c)
    q = (1 - level) / 2
    return Estimate(mean=float(va.mean() - vb.mean()), lo=float(np.quantile(d, q)), hi=float(np.quantile(d, 1 - q)),
                    seeds=int(min(va.shape[0], vb.shape[0])), clips=int(va.shape[1]))


def verdict(diff: Estimate, claim: str) -> str:
    """The verdict on "A is ``claim`` than B" ("lower" or "higher") from the interval of A - B."""
    if claim not in ("lower", "higher"):
        raise ValueError(f"verdict: claim must be 'lower' or 'higher', got {claim!r}")
    lo, hi = (diff["lo"], diff["hi"]) if claim == "lower" else (-diff["hi"], -diff["lo"])
    if hi < 0:
        return "reproduced"
    if lo > 0:
        return "contradicted"
    return "undecided"
