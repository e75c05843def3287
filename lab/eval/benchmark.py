"""Is it perpetual motion? The benchmark's targets, measured on real data's terms (``make benchmark``).

``benchmarks/perpetual_rollout.py`` is a thin runner over this module: it draws long rollouts at
batch 1 from the first frame of every seed (``benchmark_seeds``: the 154 test-subject clips of
the CMU corpus and the 15 DeepMimic samples), evaluates each one here (``evaluate_rollout``) and
prints the aggregates (``*_summary``) against the targets below. Every threshold is derived from
real motion the model never trained on, or from the training corpus itself, and a test
(``tests/test_evaluation.py``) checks that real motion passes and constructed bad motion (a
frozen pose, identical samples, a trivial predictor) fails.

    target            figure                                                    pass if
    plausibility      per ``lab.eval.plausibility`` measure: the fraction of the     >= 95 % each
                      rollouts (where it applies) within its calibrated
                      threshold
    walking speed     from walking seeds (corpus category "walk"): the median   in the range
                      over rollouts of each rollout's median ``pelvis_speed``
    walking turning   the same of ``turning_rate`` (deg/min)                    in the range
                      range: 10th-90th percentile of the same per-clip figure over the training
                      split's walk clips of >= 5 s (``build_walking_reference``)
    activities        per rollout, the number of distinct corpus categories in  >= 2 in >= 50 %
                      its per-minute timeline (``minute_categories``)           of the rollouts
    divergence        from ``DIVERGENCE_SEEDS`` seeds, 3 samples each: the      median <= 5 s
                      first time the mean pairwise pose distance of the
                      samples exceeds half the median distance between two
                      random real poses (``divergence_time``)
    one-step          teacher-forced one-step prediction on test-subject        model < both
                      windows: ``lab.eval.metrics.e_rec`` and the joint-position     baselines, both
                      error of the model (posterior mean) vs copy-the-last-     figures
                      frame and constant velocity (``one_step_errors``)
    speed             wall time of a rollout at batch 1, scaled: 10 minutes     median <= 5 s
                      in <= 5 s

Why these forms. A per-minute category needs a minute of motion, so the activities target needs
rollouts of >= 2 minutes (otherwise n/a). Its classifier is a nearest neighbour of short windows
(5 heading-free poses over 0.8 s) against the training corpus labelled by category
(``CategoryClassifier``), one query per second; a minute is named by a vote of its 60 queries,
weighted against the corpus's walking majority; its vote exponent is chosen on the validation
split (``lab.eval.calibration.vote_exponent_figures``). The tests check what the target rests
on: real mixed activity shows several categories per ten minutes and a frozen pose one, and a
long real walk is named "walk" in nearly every minute, so a motion that only walks can reach 2
through one misnamed minute (the mean per rollout is the finer figure). Hence the target: >= 2
categories in at least half of the rollouts (real motion passes, a model that settles into one
attractor does not).

Divergence: with q the heading-free pose (``lab.eval.plausibility.heading_free_pose``) and d(q, q') =
sqrt(mean_j |q_j - q'_j|²) (m), samples that have diverged are as far apart as two unrelated
real poses are. Two random training poses of different clips are a median 0.19 m apart; the
threshold is half that (about 0.09 m; for scale, a walker 0.5 s apart from itself: a median
0.12 m). A rollout that ignores its noise never diverges (inf).

Walking: speeds and turning use the plausibility module's definitions (``pelvis_speed``,
``heading``), so a figure means the same on rollouts and on the corpus. The training split's 177
walk clips of >= 5 s give 0.31-0.97 m/s (median speed) and 176-2590 deg/min (turning, a median
1110: many are "walk and turn"); of the test split's 55 such clips 73 % and 87 % fall in those
ranges.

One step: the model and the two trivial predictors are scored on the same targets of the same
windows (``one_step_errors``); the model's prediction is its posterior mean (eps = 0), the
posterior at step t seeing the frames up to t only, so it is a forecast, not a reconstruction.
"""

from __future__ import annotations

import functools
import math
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib
import numpy as np
import torch
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure
from matplotlib.patches import Patch
from scipy.spatial import cKDTree

from ..data import corpus_manifest, list_samples, load_corpus, load_sample
from ..data.corpus import categorize
from ..data.splits import CLIPS
from ..generate import seed_features
from ..motion import Motion
from ..utils import atomic_path
from . import metrics as M
from .plausibility import (
    FPS,
    THRESHOLDS,
    Reference,
    assess,
    corpus_reference,
    heading,
    heading_free_pose,
    pelvis_speed,
)
from .realism import speeds_after

__all__ = [
    "PASS_RATE", "WALK_PERCENTILES", "WALK_MIN_S", "TURN_LAG_S", "MINUTE_S", "POSE_STEP", "WINDOW_POSES",
    "QUERY_STEP_S", "VOTE_EXPONENT", "vote_weights",
    "CATEGORY_MIN", "CATEGORY_FRACTION", "DIVERGENCE_FRACTION", "DIVERGENCE_LIMIT_S",
    "DIVERGENCE_ROLLOUT_S", "DIVERGENCE_SAMPLES", "DIVERGENCE_SEEDS", "SPEED_LIMIT_S", "SPEED_MINUTES",
    "TURN_MIN_SPEED", "SPLITS", "Seed", "deepmimic_category", "benchmark_seeds", "evenly",
    "median_speed", "turning_rate", "per_minute", "minute_bounds", "WalkingReference", "build_walking_reference",
    "window_features", "CategoryClassifier", "build_classifier", "minute_categories", "distinct_categories",
    "pose_distance", "divergence_curve", "divergence_time", "random_pose_distance",
    "one_step_windows", "one_step_errors", "decoder_ceiling", "joint_error",
    "BenchmarkReference", "build_benchmark_reference", "benchmark_reference",
    "RolloutResult", "walking_figures", "evaluate_rollout", "frozen", "replayed",
    "Target", "plausibility_summary", "walking_summary", "timeline_summary", "divergence_summary",
    "one_step_summary", "speed_summary", "benchmark_targets", "overall", "plot_timeline",
    "GAIT_RANGE", "CLASSIFIER_MAX", "CLASSIFIER_MARGIN", "RESPONSE_MIN", "RESPONSE_HORIZON_S", "RUN_SPEED_MIN",
    "RUN_SPEED_S", "ACTIVITY_MIN", "ACTIVE_CATEGORIES", "activity_fraction", "running_speed", "realism_targets",
]

