"""Measures a person's eye agrees with: gait or glide, does the motion follow its seed, and can a
small classifier tell it from real motion?

The plausibility measures (``lab.eval.plausibility``) ask whether each frame could be a person:
feet on the floor, no jitter, poses a person takes. They pass a body that slides forward on
still legs. These three ask what a viewer of the motion asks:

**Gait energy** (``gait_energy``): do the limbs move as much as a real person's at the same
speed? Over 2-s windows (1-s apart) of a motion, with q_{t,j} the heading-free, root-relative
position of joint j (``plausibility.heading_free_pose``) and v_t the horizontal pelvis speed
(``plausibility.pelvis_speed``, over 0.5 s):

    pelvis speed  s_w = mean_{t in w} v_t                                  (m/s)
    limb speed    l_w = mean_{t in w} mean_j |q_{t+1,j} - q_{t,j}| fps       (m/s)

The windows are binned by s_w (``SPEED_BINS``); the *gait curve* of a set of motions is the
median l_w in each bin (``gait_curve``; the corpus's is the training subjects'), and a motion's
gait energy in a bin is the median of its l_w there over the corpus's curve at that bin. A
walker whose legs swing scores about 1 at every speed; a glide (the pelvis travelling, the legs
still) scores far below 1 in every bin it moves in.

**Seed response** (``seed_response``): does the motion continue what its seed did? From the
first ``PREFIX_S`` (1 s) of real clips, each rollout's mean pelvis speed and limb speed over the
next 5 s and 10 s are set against the clip's own continuation: the Spearman rank correlation
over clips (1 = the rollouts keep the clips' order: runs stay the fastest, standing the
slowest), and the mean of each per seed category.

**Two-sample classifier test** (``two_sample_test``): a small MLP learns to tell 2-s windows of
a candidate (rollouts) from windows of real motion, on the heading-free joint velocities, the
pelvis's own motion and the window's mean pose (``window_features``); it is trained on some clips and
scored on others (clips never split between the two), and the figure is its balanced accuracy
on the scored clips, with a bootstrap interval over clips. 0.5: it cannot tell; 1: every window
gives itself away. Two controls set the scale (``classifier_controls``): two populations of
real motion of different subjects (what "real but not the training data" costs), and the two
halves of the same clips (the test's floor, about 0.5).

Each measure is calibrated on real motion of the validation subjects (``calibrate_realism``),
as a distribution (median, 10th and 90th percentile over clips), not by its worst clip.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import torch
from torch import nn
from tqdm.auto import tqdm

from ..data import load_corpus
from ..generate import model_fps, rollout
from ..geometry.rotations import rotation_about_z
from ..motion import Motion
from .plausibility import check_motion, heading, heading_free_pose, joints, pelvis_speed

__all__ = [
    "WINDOW_S", "STRIDE_S", "SPEED_BINS", "PREFIX_S", "HORIZONS_S", "RESPONSE_RATIO_RANGE", "MIN_BIN_WINDOWS",
    "window_speeds", "GaitCurve", "gait_curve", "gait_energy", "corpus_gait_curve",
    "SeedResponse", "spearman", "speeds_after", "seed_response", "response_seeds", "respond", "response_summary",
    "window_features", "ClassifierResult", "two_sample_test", "classifier_controls",
    "glide", "slowed", "looped", "pelvis_held",
]

WINDOW_S = 2.0  # seconds a window covers
STRIDE_S = 1.0  # seconds between windows
SPEED_BINS = (0.0, 0.2, 0.4, 0.6, 0.8, 1.0, 1.3, 1.8, 2.5, 4.0)  # m/s: bins of pelvis speed
MIN_BIN_WINDOWS = 5  # a bin needs this many windows of a motion to score it
PREFIX_S = 1.0  # seed response: seconds of real motion given
HORIZONS_S = (5.0, 10.0)  # ... and the continuations compared
RESPONSE_RATIO_RANGE = (0.75, 1.33)  # a continuation keeps its seed's pace: median rollout / real speed
FEATURE_STEP = 3  # the classifier sees every 3rd frame of a window (0.1 s at 30 fps)


# ------------------------------------------------------------------------------- gait
def window_speeds(motion: Motion, window_s: float = WINDOW_S, stride_s: float = STRIDE_S) -> np.ndarray:
    """(W, 2) per window of ``window_s`` seconds, ``stride_s`` apart: (pelvis speed s_w, limb
    speed l_w), m/s (module docstring). A motion shorter than a window has none."""
    check_motion(motion, 2, "window_speeds")
    fps = motion.fps
    w, s = max(1, round(window_s * fps)), max(1, round(stride_s * fps))
    lag = max(1, round(0.5 * fps))
    if len(motion) < w + lag:
        return np.zeros((0, 2))
    v = pelvis_speed(motion)  # (T - lag,)
    q = heading_free_pose(motion)
    limbs = np.linalg.norm(np.diff(q, axis=0), axis=-1).mean(-1) * fps  # (T - 1,)
    starts = np.arange(0, len(v) - w + 1, s)
    return np.stack([[v[a:a + w].mean(), limbs[a:a + w].mean()] for a in starts])


@dataclass(frozen=True)
class GaitCurve:
    """The median limb speed (m/s) in each pelvis-speed bin of a set of motions' windows, and the
    number of windows there. ``limbs[i]`` is NaN where the bin has fewer than ``min_windows``."""

    bins: tuple[float, ...]
    limbs: tuple[float, ...]
    windows: tuple[int, ...]

    def labels(self) -> list[str]:
        return [f"{a:g}-{b:g}" for a, b in zip(self.bins[:-1], self.bins[1:])]


def _bin_of(speeds: np.ndarray, bins: tuple[float, ...]) -> np.ndarray:
    return np.clip(np.digitize(speeds, bins) - 1, -1, len(bins) - 1)


def gait_curve(motions: list[Motion | np.ndarray], bins: tuple[float, ...] = SPEED_BINS,
               min_windows: int = MIN_BIN_WINDOWS) -> GaitCurve:
    """The gait curve of ``motions`` (their windows pooled; module docstring); an item may be a
    motion's ``window_speeds`` already taken."""
    w = [m if isinstance(m, np.ndarray) else window_speeds(m) for m in motions]
    w = np.concatenate(w) if w else np.zeros((0, 2))
    idx = _bin_of(w[:, 0], bins)
    limbs, counts = [], []
    for i in range(len(bins) - 1):
        sel = w[idx == i, 1]
        counts.append(int(len(sel)))
        limbs.append(float(np.median(sel)) if len(sel) >= min_windows else math.nan)
    return GaitCurve(tuple(bins), tuple(limbs), tuple(counts))


