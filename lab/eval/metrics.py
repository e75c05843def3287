"""Evaluation metrics of the paper (Sec. 4.3-4.4) and a few for the limitations it names (Sec. 5).

All functions take NumPy arrays or torch tensors and return plain Python floats (or NumPy
arrays where said). Shapes: ``T`` frames, ``D`` features, ``S`` samples, ``J`` joints.

Representation power (Sec. 4.3), on teacher-forced predictions ``pred`` of ``target = x[:, 1:]``
(both (..., T, 135), metres and 6D):

    e_rec  = mean |T^ - T| + mean |Θ^ - Θ|                          (frame-wise L1, Eq. 3)
    e_trec = mean |ΔT^ - ΔT| + mean |ΔΘ^ - ΔΘ|,  Δy_t = y_{t+1} - y_t (time-difference L1)
    -log P = e_rec + λ_ts e_trec + λ_KL L_KL                         (the negative ELBO with the
                                                                       loss weights, no VPoser)

"mean" is over batch, frames and the stream's features, so each stream counts once, as the two
terms of Eq. 3 do. (The paper's numbers satisfy -log P ≈ e_rec + 5 e_trec + KL, e.g. VQ-ACCAD:
0.301 + 5 · 0.005 = 0.326 vs 0.325.)

Motion frequency (Sec. 4.4.1), after Hernandez et al. (ICCV 2019) and their reference code
(``compute_ent_metrics`` in magnux/MotionGAN): for each feature d of a clip x (T, D),

    P_d(f) = |FFT_t(x_{:,d})(f)|² + 1e-8,    p_d(f) = P_d(f) / Σ_f P_d(f)      (all T bins)
    H_d    = -Σ_f p_d(f) log p_d(f)                      (power-spectrum entropy, nats)
    PSER   = mean_d H_d(gen) / mean_d H_d(ref) - 1       (0 best; > 0 noise; < 0 too little
                                                          variation: a frozen pose gives ≈ -1)
    PSKLD  = mean_d KL(p_d(gen) || p_d(ref))             (``pskld``; the one our tables use)
             mean_d KL(p_d(ref) || p_d(gen))             (``pskld_reverse``; reported too)

As in the reference code the mean is **not** removed, so the DC bin is part of the spectrum
(a constant feature has all its power at f = 0). Features that are identically zero in the
reference (e.g. 6D entries of joints the DeepMimic source does not drive, which keep the
identity rotation) have no spectrum to compare against (the +1e-8 would make it uniform, the
maximum entropy); they are left out, see ``active_features``.

Which features. We use the model's own 135-D feature vector (pelvis position + 22 × 6D), the
representation the paper's models predict and the paper's "each feature dimension"; it needs no
forward kinematics and treats every model alike. Joint positions would mix the root rotation into
every joint and double-count the kinematic chain.

Diversity (Sec. 4.4.2): ``diversity`` = standard deviation across S samples generated from the
same initial condition, averaged over frames and features; ``apd`` = average pairwise distance
(Yuan & Kitani, DLow 2020 and later work).

Beyond the paper (its Sec. 5 limitations): ``foot_skating`` (horizontal foot speed while the
foot is on the ground), ``loop_score`` (does a long rollout repeat itself: autocorrelation of the pose velocity at lags
of seconds) and
``freeze_score`` (fraction of time the body stands still).
"""

from __future__ import annotations

import math

import numpy as np
import torch

from ..motion import TRANS_DIM

__all__ = [
    "PREFIXES",
    "prefix_frames",
    "as_float64",
    "e_rec",
    "e_trec",
    "neg_log_p",
    "power_spectrum",
    "ps_entropy",
    "active_features",
    "pser",
    "pskld",
    "pskld_reverse",
    "frequency_metrics",
    "diversity",
    "apd",
    "foot_contacts",
    "foot_skating",
    "autocorrelation",
    "loop_score",
    "motion_energy",
    "freeze_score",
]

PS_EPS = 1e-8  # added to every power-spectrum bin, as in the reference code
ZERO_FEATURE_TOL = 1e-8  # a reference feature with max |x| below this is "identically zero"