PASS_RATE = 0.95  # every plausibility measure passes in at least this fraction of the rollouts
WALK_PERCENTILES = (10.0, 90.0)  # the walking range: these percentiles of the per-clip figures
WALK_MIN_S = 5.0  # training walk clips at least this long calibrate the walking range
TURN_LAG_S = 1.0  # heading sampled every second: about one stride, so the gait's sway cancels
TURN_MIN_SPEED = 0.1  # m/s: a 1-s step slower than this counts no turning (``turning_rate``)
MINUTE_S = 60.0  # the timeline's bin
POSE_STEP = 6  # the classifier looks at every 6th frame (0.2 s at 30 fps) ...
WINDOW_POSES = 5  # ... and a window is 5 of those poses (0.8 s)
CLASSIFIER_DIMS = 32  # window features are projected on their first 32 principal axes
QUERY_STEP_S = 1.0  # one classifier query per second of a minute
VOTE_EXPONENT = 0.25  # a query labelled c votes N_c^-0.25 (N_c: training windows of c), see CategoryClassifier
CATEGORY_MIN = 2  # the activities target: at least this many distinct categories ...
CATEGORY_FRACTION = 0.5  # ... in at least this fraction of the rollouts
DIVERGENCE_FRACTION = 0.5  # diverged: mean pairwise distance > this x the median random real-pose distance
DIVERGENCE_PAIRS = 20000  # random pose pairs drawn for that median
DIVERGENCE_LIMIT_S = 5.0  # target: the median divergence time at most this
DIVERGENCE_ROLLOUT_S = 10.0  # divergence rollouts last this long (not diverged by then: inf)
DIVERGENCE_SAMPLES = 3
DIVERGENCE_SEEDS = 6  # evenly spaced over the benchmark seeds
SPEED_LIMIT_S = 2.0  # seconds for ...
SPEED_MINUTES = 10.0  # ... this many minutes of rollout at batch 1
# the targets a viewer's eye sets (lab.eval.realism)
GAIT_RANGE = (0.75, 1.33)  # gait energy: the limbs' speed over the corpus's at the same pelvis speed, every bin
CLASSIFIER_MAX = 0.80  # two-sample classifier: balanced accuracy at most this ...
CLASSIFIER_MARGIN = 0.05  # ... and at most this above the real-against-other-subjects control
RESPONSE_MIN = 0.6  # seed response: Spearman of pelvis and of limb speed over the first 5 s
RESPONSE_HORIZON_S = 5.0
RUN_SPEED_MIN = 1.8  # from running seeds: the median pelvis speed (m/s) over ...
RUN_SPEED_S = 3.0  # ... the first seconds after the prefix
ACTIVITY_MIN = 0.20  # of the rollouts' minutes, at least this fraction neither walking nor standing ...
ACTIVE_CATEGORIES = ("run", "jump", "dance", "sport", "acrobatics")  # ... i.e. named one of these


# ------------------------------------------------------------------------------- seeds
@dataclass(frozen=True, eq=False)
class Seed:
    """One benchmark seed: a real clip (``motion``; the rollout starts from its first frame), where
    it comes from ("cmu test" or "deepmimic") and its corpus category ("walk", "run", ...)."""

    name: str
    source: str
    category: str
    motion: Motion = field(repr=False)


def deepmimic_category(name: str) -> str:
    """The corpus category of a DeepMimic sample: ``lab.data.corpus.categorize`` of its label and
    description (walk -> walk, kick -> sport, backflip -> acrobatics, crawl -> everyday, ...)."""
    label, description = CLIPS[name]
    return categorize(f"{label} {description}")


def evenly(items: list, n: int | None) -> list:
    """``n`` items of ``items`` at evenly spaced positions (first and last included); all if n is
    None or >= len(items)."""
    if n is None or n >= len(items):
        return list(items)
    if n < 1:
        raise ValueError(f"evenly: n must be >= 1, got {n}")
    idx = np.unique(np.round(np.linspace(0, len(items) - 1, n)).astype(int))
    return [items[i] for i in idx]


SPLITS = ("val", "test")  # the benchmark's seed sets: choices are made on "val"; "test" is scored once


def benchmark_seeds(fps: float = FPS, max_clips: int | None = None, split: str = "val") -> list[Seed]:
    """The benchmark's seeds, each resampled to ``fps``: every clip of the CMU corpus's ``split``
    subjects (``load_corpus(split)``, in the corpus's order), and with "val" the 15 DeepMimic
    samples after them (motion no model of the lab trains on); ``max_clips``: an evenly spaced
    subset (``evenly``) for a quick look. Every choice of the lab is made on "val"; "test" is
    scored once per shipped model (``benchmarks/perpetual_rollout.py --split test``)."""
    if split not in SPLITS:
        raise ValueError(f"benchmark_seeds: split must be one of {SPLITS}, got {split!r}")
    cat = {c["clip"]: c["category"] for c in corpus_manifest()["clips"]}
    seeds = [Seed(m.name, f"cmu {split}", cat[m.name], m) for m in load_corpus(split, fps=fps)]
    if split == "val":
        for name in list_samples():
            m = load_sample(name)
            seeds.append(Seed(name, "deepmimic", deepmimic_category(name), m if m.fps == fps else m.resample(fps)))
    return evenly(seeds, max_clips)


# ------------------------------------------------------------------------------- walking
def median_speed(motion: Motion) -> float:
    """median_t of ``lab.eval.plausibility.pelvis_speed`` (horizontal pelvis speed over 0.5 s), m/s."""
    return float(np.median(pelvis_speed(motion)))