def gait_energy(motion: Motion | list[Motion | np.ndarray], curve: GaitCurve,
                min_windows: int = MIN_BIN_WINDOWS) -> dict[str, float]:
    """Per pelvis-speed bin: the median limb speed of the motion's (or motions', pooled) windows
    there over ``curve``'s (the corpus's), NaN where they have fewer than ``min_windows`` windows
    or the curve has none. Keys: the bins' labels ("0.4-0.6", m/s)."""
    mine = gait_curve([motion] if isinstance(motion, Motion) else motion, curve.bins, min_windows)
    return {label: (a / b if not (math.isnan(a) or math.isnan(b) or b <= 0) else math.nan)
            for label, a, b in zip(curve.labels(), mine.limbs, curve.limbs)}


_CURVES: dict[float, GaitCurve] = {}


def corpus_gait_curve(fps: float = 30.0) -> GaitCurve:
    """The gait curve of the corpus's training subjects (cached per process)."""
    if fps not in _CURVES:
        _CURVES[fps] = gait_curve(load_corpus("train", fps=fps))
    return _CURVES[fps]


# ------------------------------------------------------------------------------- seed response
@dataclass
class SeedResponse:
    """One seed clip and its rollout: the mean pelvis and limb speed (m/s) over each horizon
    after the prefix, of the clip's own continuation (``real``) and of the rollout (``rollout``):
    {horizon s: (pelvis, limbs)}."""

    name: str
    category: str
    real: dict[float, tuple[float, float]]
    rollout: dict[float, tuple[float, float]]