def as_float64(x) -> np.ndarray:
    """Tensor or array-like -> float64 NumPy array (a copy for tensors)."""
    if isinstance(x, torch.Tensor):
        x = x.detach().cpu().double().numpy()
    return np.asarray(x, dtype=np.float64)


def _t(x) -> torch.Tensor:
    return x if isinstance(x, torch.Tensor) else torch.as_tensor(np.asarray(x))


def _check_2d(x: np.ndarray, name: str) -> None:
    if x.ndim != 2:
        raise ValueError(f"{name} must be (T, D), got shape {x.shape}")
    if x.shape[0] < 2:
        raise ValueError(f"{name} needs at least 2 frames, got {x.shape[0]}")
    if not np.isfinite(x).all():
        raise ValueError(f"{name} contains NaN or inf")


# --------------------------------------------------------------------------------------------
# Representation power (Sec. 4.3)
# --------------------------------------------------------------------------------------------
def _stream_l1(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """mean |a - b| over the translation stream + the same over the pose stream (Eq. 3)."""
    d = (a - b).abs()
    return d[..., :TRANS_DIM].mean() + d[..., TRANS_DIM:].mean()


def e_rec(pred, target) -> float:
    """Frame-wise reconstruction error, mean |T^ - T| + mean |Θ^ - Θ|.

    Args:
        pred, target: (..., T, 135) features (metres, 6D), e.g. ``model(x).pred`` and ``x[:, 1:]``.
    """
    pred, target = _t(pred), _t(target)
    if pred.shape != target.shape or pred.shape[-1] <= TRANS_DIM:
        raise ValueError(f"e_rec: pred {tuple(pred.shape)} and target {tuple(target.shape)} must match, (..., T, 135)")
    return float(_stream_l1(pred, target))


def e_trec(pred, target) -> float:
    """Time-difference reconstruction error, mean |ΔT^ - ΔT| + mean |ΔΘ^ - ΔΘ|, Δy_t = y_{t+1} - y_t.

    Args:
        pred, target: (..., T, 135) with T >= 2.
    """
    pred, target = _t(pred), _t(target)
    if pred.shape != target.shape or pred.shape[-2] < 2:
        raise ValueError(f"e_trec: pred {tuple(pred.shape)} and target {tuple(target.shape)} must match with T >= 2")
    dp = pred[..., 1:, :] - pred[..., :-1, :]
    dt = target[..., 1:, :] - target[..., :-1, :]
    return float(_stream_l1(dp, dt))


def neg_log_p(e_rec_value: float, e_trec_value: float, kl_value: float, lambda_ts: float = 5.0,
              lambda_kl: float = 1.0) -> float:
    """The paper's -log P: negative ELBO with the loss weights and without the VPoser term.

    -log P = e_rec + λ_ts e_trec + λ_KL L_KL (Sec. 3.3 weights λ_ts = 5, λ_KL = 1). ``kl_value``
    is the model's KL term as it enters the training loss (0 for deterministic models, whose
    -log P the paper leaves blank).
    """
    return float(e_rec_value + lambda_ts * e_trec_value + lambda_kl * kl_value)


# --------------------------------------------------------------------------------------------
# Motion frequency (Sec. 4.4.1)
# --------------------------------------------------------------------------------------------
def power_spectrum(x) -> np.ndarray:
    """Normalised power spectrum per feature: x (T, D) -> p (T, D), each column sums to 1.

    p_d(f) = (|FFT(x_{:,d})(f)|² + 1e-8) / Σ_f (|FFT(x_{:,d})(f)|² + 1e-8), over all T FFT bins
    (positive and negative frequencies, as in the reference code). No mean removal.
    """
    x = as_float64(x)
    _check_2d(x, "power_spectrum input")
    ps = np.abs(np.fft.fft(x, axis=0)) ** 2 + PS_EPS
    return ps / ps.sum(axis=0, keepdims=True)


def ps_entropy(x) -> np.ndarray:
    """Power-spectrum entropy per feature, H_d = -Σ_f p_d(f) log p_d(f) (nats), shape (D,).

    Ranges from ~0 (all power in one bin, e.g. a constant) to log T (flat spectrum: white noise).
    """
    p = power_spectrum(x)
    return -(p * np.log(p)).sum(axis=0)


def active_features(reference, tol: float = ZERO_FEATURE_TOL) -> np.ndarray:
    """Boolean mask (D,) of the reference features that are not identically zero (max |x| > tol)."""
    ref = as_float64(reference)
    _check_2d(ref, "reference")
    return np.abs(ref).max(axis=0) > tol


def _pair(generated, reference, features):
    gen, ref = as_float64(generated), as_float64(reference)
    _check_2d(gen, "generated")
    _check_2d(ref, "reference")
    if gen.shape != ref.shape:
        raise ValueError(
            f"generated {gen.shape} and reference {ref.shape} must have the same (T, D): "
            "the spectra are compared bin by bin"
        )
    mask = active_features(ref) if features is None else np.asarray(features)
    if mask.dtype == bool and not mask.any():
        raise ValueError("reference has no active (non-zero) feature to compare")
    return gen[:, mask], ref[:, mask]


def pser(generated, reference, features=None) -> float:
    """Power-spectrum entropy ratio, mean_d H_d(gen) / mean_d H_d(ref) - 1.

    0 means the same spectral entropy; > 0 a flatter (noisier) spectrum than the reference; < 0
    less variation (a frozen pose gives ≈ -1). ``generated`` and ``reference`` are (T, D) with the
    same T; ``features`` (mask or indices) defaults to ``active_features(reference)``.
    """
    gen, ref = _pair(generated, reference, features)
    return float(ps_entropy(gen).mean() / ps_entropy(ref).mean() - 1.0)


def _kl_spectra(p: np.ndarray, q: np.ndarray) -> float:
    return float((p * np.log(p / q)).sum(axis=0).mean())


def pskld(generated, reference, features=None) -> float:
    """Power-spectrum KL divergence mean_d KL(p_d(gen) || p_d(ref)) (nats; the tables' PSKLD)."""
    gen, ref = _pair(generated, reference, features)
    return _kl_spectra(power_spectrum(gen), power_spectrum(ref))


def pskld_reverse(generated, reference, features=None) -> float:
    """The other direction, mean_d KL(p_d(ref) || p_d(gen)) (nats)."""
    gen, ref = _pair(generated, reference, features)
    return _kl_spectra(power_spectrum(ref), power_spectrum(gen))


def frequency_metrics(generated, reference, features=None) -> dict[str, float]:
    """All three in one pass: {"pser", "pskld", "pskld_reverse"} for (T, D) clips."""
    gen, ref = _pair(generated, reference, features)
    pg, pr = power_spectrum(gen), power_spectrum(ref)
    hg, hr = -(pg * np.log(pg)).sum(0), -(pr * np.log(pr)).sum(0)
    return {
        "pser": float(hg.mean() / hr.mean() - 1.0),
        "pskld": _kl_spectra(pg, pr),
        "pskld_reverse": _kl_spectra(pr, pg),
    }


# --------------------------------------------------------------------------------------------
# Diversity (Sec. 4.4.2)
# --------------------------------------------------------------------------------------------
def _samples(samples) -> np.ndarray:
    s = np.stack([as_float64(m) for m in samples]) if isinstance(samples, (list, tuple)) else as_float64(samples)
    if s.ndim != 3 or s.shape[0] < 2:
        raise ValueError(f"samples must be (S >= 2, T, D), got shape {s.shape}")
    return s


def diversity(samples) -> float:
    """The paper's diversity: std across samples, averaged over frames and features.

    samples: (S, T, D) S >= 2 rollouts from the same initial condition (the paper uses S = 3),
    e.g. 135-D features. Population std (ddof = 0): (1/TD) Σ_{t,d} sqrt((1/S) Σ_s (x_{s,t,d} -
    mean_s x_{s,t,d})²). Units are those of the features (metres / 6D entries mixed).
    """
    return float(_samples(samples).std(axis=0).mean())


def apd(samples, per_frame: bool = True) -> float:
    """Average pairwise distance between S samples, 2/(S(S-1)) Σ_{i<j} dist(x_i, x_j).

    per_frame=True (default): dist = mean_t ||x_{i,t} - x_{j,t}||₂ over each frame's D numbers,
    so clips of different lengths are comparable (units of the features, e.g. metres for joint
    positions flattened to D = 3J). per_frame=False: dist = ||x_i - x_j||₂ of the whole flattened
    sequences, as in DLow's code (grows with sqrt(T)).
    """
    s = _samples(samples)
    S = s.shape[0]
    dists = []
    for i in range(S):
        for j in range(i + 1, S):
            d = s[i] - s[j]
            dists.append(np.linalg.norm(d, axis=-1).mean() if per_frame else np.linalg.norm(d))
    return float(np.mean(dists))


# --------------------------------------------------------------------------------------------
# Beyond the paper (Sec. 5 limitations)
# --------------------------------------------------------------------------------------------
def foot_contacts(foot_heights, ground: float | None = None, threshold: float = 0.03) -> np.ndarray:
    """Boolean (T, F): foot joint f is on the ground at frame t if its height is within
    ``threshold`` metres of the ground.

    Default ground: each joint's own lowest height in the clip (an ankle sits ~5 cm above the
    ball of the foot when the foot is planted, so one common height would miss the ankles).
    """
    h = as_float64(foot_heights)
    if h.ndim != 2:
        raise ValueError(f"foot_heights must be (T, F), got {h.shape}")
    g = h.min(axis=0, keepdims=True) if ground is None else ground
    return h < g + threshold


def foot_skating(joints, fps: float, foot_joints=(7, 8, 10, 11), up_axis: int = 2, ground: float | None = None,
                 threshold: float = 0.03) -> float:
    """Mean horizontal speed (m/s) of the feet while they touch the ground.

    Args:
        joints: (T, J, 3) joint positions in metres (``Motion.joint_positions()``), Z up by default.
        fps: frames per second.
        foot_joints: indices of the foot joints; default SMPL22 ankles (7, 8) and balls (10, 11).
        ground, threshold: see ``foot_contacts``; a step counts if the foot is in contact at both
            of its frames.

    A foot planted on the ground should not move horizontally, so real motion scores a few cm/s;
    a body that glides (e.g. a frozen pose translated at 1 m/s) scores its glide speed. Returns 0
    if no foot ever touches the ground. Pivoting on a foot (spins) also counts: the retargeted
    DeepMimic clips score 0.06-0.9 m/s, so compare models with the data, not with 0.
    """
    p = as_float64(joints)
    if p.ndim != 3 or p.shape[-1] != 3 or p.shape[0] < 2:
        raise ValueError(f"joints must be (T >= 2, J, 3), got {p.shape}")
    feet = p[:, list(foot_joints)]  # (T, F, 3)
    horiz = [a for a in range(3) if a != up_axis]
    contact = foot_contacts(feet[..., up_axis], ground, threshold)
    both = contact[1:] & contact[:-1]
    speed = np.linalg.norm(np.diff(feet[..., horiz], axis=0), axis=-1) * fps  # (T-1, F) m/s
    return float(speed[both].mean()) if both.any() else 0.0


def autocorrelation(x, max_lag: int | None = None) -> np.ndarray:
    """Normalised autocorrelation of a multichannel signal x (T, D) at lags 0..max_lag.

    r(L) = Σ_t <x̃_t, x̃_{t+L}> / sqrt(Σ_t |x̃_t|² · Σ_t |x̃_{t+L}|²), sums over the T - L
    overlapping frames, x̃ = x minus its per-feature mean over the whole clip. r(0) = 1; a signal
    that repeats exactly with period L gives r(L) = 1. Computed with the FFT (O(T log T · D)).
    """
    x = as_float64(x)
    _check_2d(x, "autocorrelation input")
    T = x.shape[0]
    max_lag = T - 2 if max_lag is None else min(max_lag, T - 2)
    xc = x - x.mean(axis=0, keepdims=True)
    n = 1 << int(math.ceil(math.log2(2 * T)))
    F = np.fft.rfft(xc, n=n, axis=0)
    num = np.fft.irfft((F * F.conj()).sum(axis=1), n=n)[: max_lag + 1]
    e = (xc**2).sum(axis=1)
    c = np.concatenate([[0.0], np.cumsum(e)])
    lags = np.arange(max_lag + 1)
    head = c[T - lags]  # Σ_{t < T-L} |x̃_t|²
    tail = c[T] - c[lags]  # Σ_{t >= L} |x̃_t|²
    den = np.sqrt(head * tail)
    return np.where(den > 0, num / np.maximum(den, 1e-300), 0.0)


def loop_score(x, fps: float, min_lag_s: float = 3.0, max_lag_frac: float = 0.5) -> dict[str, float]:
    """Does a long rollout fall into a repeating cycle? Peak autocorrelation of the *velocity* at long lags.

    Args:
        x: (T, D) pose features of a rollout (e.g. ``features[:, 3:]``, the 6D rotations: the
           translation drifts and would dominate).
        fps: frames per second.
        min_lag_s: ignore lags shorter than this (seconds): a gait cycle repeats every ~1 s in
           real motion too; we ask whether whole seconds-long stretches recur.
        max_lag_frac: largest lag, as a fraction of T (long lags have little overlap).

    We correlate the frame-to-frame changes v_t = x_{t+1} - x_t, not x itself: a slowly drifting
    signal (a random walk) is strongly correlated with itself at any lag short against its
    length without ever repeating, while its increments are not; an exact loop repeats both.

    Returns {"score": max_{L >= min_lag} r_v(L) in [-1, 1] (``autocorrelation`` of v),
    "lag_s": the arg-max lag in seconds}. ~1: the rollout repeats itself exactly (the paper's
    "infinite loop"); cyclic real actions (running) also score high, so compare with the data,
    not with 0. A frozen rollout (v = 0) scores 0: that failure is ``freeze_score``'s.
    """
    x = as_float64(x)
    _check_2d(x, "loop_score input")
    v = np.diff(x, axis=0)
    lo, hi = int(round(min_lag_s * fps)), int(max_lag_frac * v.shape[0])
    if hi <= lo or v.shape[0] < 2:
        raise ValueError(f"loop_score: clip of {x.shape[0]} frames too short for lags >= {min_lag_s} s at {fps} fps")
    r = autocorrelation(v, hi)[lo : hi + 1]
    k = int(np.argmax(r))
    return {"score": float(r[k]), "lag_s": (lo + k) / fps}


def motion_energy(joints, fps: float, window_s: float = 1.0) -> np.ndarray:
    """Mean joint speed (m/s) over sliding windows: (T, J, 3) positions -> (T - w,) per window.

    speed_t = mean_j ||p_{t+1,j} - p_{t,j}|| · fps; energy_k = mean of speed_t over the w =
    round(window_s · fps) frames of window k (stride 1).
    """
    p = as_float64(joints)
    if p.ndim != 3 or p.shape[-1] != 3:
        raise ValueError(f"joints must be (T, J, 3), got {p.shape}")
    w = max(1, int(round(window_s * fps)))
    if p.shape[0] <= w:
        raise ValueError(f"motion_energy: {p.shape[0]} frames are not more than one window ({w} frames)")
    speed = np.linalg.norm(np.diff(p, axis=0), axis=-1).mean(axis=1) * fps  # (T-1,)
    c = np.concatenate([[0.0], np.cumsum(speed)])
    return (c[w:] - c[:-w]) / w


def freeze_score(joints, fps: float, window_s: float = 1.0, threshold: float = 0.05) -> float:
    """Fraction of sliding windows in which the body is frozen (mean joint speed < threshold m/s).

    0 for a body that keeps moving, 1 for a rollout that has converged to a still pose. Real
    standing is not perfectly still, but joints of a living person rarely average < 5 cm/s for a
    whole second; a converged RNN produces exactly 0.
    """
    return float((motion_energy(joints, fps, window_s) < threshold).mean())


# ------------------------------------------------------------------ the given prefix
# How much of a real clip a model is given before it continues on its own (Table 2's "1 frame",
# "10 %" and "50 %" columns, and the naturalness study's grey part)
PREFIXES = ("1-frame", "10%", "50%")
_PERCENT = {"10%": 10, "50%": 50}


def prefix_frames(n_frames: int, prefix: str) -> int:
    """How many frames are *given* (grey) for a clip of ``n_frames``: 1, 10 % or 50 % (>= 1).

    Integer arithmetic, so 10 % of 240 is exactly 24.
    """
    if prefix == "1-frame":
        return 1
    if prefix not in _PERCENT:
        raise ValueError(f"unknown prefix {prefix!r}; expected one of {PREFIXES}")
    return max(1, n_frames * _PERCENT[prefix] // 100)