def turning_rate(motion: Motion, lag_s: float = TURN_LAG_S, min_speed: float = TURN_MIN_SPEED) -> float:
    """How much the body turns while it goes somewhere, degrees per minute: with ψ the root's
    heading (``lab.eval.plausibility.heading``) and xy the pelvis, both sampled every L = round(lag_s ·
    fps) frames (ψ_k, xy_k), and v_k = |xy_{k+1} - xy_k| / lag_s,

        turning = (180/π) · Σ_k |wrap(ψ_{k+1} - ψ_k)| · [v_k >= min_speed] / (K · lag_s) · 60,

    wrap into (-π, π], K steps. Sampling once per second (about one stride) keeps the gait's
    sway of the heading out of it; turning left and right both count; a step in which the pelvis
    moves slower than ``min_speed`` (0.1 m/s, a third of the corpus's slowest walking) counts no
    turning, so a body standing (or floating, crumpled) while its heading wobbles turns 0, as
    does one walking straight. NaN if the motion is shorter than one step."""
    L = max(1, int(round(lag_s * motion.fps)))
    psi = heading(motion)[::L]
    if len(psi) < 2:
        return float("nan")
    xy = motion.trans[::L, :2].double().numpy()
    moving = np.linalg.norm(np.diff(xy, axis=0), axis=1) / (L / motion.fps) >= min_speed
    d = np.angle(np.exp(1j * np.diff(psi)))
    return float(np.degrees((np.abs(d) * moving).sum()) / ((len(psi) - 1) * L / motion.fps) * 60.0)


def minute_bounds(n_frames: int, fps: float, minute_s: float = MINUTE_S) -> list[tuple[int, int]]:
    """[(first, end)) frame ranges of the whole minutes of a motion of ``n_frames`` frames:
    minute i = frames [i · w, (i + 1) · w), w = round(minute_s · fps); the trailing part minute is
    dropped, except that a motion shorter than one minute is one bin (all its frames)."""
    w = int(round(minute_s * fps))
    n = n_frames // w
    return [(0, n_frames)] if n == 0 else [(i * w, (i + 1) * w) for i in range(n)]


def per_minute(motion: Motion, fn, minute_s: float = MINUTE_S) -> list[float]:
    """[fn(minute) for each minute of ``motion``] (``minute_bounds``)."""
    return [float(fn(motion[a:b])) for a, b in minute_bounds(len(motion), motion.fps, minute_s)]


@dataclass(frozen=True)
class WalkingReference:
    """The corpus's walking: speed_range (m/s) and turning_range (deg/min) are the
    ``WALK_PERCENTILES`` of the per-clip ``median_speed`` / ``turning_rate`` of ``clips`` real walk
    clips (``speeds``, ``turning``: the per-clip figures)."""

    speed_range: tuple[float, float]
    turning_range: tuple[float, float]
    clips: int
    speeds: np.ndarray = field(repr=False)
    turning: np.ndarray = field(repr=False)


def build_walking_reference(walk_clips: list[Motion], min_s: float = WALK_MIN_S,
                            percentiles: tuple[float, float] = WALK_PERCENTILES) -> WalkingReference:
    """``WalkingReference`` of the walk clips lasting >= ``min_s`` seconds (shorter clips give
    a median speed of a step or two and no turning to speak of)."""
    clips = [m for m in walk_clips if m.duration >= min_s]
    if not clips:
        raise ValueError(f"build_walking_reference: no walk clip of >= {min_s:g} s")
    s = np.array([median_speed(m) for m in clips])
    t = np.array([turning_rate(m) for m in clips])
    lo, hi = percentiles
    return WalkingReference((float(np.percentile(s, lo)), float(np.percentile(s, hi))),
                            (float(np.percentile(t, lo)), float(np.percentile(t, hi))), len(clips), s, t)


# ------------------------------------------------------------------------------- activities
def _sparse_poses(motion: Motion, step: int = POSE_STEP) -> np.ndarray:
    """(ceil(T / step), 21, 3) heading-free poses of every ``step``-th frame (m): forward
    kinematics of only the frames the classifier looks at."""
    return heading_free_pose(motion[::step])


def window_features(q: np.ndarray, starts: np.ndarray, length: int = WINDOW_POSES) -> np.ndarray:
    """(n, length · 63) windows of poses q (P, 21, 3) m (every ``POSE_STEP``-th frame): row i is
    [q_{s_i}, q_{s_i + 1}, ..., q_{s_i + length - 1}] flattened, s_i = ``starts`` (in poses)."""
    q = q.reshape(len(q), -1)
    starts = np.asarray(starts, dtype=int)
    return np.concatenate([q[starts + o] for o in range(length)], axis=1)


def _window_starts(n_poses: int, step: int, length: int = WINDOW_POSES) -> np.ndarray:
    return np.arange(0, max(0, n_poses - length + 1), step)


@dataclass(frozen=True, eq=False)
class CategoryClassifier:
    """Nearest-neighbour activity classifier. A window is ``WINDOW_POSES`` = 5 heading-free poses
    0.2 s apart (every ``POSE_STEP`` = 6th frame at 30 fps: 0.8 s, ``window_features``, 315-D),
    centred by ``mean`` (D,) and projected on ``basis`` (D, k) (the first k = 32 principal axes
    of the training windows, 91 % of their variance), looked up in ``tree`` (cKDTree of the N
    training windows, one starting at every pose, k-D); a window's category is its nearest
    training window's ``labels[i]``. ``categories``: the label set, in a fixed order (colours,
    ties); ``vote`` (per category): the weight of one window's label in a minute's vote,
    N_c^-``VOTE_EXPONENT`` with N_c the training windows of category c.

    Why the vote weights. The training corpus is mostly walking windows, so a plain majority of
    nearest neighbours names most mixed minutes "walk"; weighting each vote by N_c^-e lets the
    rarer categories through. The exponent e is the one of 0, 0.25, 0.5, 0.75 that names the
    most one-minute bins of the validation clips right while keeping their walking minutes
    "walk" (``lab.eval.calibration.vote_exponent_figures``)."""

    mean: np.ndarray = field(repr=False)
    basis: np.ndarray = field(repr=False)
    tree: cKDTree = field(repr=False)
    labels: np.ndarray = field(repr=False)
    categories: tuple[str, ...]
    fps: float
    vote: dict[str, float] = field(repr=False, default_factory=dict)

    def classify(self, q: np.ndarray, starts: np.ndarray) -> np.ndarray:
        """(n,) category (str) of the windows of poses q (P, 21, 3) (``_sparse_poses``) at ``starts``."""
        if len(starts) == 0:
            return np.array([], dtype=self.labels.dtype)
        _, i = self.tree.query((window_features(q, starts) - self.mean) @ self.basis, k=1)
        return self.labels[i]