def speeds_after(motion: Motion, start_s: float, seconds: float) -> tuple[float, float]:
    """Mean pelvis speed and limb speed (m/s) of ``motion`` from ``start_s`` for ``seconds``."""
    a, b = round(start_s * motion.fps), round((start_s + seconds) * motion.fps)
    part = motion[a:b]
    v = pelvis_speed(part)
    q = heading_free_pose(part)
    return float(v.mean()), float(np.linalg.norm(np.diff(q, axis=0), axis=-1).mean() * part.fps)


def seed_response(model, seeds: list[tuple[Motion, str]], horizons: tuple[float, ...] = HORIZONS_S,
                  prefix_s: float = PREFIX_S, seed: int = 0, progress: bool = False) -> list[SeedResponse]:
    """Roll ``model`` out from the first ``prefix_s`` seconds of each (clip, category) of
    ``seeds`` long enough for the longest horizon, one sample each (noise seed ``seed`` + k for
    the k-th), and measure both continuations (``SeedResponse``)."""
    out = []
    for k, (clip, category) in enumerate(tqdm(response_seeds(seeds, horizons, prefix_s), desc="seed response",
                                              disable=not progress)):
        clip = clip if clip.fps == model_fps(model, clip.fps) else clip.resample(model_fps(model, clip.fps))
        given = clip[: round(prefix_s * clip.fps)]
        generated = rollout(model, given, round(max(horizons) * clip.fps) + 1, seed=seed + k)[0]
        out.append(respond(clip, generated, category, horizons, prefix_s))
    return out


def response_seeds(seeds: list[tuple[Motion, str]], horizons: tuple[float, ...] = HORIZONS_S,
                   prefix_s: float = PREFIX_S) -> list[tuple[Motion, str]]:
    """The (clip, category) pairs of ``seeds`` long enough for the prefix and the longest horizon."""
    return [(m, c) for m, c in seeds if m.duration >= prefix_s + max(horizons) + 0.1]


def respond(clip: Motion, generated: Motion, category: str = "", horizons: tuple[float, ...] = HORIZONS_S,
            prefix_s: float = PREFIX_S) -> SeedResponse:
    """A ``SeedResponse`` of ``generated`` (the prefix of ``clip`` and what followed it) against
    ``clip``'s own continuation."""
    return SeedResponse(clip.name, category, {h: speeds_after(clip, prefix_s, h) for h in horizons},
                        {h: speeds_after(generated, prefix_s, h) for h in horizons})


def spearman(a, b) -> float:
    """Spearman's rank correlation of two sequences (ties get their mean rank); NaN below 3 pairs
    or where one sequence is constant."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    if len(a) < 3:
        return math.nan

    def ranks(x):
        order = np.argsort(x, kind="stable")
        r = np.empty(len(x))
        r[order] = np.arange(len(x), dtype=float)
        for v in np.unique(x):  # ties: their mean rank
            r[x == v] = r[x == v].mean()
        return r

    ra, rb = ranks(a), ranks(b)
    if ra.std() == 0 or rb.std() == 0:
        return math.nan
    return float(np.corrcoef(ra, rb)[0, 1])


def response_summary(responses: list[SeedResponse]) -> dict:
    """Over clips, for each horizon h and quantity q ("pelvis", "limbs"): the Spearman
    correlation of (real, rollout) and the median ratio rollout / real (a rollout that keeps its
    seed's pace scores 1; one that halves every clip's speed keeps their order, Spearman 1, and
    scores 0.5); per category the clips' count and mean real and rollout figures:
    {"spearman": {(h, q): rho}, "ratio": {(h, q): median}, "categories": {cat: {"clips": n,
    (h, q): (real mean, rollout mean)}}}."""
    out = {"spearman": {}, "ratio": {}, "categories": {}}
    horizons = sorted({h for r in responses for h in r.real})
    for h in horizons:
        for i, q in enumerate(("pelvis", "limbs")):
            real, gen = np.array([r.real[h][i] for r in responses]), np.array([r.rollout[h][i] for r in responses])
            out["spearman"][h, q] = spearman(real, gen)
            out["ratio"][h, q] = float(np.median(gen / np.maximum(real, 1e-3))) if len(real) else math.nan
    for cat in sorted({r.category for r in responses}):
        rs = [r for r in responses if r.category == cat]
        row = {"clips": len(rs)}
        for h in horizons:
            for i, q in enumerate(("pelvis", "limbs")):
                row[h, q] = (float(np.mean([r.real[h][i] for r in rs])), float(np.mean([r.rollout[h][i] for r in rs])))
        out["categories"][cat] = row
    return out


# ------------------------------------------------------------------------------- classifier
def window_features(motion: Motion, window_s: float = WINDOW_S, stride_s: float = STRIDE_S,
                    step: int = FEATURE_STEP) -> np.ndarray:
    """(W, D) float32: per window, the velocities of the heading-free joint positions (21 x 3,
    m/s) and the pelvis's own motion in its heading frame (forward and sideways speed, m/s;
    turning rate, rad/s) at every ``step``-th frame, and the window's mean heading-free pose
    (21 x 3, m), flattened.

    Why the pose only once: a person's posture (how they stand, how the retarget fitted them)
    tells subjects apart within a frame, so per-frame positions let the classifier learn who
    moves rather than how; the motion itself is in the velocities."""
    check_motion(motion, 2, "window_features")
    fps = motion.fps
    w, s = max(2, round(window_s * fps)), max(1, round(stride_s * fps))
    if len(motion) < w + 1:
        return np.zeros((0, 0), np.float32)
    q = heading_free_pose(motion)  # (T, 21, 3)
    dq = np.diff(q, axis=0) * fps  # (T-1, 21, 3)
    xy = joints(motion)[:, 0, :2]  # the pelvis, (T, 2)
    psi = np.unwrap(heading(motion))
    d = np.diff(xy, axis=0) * fps
    c, sn = np.cos(psi[:-1]), np.sin(psi[:-1])
    root = np.stack([c * d[:, 0] + sn * d[:, 1], -sn * d[:, 0] + c * d[:, 1], np.diff(psi) * fps], -1)  # (T-1, 3)
    frame = np.concatenate([dq.reshape(len(dq), -1), root], 1)  # (T-1, 66)
    starts = np.arange(0, len(frame) - w + 1, s)
    return np.stack([np.concatenate([frame[a:a + w:step].reshape(-1), q[a:a + w].mean(0).reshape(-1)])
                     for a in starts]).astype(np.float32)


@dataclass
class ClassifierResult:
    """Balanced accuracy of the classifier on the scored clips, its bootstrap interval (over
    clips of each class, ``level``), and the windows it saw."""

    accuracy: float
    low: float
    high: float
    train_windows: tuple[int, int]
    test_windows: tuple[int, int]
    level: float = 0.9
    extra: dict = field(default_factory=dict)

    def __str__(self) -> str:
        return f"{self.accuracy:.3f} ({self.low:.3f}-{self.high:.3f})"


def _windows(motions: list[Motion | np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Stacked window features and, per window, the index of its motion (an item may be a
    motion's ``window_features`` already taken)."""
    feats = [m if isinstance(m, np.ndarray) else window_features(m) for m in motions]
    keep = [(i, f) for i, f in enumerate(feats) if len(f)]
    if not keep:
        return np.zeros((0, 0), np.float32), np.zeros(0, int)
    return np.concatenate([f for _, f in keep]), np.concatenate([np.full(len(f), i) for i, f in keep])