def build_classifier(clips: list[Motion], categories: list[str], fps: float = FPS, dims: int = CLASSIFIER_DIMS,
                     vote_exponent: float = VOTE_EXPONENT, poses: list[np.ndarray] | None = None) -> CategoryClassifier:
    """The ``CategoryClassifier`` of real clips (at ``fps``) labelled ``categories`` (one per
    clip): a window starting at every pose (every ``POSE_STEP``-th frame) of each clip, PCA to
    ``dims`` dimensions (SVD of every 3rd window, centred), a KD-tree. ``poses``: the clips'
    ``_sparse_poses`` if already computed."""
    if len(clips) != len(categories) or not clips:
        raise ValueError("build_classifier: one category per clip, at least one clip")
    X, Y = [], []
    for i, (m, c) in enumerate(zip(clips, categories)):
        q = _sparse_poses(m if m.fps == fps else m.resample(fps)) if poses is None else poses[i]
        s = _window_starts(len(q), 1)
        if len(s):
            X.append(window_features(q, s))
            Y += [c] * len(s)
    if not X:
        raise ValueError(f"build_classifier: no clip has {(WINDOW_POSES - 1) * POSE_STEP + 1} frames")
    X = np.concatenate(X)
    mean = X.mean(axis=0)
    _, _, vt = np.linalg.svd(X[::3] - mean, full_matrices=False)
    basis = vt[: min(dims, len(vt))].T
    labels = np.array(Y)
    return CategoryClassifier(mean, basis, cKDTree((X - mean) @ basis), labels, tuple(sorted(set(Y))), float(fps),
                              vote_weights(labels, vote_exponent))


def vote_weights(labels: np.ndarray, exponent: float = VOTE_EXPONENT) -> dict[str, float]:
    """Per category c of the training windows' ``labels`` (N,): N_c^-exponent, the weight of one
    query labelled c in a minute's vote (``CategoryClassifier``)."""
    return {c: float(n) ** -exponent for c, n in Counter(labels.tolist()).items()}