def _balanced_accuracy(pred: np.ndarray, label: np.ndarray) -> float:
    return 0.5 * (float((pred[label == 1] == 1).mean()) + float((pred[label == 0] == 0).mean()))


def two_sample_test(candidate_train: list[Motion | np.ndarray], candidate_test: list[Motion | np.ndarray],
                    real_train: list[Motion | np.ndarray], real_test: list[Motion | np.ndarray], seed: int = 0,
                    epochs: int = 60, hidden: int = 128,
                    n_boot: int = 1000, level: float = 0.9, max_windows: int = 4000) -> ClassifierResult:
    """Train a small MLP to tell windows of ``candidate_train`` from ``real_train`` and score it
    on ``candidate_test`` against ``real_test`` (the four lists must share no clip; an item is a
    motion or its ``window_features``): its balanced accuracy, with a bootstrap interval that
    resamples the scored clips of each class.

    Features: ``window_features``, standardised with the training windows' mean and spread;
    at most ``max_windows`` windows per class and side (evenly thinned). The MLP: D -> hidden ->
    hidden -> 1 (ReLU, dropout 0.2), Adam (lr 1e-3, weight decay 1e-4), each class weighted
    equally, ``epochs`` passes of batches of 256, seeded with ``seed``."""
    (xc, gc), (xr, gr) = _windows(candidate_train), _windows(real_train)
    (yc, hc), (yr, hr) = _windows(candidate_test), _windows(real_test)
    if not all(len(a) for a in (xc, xr, yc, yr)):
        raise ValueError("two_sample_test: every side needs at least one window (motions of >= 2 s)")

    def thin(x, g):
        if len(x) <= max_windows:
            return x, g
        k = np.linspace(0, len(x) - 1, max_windows).round().astype(int)
        return x[k], g[k]

    (xc, gc), (xr, gr), (yc, hc), (yr, hr) = thin(xc, gc), thin(xr, gr), thin(yc, hc), thin(yr, hr)
    x = np.concatenate([xc, xr])
    label = np.concatenate([np.ones(len(xc)), np.zeros(len(xr))]).astype(np.float32)
    mean, std = x.mean(0), x.std(0) + 1e-3
    gen = torch.Generator().manual_seed(seed)
    torch_state = torch.random.get_rng_state()
    torch.manual_seed(seed)
    net = nn.Sequential(nn.Linear(x.shape[1], hidden), nn.ReLU(), nn.Dropout(0.2), nn.Linear(hidden, hidden), nn.ReLU(),
                        nn.Dropout(0.2), nn.Linear(hidden, 1))
    torch.random.set_rng_state(torch_state)
    opt = torch.optim.Adam(net.parameters(), lr=1e-3, weight_decay=1e-4)
    X, Y = torch.from_numpy((x - mean) / std).float(), torch.from_numpy(label)
    weight = torch.where(Y == 1, 0.5 / Y.mean(), 0.5 / (1 - Y.mean()))
    net.train()
    for _ in range(epochs):
        order = torch.randperm(len(X), generator=gen)
        for b in range(0, len(X), 256):
            i = order[b:b + 256]
            loss = nn.functional.binary_cross_entropy_with_logits(net(X[i])[:, 0], Y[i], weight=weight[i])
            opt.zero_grad()
            loss.backward()
            opt.step()
    net.eval()
    with torch.no_grad():
        pc = (net(torch.from_numpy((yc - mean) / std).float())[:, 0] > 0).numpy()
        pr = (net(torch.from_numpy((yr - mean) / std).float())[:, 0] > 0).numpy()
    acc = 0.5 * (float(pc.mean()) + float((~pr).mean()))
    # the bootstrap: resample the scored clips of each class with replacement
    rng = np.random.default_rng(seed)
    clips_c, clips_r = np.unique(hc), np.unique(hr)
    by_c = {g: pc[hc == g] for g in clips_c}
    by_r = {g: ~pr[hr == g] for g in clips_r}
    boot = []
    for _ in range(n_boot):
        a = np.concatenate([by_c[g] for g in rng.choice(clips_c, len(clips_c))])
        b = np.concatenate([by_r[g] for g in rng.choice(clips_r, len(clips_r))])
        boot.append(0.5 * (a.mean() + b.mean()))
    lo, hi = np.quantile(boot, [(1 - level) / 2, (1 + level) / 2])
    return ClassifierResult(acc, float(lo), float(hi), (len(xc), len(xr)), (len(yc), len(yr)), level)


def _split_clips(motions: list[Motion], parts: int = 2) -> list[list[Motion]]:
    """Every ``parts``-th clip into one part (clips stay whole), in the given order."""
    return [motions[i::parts] for i in range(parts)]


def classifier_controls(train: list[Motion], other: list[Motion], seed: int = 0, **kw) -> dict[str, ClassifierResult]:
    """The two controls of the test, on real motion only:

    "other subjects": ``other`` (real clips of subjects not in ``train``, e.g. the validation
    subjects) as the candidate against ``train`` (the training subjects), each split by clip;
    "split halves": the first halves of ``train``'s clips against their second halves, trained on
    every other clip and scored on the rest (about 0.5: the test's floor)."""
    t1, t2 = _split_clips(train)
    o1, o2 = _split_clips(other)
    halves = [m for m in train if m.duration >= 2 * WINDOW_S + 1]
    first = [m[: len(m) // 2] for m in halves]
    second = [m[len(m) // 2:] for m in halves]
    f1, f2 = _split_clips(first)
    s1, s2 = _split_clips(second)
    return {"other subjects": two_sample_test(o1, o2, t1, t2, seed=seed, **kw),
            "split halves": two_sample_test(f1, f2, s1, s2, seed=seed, **kw)}


# ------------------------------------------------------------------------------- bad motion
def glide(motion: Motion, frame: int = 0) -> Motion:
    """The motion's pelvis path under one still pose (frame ``frame``'s, its root turned about
    the vertical with the motion's heading, so the body faces where the person walked): a body
    that slides along the path on still legs."""
    psi = torch.from_numpy(heading(motion)).to(motion.rot.dtype)
    turn = rotation_about_z(psi - psi[frame])  # (T, 3, 3)
    rot = motion.rot[frame].expand(len(motion), -1, -1, -1).clone()
    rot[:, 0] = turn @ motion.rot[frame, 0]
    return Motion(motion.trans.clone(), rot, motion.fps, motion.skeleton, f"{motion.name} glide")


def slowed(motion: Motion, factor: float = 0.5) -> Motion:
    """The motion played at ``factor`` of its speed (every pose kept, each frame shown longer)."""
    fine = motion.resample(motion.fps / factor)  # the same path and poses at 1/factor times the frames
    return Motion(fine.trans, fine.rot, motion.fps, motion.skeleton, f"{motion.name} x{factor:g}")


def looped(motion: Motion, seconds: float = 2.0, length_s: float | None = None) -> Motion:
    """The motion's first ``seconds`` repeated back to back for ``length_s`` seconds (default:
    the motion's duration), each repeat carried on from where the last one ended."""
    n = round(seconds * motion.fps)
    total = round((length_s or motion.duration) * motion.fps)
    seg_t, seg_r = motion.trans[:n], motion.rot[:n]
    step = seg_t[-1] - seg_t[0] + (seg_t[1] - seg_t[0])
    step[2] = 0.0
    reps = -(-total // n)
    trans = torch.cat([seg_t + k * step for k in range(reps)])[:total]
    rot = seg_r.repeat(reps, 1, 1, 1)[:total]
    return Motion(trans, rot, motion.fps, motion.skeleton, f"{motion.name} loop {seconds:g}s")


def pelvis_held(motion: Motion) -> Motion:
    """The motion's poses with the pelvis held where it started (its height kept): a walk on the spot."""
    trans = motion.trans.clone()
    trans[:, :2] = motion.trans[0, :2]
    return Motion(trans, motion.rot.clone(), motion.fps, motion.skeleton, f"{motion.name} held")