def minute_categories(motion: Motion, classifier: CategoryClassifier, minute_s: float = MINUTE_S,
                      query_step_s: float = QUERY_STEP_S) -> list[str]:
    """The per-minute timeline: for each minute of ``motion`` (``minute_bounds``), with n_c the
    number of its windows (one starting every ``query_step_s`` seconds, ``window_features``)
    whose nearest training window is of category c, the category argmax_c n_c · vote_c
    (``CategoryClassifier``; ties: the first in ``classifier.categories``). The motion is
    resampled to the classifier's fps first; a window may reach past the end of its minute into
    the next (by 0.8 s at most). "" for a minute too short for one window."""
    m = motion if motion.fps == classifier.fps else motion.resample(classifier.fps)
    q = _sparse_poses(m)
    step = max(1, int(round(query_step_s * m.fps / POSE_STEP)))
    out = []
    for a, b in minute_bounds(len(m), m.fps, minute_s):
        first, end = -(-a // POSE_STEP), -(-b // POSE_STEP)  # the poses of frames a .. b-1
        starts = first + np.arange(0, end - first, step)
        labels = classifier.classify(q, starts[starts + WINDOW_POSES <= len(q)])
        if len(labels) == 0:
            out.append("")
            continue
        count = Counter(labels.tolist())
        score = {c: n * classifier.vote.get(c, 1.0) for c, n in count.items()}
        best = max(score.values())
        out.append(next(c for c in classifier.categories if score.get(c, -1.0) == best))
    return out


def distinct_categories(timeline: list[str]) -> int:
    """Number of distinct (non-empty) categories in a timeline."""
    return len({c for c in timeline if c})


# ------------------------------------------------------------------------------- divergence
def pose_distance(qa: np.ndarray, qb: np.ndarray) -> np.ndarray:
    """(T,) d_t = sqrt(mean_j |qa_{t,j} - qb_{t,j}|²), m, of heading-free poses (T, 21, 3)."""
    return np.sqrt(((qa - qb) ** 2).sum(axis=-1).mean(axis=-1))


def divergence_curve(samples: list[Motion]) -> np.ndarray:
    """(T,) mean over the pairs (a, b), a < b, of ``pose_distance`` between the samples'
    heading-free poses at each frame, m (T: the shortest sample). Needs >= 2 samples."""
    if len(samples) < 2:
        raise ValueError("divergence_curve needs at least two samples")
    T = min(len(m) for m in samples)
    q = [heading_free_pose(m[:T]) for m in samples]
    d = [pose_distance(q[a], q[b]) for a in range(len(q)) for b in range(a + 1, len(q))]
    return np.mean(d, axis=0)


def divergence_time(samples: list[Motion], threshold: float) -> float:
    """The first time t (s, frame index / fps; frame 0 is the shared seed frame) at which
    ``divergence_curve`` exceeds ``threshold`` (m); inf if it never does."""
    d = divergence_curve(samples)
    above = np.flatnonzero(d > threshold)
    return float(above[0] / samples[0].fps) if len(above) else float("inf")


def random_pose_distance(poses: list[np.ndarray], pairs: int = DIVERGENCE_PAIRS, seed: int = 0) -> float:
    """Median ``pose_distance`` (m) between ``pairs`` random pairs of real poses taken from two
    different clips; ``poses``: per clip (T_c, 21, 3) heading-free poses. The typical distance
    of two unrelated real poses (CMU training split, every 6th frame: 0.19 m)."""
    lens = np.array([len(p) for p in poses])
    clip = np.repeat(np.arange(len(poses)), lens)
    P = np.concatenate(poses)
    rng = np.random.default_rng(seed)
    a, b = rng.integers(0, len(P), pairs), rng.integers(0, len(P), pairs)
    keep = clip[a] != clip[b]
    if not keep.any():
        raise ValueError("random_pose_distance needs poses of at least two clips")
    return float(np.median(pose_distance(P[a[keep]], P[b[keep]])))


# ------------------------------------------------------------------------------- one step
def one_step_windows(model, clips: list[Motion], length: int | None = None,
                     max_windows: int | None = None) -> torch.Tensor:
    """(B, L, 135) teacher-forcing windows in the model's own input space: each clip (resampled
    to the model's fps) is cut into non-overlapping windows of L frames (default: the model's
    training ``seq_len``, else 32), and each window is taken into the model's space at its first
    frame exactly as ``rollout`` takes a seed (``lab.generate.seed_features``: the canonical
    frame, plus the floor height where the model was trained with it). ``max_windows``: evenly
    spaced subset."""

    tc = (getattr(model, "checkpoint_info", None) or {}).get("train_config") or {}
    fps = float(tc.get("fps", FPS))
    L = int(length or tc.get("seq_len", 32))
    if L < 3:
        raise ValueError(f"one_step_windows: windows need >= 3 frames (constant velocity), got {L}")
    out = []
    for m in clips:
        m = m.to(torch.float32)
        m = m if m.fps == fps else m.resample(fps)
        for a in range(0, len(m) - L + 1, L):
            f, _, _ = seed_features(model, m[a : a + L])
            out.append(f.float())
    if not out:
        raise ValueError(f"one_step_windows: no clip has {L} frames")
    return torch.stack(evenly(out, max_windows))


def joint_error(pred: torch.Tensor, target: torch.Tensor) -> float:
    """Mean joint-position error, metres: mean over windows, frames and the 22 joints of
    |FK(pred) - FK(target)|, with FK the SMPL22 forward kinematics of (..., 135) features
    (``Motion.from_features(...).joint_positions()``; 6D by Gram-Schmidt)."""
    p = Motion.from_features(pred.reshape(-1, pred.shape[-1]).float(), FPS).joint_positions()
    t = Motion.from_features(target.reshape(-1, target.shape[-1]).float(), FPS).joint_positions()
    return float((p - t).norm(dim=-1).mean())


@torch.no_grad()
def one_step_errors(model, windows: torch.Tensor) -> dict[str, dict[str, float]]:
    """Teacher-forced one-step prediction on ``windows`` x (B, L, 135) (``one_step_windows``):

        model              x^_{t+1} = model.predict(x, eps = 0)[:, t]   (the mean of what the
                           generator would draw from the past x_{1:t}: the paper's posterior
                           q(z_{t+1} | x_{1:t}), or the prior for a posterior that sees x_{t+1})
        copy last frame    x^_{t+1} = x_t
        constant velocity  x^_{t+1} = 2 x_t - x_{t-1}     (features, 6D extrapolated linearly)

    each scored on the same targets x_{t+1}, t = 1..L-2 (the first step, which has no velocity,
    is left out for all three), by ``lab.eval.metrics.e_rec`` (the paper's Eq. 3 / Table 2 figure,
    computed as ``lab.runs.experiments.evaluate_representation`` computes it per window, except with eps = 0
    instead of 3 random draws) and ``joint_error`` (m). Returns {predictor: {"e_rec", "joint_m"}}.
    """
    model.eval()
    x = windows.to(next(model.parameters()).dtype)
    nd = getattr(model, "noise_dim", 0)
    eps = torch.zeros(x.shape[0], x.shape[1] - 1, nd, dtype=x.dtype) if nd else None
    pred = model.predict(x, eps=eps)[:, 1:]  # predictions of frames 2..L-1
    target = x[:, 2:]
    preds = {"model": pred, "copy last frame": x[:, 1:-1], "constant velocity": 2 * x[:, 1:-1] - x[:, :-2]}
    return {k: {"e_rec": M.e_rec(p, target), "joint_m": joint_error(p, target)} for k, p in preds.items()}


@torch.no_grad()
def decoder_ceiling(model, windows: torch.Tensor) -> dict[str, float] | None:
    """What the decoder makes of the best code there is: {"e_rec", "joint_m"} as in
    ``one_step_errors``, of the prediction decoded from the posterior's mean code where the
    posterior sees the frame it predicts (``VRNNConfig.posterior_sees_next``), i.e. given the
    true next frame's own code; None for a model without such a posterior. No forecast of z can
    do better than this with the same decoder, so a model whose ceiling is above constant
    velocity's error cannot pass the one-step target, whatever its prior."""
    if not getattr(getattr(model, "config", None), "posterior_sees_next", False):
        return None
    model.eval()
    x = windows.to(next(model.parameters()).dtype)
    pred = model(x, eps=torch.zeros(x.shape[0], x.shape[1] - 1, model.noise_dim, dtype=x.dtype)).pred[:, 1:]
    return {"e_rec": M.e_rec(pred, x[:, 2:]), "joint_m": joint_error(pred, x[:, 2:])}


# ------------------------------------------------------------------------------- reference
@dataclass(frozen=True, eq=False)
class BenchmarkReference:
    """Everything the benchmark compares with: ``plausibility`` (``lab.eval.plausibility.Reference``),
    ``classifier`` (``CategoryClassifier`` of the training split), ``walking``
    (``WalkingReference`` of its walk clips), ``pose_median`` (m, ``random_pose_distance`` of
    its poses) and ``divergence_threshold`` = ``DIVERGENCE_FRACTION`` x pose_median (m)."""

    plausibility: Reference = field(repr=False)
    classifier: CategoryClassifier = field(repr=False)
    walking: WalkingReference
    pose_median: float
    divergence_threshold: float
    fps: float


def build_benchmark_reference(train: list[Motion], categories: list[str], plausibility: Reference,
                              fps: float = FPS) -> BenchmarkReference:
    """``BenchmarkReference`` of real training clips ``train`` (their ``categories``)."""
    train = [m if m.fps == fps else m.resample(fps) for m in train]
    walking = build_walking_reference([m for m, c in zip(train, categories) if c == "walk"])
    poses = [_sparse_poses(m) for m in train]
    med = random_pose_distance(poses)
    return BenchmarkReference(plausibility, build_classifier(train, categories, fps, poses=poses), walking, med,
                              DIVERGENCE_FRACTION * med, float(fps))


def benchmark_reference(fps: float = FPS) -> BenchmarkReference:
    """The ``BenchmarkReference`` of the CMU corpus's training split (with
    ``lab.eval.plausibility.corpus_reference``). Built once per process (seconds) and cached, one
    object for every spelling of the same fps."""
    return _benchmark_reference(float(fps))


@functools.lru_cache(maxsize=2)
def _benchmark_reference(fps: float) -> BenchmarkReference:
    cat = {c["clip"]: c["category"] for c in corpus_manifest()["clips"]}
    train = load_corpus("train", fps=fps)
    return build_benchmark_reference(train, [cat[m.name] for m in train], corpus_reference(fps), fps)


# ------------------------------------------------------------------------------- one rollout
@dataclass
class RolloutResult:
    """The figures of one rollout (a few hundred numbers; the motion itself is not kept).

    measures: {plausibility measure: (value, applies, passed)}; median_speed (m/s), turning
    (deg/min), minute_speeds / minute_turning (per minute, ``per_minute``), timeline (per-minute
    category), wall_s (seconds the rollout took, NaN if not timed), frames, fps."""

    name: str
    category: str
    seconds: float
    measures: dict[str, tuple[float, bool, bool]]
    median_speed: float
    turning: float
    minute_speeds: list[float]
    minute_turning: list[float]
    timeline: list[str]
    wall_s: float = float("nan")

    @property
    def plausible(self) -> bool:
        return all(p for _, a, p in self.measures.values() if a)


def walking_figures(motion: Motion, category: str = "walk") -> RolloutResult:
    """A ``RolloutResult`` with the walking figures of ``evaluate_rollout`` only (median speed,
    turning, both per minute; no plausibility verdict, no timeline): for real walking to compare
    with, at no forward-kinematics cost."""
    return RolloutResult(motion.name, category, motion.duration, {}, median_speed(motion), turning_rate(motion),
                         per_minute(motion, median_speed), per_minute(motion, turning_rate), [])


def evaluate_rollout(motion: Motion, category: str, reference: BenchmarkReference | None = None,
                     wall_s: float = float("nan")) -> RolloutResult:
    """All per-rollout figures of ``motion`` (any fps; resampled to the reference's): the
    plausibility verdict (``lab.eval.plausibility.assess``), ``median_speed``, ``turning_rate``,
    both per minute, and the ``minute_categories`` timeline. ``category``: the seed's."""
    ref = benchmark_reference() if reference is None else reference
    m = motion if motion.fps == ref.fps else motion.resample(ref.fps)
    v = assess(m, ref.plausibility)
    measures = {n: (float(r.value), bool(r.applies), bool(r.passed)) for n, r in v.measures.items()}
    if not measures["finite"][2]:
        nan = float("nan")
        return RolloutResult(motion.name, category, m.duration, measures, nan, nan, [], [], [], wall_s)
    r = walking_figures(m, category)
    r.name, r.measures, r.timeline, r.wall_s = motion.name, measures, minute_categories(m, ref.classifier), wall_s
    return r


def frozen(clip: Motion, n_frames: int, name: str = "frozen") -> Motion:
    """``clip``'s first frame held for ``n_frames`` frames (a trivial baseline that must fail)."""
    return Motion(clip.trans[:1].repeat(n_frames, 1), clip.rot[:1].repeat(n_frames, 1, 1, 1), clip.fps,
                  clip.skeleton, name)


def replayed(clip: Motion, n_frames: int, name: str = "replayed") -> Motion:
    """``clip`` played over and over for ``n_frames`` frames, each repeat moved horizontally by
    the clip's net displacement (plus one frame's step) so the pelvis does not jump back."""
    k = -(-n_frames // len(clip))
    step = clip.trans[-1] - clip.trans[0] + (clip.trans[1] - clip.trans[0]) if len(clip) > 1 else clip.trans[0] * 0
    step[2] = 0
    trans = torch.cat([clip.trans + i * step for i in range(k)])[:n_frames]
    return Motion(trans, clip.rot.repeat(k, 1, 1, 1)[:n_frames], clip.fps, clip.skeleton, name)


# ------------------------------------------------------------------------------- aggregation
@dataclass
class Target:
    """One line of the benchmark's verdict: ``figure`` (formatted) against ``threshold``
    (formatted); ``passed`` True / False, or None where it does not apply (``note`` says why)."""

    name: str
    figure: str
    threshold: str
    passed: bool | None
    note: str = ""

    @property
    def status(self) -> str:
        return "n/a" if self.passed is None else ("PASS" if self.passed else "FAIL")


def plausibility_summary(results: list[RolloutResult], pass_rate: float = PASS_RATE) -> list[dict]:
    """Per plausibility measure (``THRESHOLDS`` order): {"measure", "threshold" (text), "applies"
    (rollouts it applies to), "passed" (of those, how many pass), "rate" (passed / applies, NaN
    if none), "median" (median value over those rollouts), "target" (rate >= ``pass_rate``; None
    if it applies to none)}."""
    rows = []
    for name, th in THRESHOLDS.items():
        vals = [r.measures[name] for r in results if name in r.measures and r.measures[name][1]]
        n, k = len(vals), sum(p for _, _, p in vals)
        rate = k / n if n else float("nan")
        rows.append({"measure": name, "threshold": f"{th.op} {th.value:g} {th.unit}".rstrip(), "applies": n,
                     "passed": k, "rate": rate,
                     "median": float(np.median([v for v, _, _ in vals])) if n else float("nan"),
                     "target": (rate >= pass_rate) if n else None})
    return rows


def _in(x: float, lo_hi: tuple[float, float]) -> bool:
    return bool(lo_hi[0] <= x <= lo_hi[1])


def walking_summary(results: list[RolloutResult], walking: WalkingReference) -> dict:
    """Over the rollouts from walking seeds (category "walk"): n, the median over them of their
    ``median_speed`` and ``turning_rate``, the fraction of rollouts with each in the corpus's
    range, "minutes_in": the fraction of their minutes whose median speed is in the range (the
    test split's 12 minutes of real walking, back to back: 58 %; it has slow and sneaking
    walks), and the targets (the medians in range; None if there is no walking seed). A
    rollout that is not finite counts as out of range."""
    n = len([r for r in results if r.category == "walk"])
    w = [r for r in results if r.category == "walk" and np.isfinite(r.median_speed)]
    if not w:
        nan = float("nan")
        return {"n": n, "speed": nan, "turning": nan, "speed_in": nan, "turning_in": nan, "minutes_in": nan,
                "speed_target": None if not n else False, "turning_target": None if not n else False}
    s = float(np.median([r.median_speed for r in w]))
    t = float(np.nanmedian([r.turning for r in w]))
    minutes = [_in(v, walking.speed_range) for r in w for v in r.minute_speeds]
    return {"n": n, "speed": s, "turning": t,
            "speed_in": sum(_in(r.median_speed, walking.speed_range) for r in w) / n,
            "turning_in": sum(_in(r.turning, walking.turning_range) for r in w) / n,
            "minutes_in": float(np.mean(minutes)) if minutes else float("nan"),
            "speed_target": _in(s, walking.speed_range), "turning_target": _in(t, walking.turning_range)}


def timeline_summary(results: list[RolloutResult], min_categories: int = CATEGORY_MIN,
                     fraction: float = CATEGORY_FRACTION) -> dict:
    """Over the rollouts: n, minutes per timeline (the shortest), the mean number of distinct
    categories per rollout, the fraction with >= ``min_categories``, the minutes per category
    (Counter, all rollouts), and the target (fraction >= ``fraction``; None if the rollouts have
    fewer than ``min_categories`` minutes: one minute cannot show two activities)."""
    t = [r.timeline for r in results if r.timeline]
    if not t:
        return {"n": 0, "minutes": 0, "mean": float("nan"), "fraction": float("nan"), "minutes_by": Counter(),
                "target": None}
    k = [distinct_categories(x) for x in t]
    minutes = min(len(x) for x in t)
    frac = sum(v >= min_categories for v in k) / len(t)
    return {"n": len(t), "minutes": minutes, "mean": float(np.mean(k)), "fraction": frac,
            "minutes_by": Counter(c for x in t for c in x if c),
            "target": (frac >= fraction) if minutes >= min_categories else None}


def divergence_summary(times: list[float], limit_s: float = DIVERGENCE_LIMIT_S) -> dict:
    """Over the divergence times (s, inf = never): n, median, fraction <= ``limit_s``, target
    (median <= limit_s)."""
    if not times:
        return {"n": 0, "median": float("nan"), "fraction": float("nan"), "target": None}
    med = float(np.median(times))
    return {"n": len(times), "median": med, "fraction": sum(t <= limit_s for t in times) / len(times),
            "target": bool(med <= limit_s)}


def one_step_summary(errors: dict[str, dict[str, float]]) -> dict:
    """From ``one_step_errors``: per figure ("e_rec", "joint_m") whether the model is below both
    trivial predictors; "target": both are."""
    base = [k for k in errors if k != "model"]
    out = {f: all(errors["model"][f] < errors[b][f] for b in base) for f in ("e_rec", "joint_m")}
    out["target"] = out["e_rec"] and out["joint_m"]
    return out


def speed_summary(wall_s: list[float], minutes: float, limit_s: float = SPEED_LIMIT_S,
                  per_minutes: float = SPEED_MINUTES) -> dict:
    """Rollout wall times (s, batch 1) of ``minutes``-long rollouts: the limit scaled to their
    length (limit_s · minutes / per_minutes), median and max, fraction within the limit, target
    (median within it)."""
    limit = limit_s * minutes / per_minutes
    if not wall_s:
        return {"limit": limit, "median": float("nan"), "max": float("nan"), "fraction": float("nan"), "target": None}
    med = float(np.median(wall_s))
    return {"limit": limit, "median": med, "max": float(np.max(wall_s)),
            "fraction": sum(s <= limit for s in wall_s) / len(wall_s), "target": bool(med <= limit)}


def benchmark_targets(plausibility: list[dict], walking: dict, walking_ref: WalkingReference, timeline: dict,
                      divergence: dict, one_step: dict[str, dict[str, float]], speed: dict,
                      minutes: float) -> list[Target]:
    """The benchmark's verdict lines, in order: one per plausibility measure
    (``plausibility_summary``), walking speed and turning (``walking_summary`` against
    ``walking_ref``), activities (``timeline_summary``), divergence (``divergence_summary``),
    one-step e_rec and joint error (``one_step_errors``: below both trivial predictors) and speed
    (``speed_summary`` of ``minutes``-long rollouts)."""
    def f(x, nd=3):
        return "-" if x is None or not math.isfinite(x) else f"{x:.{nd}g}"

    sr, tr = walking_ref.speed_range, walking_ref.turning_range
    base = {k: v for k, v in one_step.items() if k != "model"}
    below = one_step_summary(one_step)
    out = [Target(f"plausibility: {r['measure']}", "n/a" if not r["applies"] else f"{r['rate']:.0%}",
                  f">= {PASS_RATE:.0%} of rollouts", r["target"]) for r in plausibility]
    out += [
        Target("walking speed (median, m/s)", f(walking["speed"]), f"{sr[0]:.2f}-{sr[1]:.2f}", walking["speed_target"]),
        Target("walking turning (median, deg/min)", f(walking["turning"], 4), f"{tr[0]:.0f}-{tr[1]:.0f}",
               walking["turning_target"]),
        Target(f"activities (rollouts with >= {CATEGORY_MIN} categories)", f(100 * timeline["fraction"]) + "%",
               f">= {CATEGORY_FRACTION:.0%}", timeline["target"]),
        Target("divergence (median time, s)", f(divergence["median"]), f"<= {DIVERGENCE_LIMIT_S:g} s",
               divergence["target"]),
        Target("one-step e_rec: model < both baselines", f"{one_step['model']['e_rec']:.4f}",
               f"< {min(v['e_rec'] for v in base.values()):.4f}", below["e_rec"]),
        Target("one-step joint error: model < both baselines", f"{one_step['model']['joint_m']:.4f} m",
               f"< {min(v['joint_m'] for v in base.values()):.4f} m", below["joint_m"]),
        Target(f"speed ({minutes:g} min at batch 1, median, s)", f(speed["median"]), f"<= {speed['limit']:g} s",
               speed["target"]),
    ]
    return out


def activity_fraction(results: list[RolloutResult]) -> float:
    """Of all the rollouts' minutes, the fraction named one of ``ACTIVE_CATEGORIES`` by the
    per-minute classifier (neither walking nor standing); NaN without a minute."""
    minutes = [c for r in results for c in r.timeline if c]
    return sum(c in ACTIVE_CATEGORIES for c in minutes) / len(minutes) if minutes else float("nan")


def running_speed(generated: list[Motion], prefix_s: float, seconds: float = RUN_SPEED_S) -> float:
    """The median over ``generated`` (rollouts from running seeds, each holding its prefix) of
    each one's mean pelvis speed over the ``seconds`` after its ``prefix_s``-second prefix (m/s);
    NaN without one."""
    return float(np.median([speeds_after(g, prefix_s, seconds)[0] for g in generated])) if generated else float("nan")


def realism_targets(gait: dict[str, float], classifier, control, response: dict, run_speed: float,
                    activities: float) -> list[Target]:
    """The verdict lines of ``lab.eval.realism``'s measures: gait energy in every pelvis-speed bin
    with data within ``GAIT_RANGE``; the two-sample classifier's balanced accuracy at most
    ``CLASSIFIER_MAX`` and within ``CLASSIFIER_MARGIN`` of the real-against-other-subjects
    ``control`` (both ``ClassifierResult``); the seed response's Spearman (``response_summary``)
    of pelvis and limb speed over ``RESPONSE_HORIZON_S`` at least ``RESPONSE_MIN``; from
    running seeds ``run_speed`` at least ``RUN_SPEED_MIN``; ``activities`` (``activity_fraction``)
    at least ``ACTIVITY_MIN``."""
    def f(x, nd=3):
        return "-" if x is None or not math.isfinite(x) else f"{x:.{nd}g}"

    scored = {k: v for k, v in gait.items() if math.isfinite(v)}
    worst = max(scored.values(), key=lambda v: abs(math.log(v)) if v > 0 else math.inf) if scored else math.nan
    gait_ok = bool(scored) and all(_in(v, GAIT_RANGE) for v in scored.values())
    h = RESPONSE_HORIZON_S
    rho_p, rho_l = response["spearman"].get((h, "pelvis"), math.nan), response["spearman"].get((h, "limbs"), math.nan)
    return [
        Target("gait energy (the bin farthest from 1)", f(worst),
               f"{GAIT_RANGE[0]:g}-{GAIT_RANGE[1]:g} in every bin", gait_ok if scored else None,
               ", ".join(f"{k} m/s {v:.2f}" for k, v in scored.items())),
        Target("two-sample classifier (balanced accuracy)", str(classifier),
               f"<= {CLASSIFIER_MAX:g} and <= control {control.accuracy:.3f} + {CLASSIFIER_MARGIN:g}",
               bool(classifier.accuracy <= min(CLASSIFIER_MAX, control.accuracy + CLASSIFIER_MARGIN))),
        Target(f"seed response: pelvis speed, first {h:g} s (Spearman)", f(rho_p), f">= {RESPONSE_MIN:g}",
               None if math.isnan(rho_p) else bool(rho_p >= RESPONSE_MIN)),
        Target(f"seed response: limb speed, first {h:g} s (Spearman)", f(rho_l), f">= {RESPONSE_MIN:g}",
               None if math.isnan(rho_l) else bool(rho_l >= RESPONSE_MIN)),
        Target(f"running seeds: median speed, first {RUN_SPEED_S:g} s (m/s)", f(run_speed), f">= {RUN_SPEED_MIN:g}",
               None if math.isnan(run_speed) else bool(run_speed >= RUN_SPEED_MIN)),
        Target("minutes neither walking nor standing", f(100 * activities) + "%", f">= {ACTIVITY_MIN:.0%}",
               None if math.isnan(activities) else bool(activities >= ACTIVITY_MIN)),
    ]


def overall(targets: list[Target]) -> bool:
    """PASS only if every target applies and passes (an n/a target was not measured: not a pass)."""
    return bool(targets) and all(t.passed is True for t in targets)


# ------------------------------------------------------------------------------- figure
def plot_timeline(results: list[RolloutResult], path: str | Path, categories: tuple[str, ...] | None = None,
                  title: str = "") -> Path:
    """Write the rollouts x minutes timeline (one row per rollout, one cell per minute, coloured
    by ``minute_categories``) as an image at ``path`` (format from the extension), atomically."""
    # a bare Figure (no pyplot): the caller's backend and open figures stay as they were

    rows = [r for r in results if r.timeline]
    if not rows:
        raise ValueError("plot_timeline: no rollout with a timeline")
    cats = list(categories) if categories else sorted({c for r in rows for c in r.timeline if c})
    cats += sorted({c for r in rows for c in r.timeline if c and c not in cats})
    width = max(len(r.timeline) for r in rows)
    grid = np.full((len(rows), width), np.nan)
    for i, r in enumerate(rows):
        for j, c in enumerate(r.timeline):
            if c:
                grid[i, j] = cats.index(c)
    colours = matplotlib.colormaps["tab10"].colors
    cmap = ListedColormap([colours[i % len(colours)] for i in range(len(cats))]).with_extremes(bad="white")
    fig = Figure(figsize=(max(6.0, 3.5 + 0.45 * width), 1.8 + 0.14 * len(rows)))
    ax = fig.subplots()
    ax.imshow(np.ma.masked_invalid(grid), aspect="auto", interpolation="nearest", cmap=cmap,
              vmin=-0.5, vmax=len(cats) - 0.5, extent=(0, width, len(rows), 0))
    ax.set_xticks(np.arange(width) + 0.5, [str(j + 1) for j in range(width)])
    ax.set_xlabel("minute")
    ax.set_ylabel("rollout")
    if len(rows) <= 40:
        ax.set_yticks(np.arange(len(rows)) + 0.5, [f"{r.name} ({r.category})" for r in rows], fontsize=6)
    ax.legend(handles=[Patch(color=cmap(i), label=c) for i, c in enumerate(cats)], loc="upper left",
              bbox_to_anchor=(1.01, 1), fontsize=7, frameon=False)
    ax.set_title(title or "nearest corpus category per minute", fontsize=9)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=120)
    return path
