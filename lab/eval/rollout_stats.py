"""Does a long rollout keep moving and stay plausible? Statistics over time, and a verdict.

Issue 4 asks of a 10-minute rollout of the pretrained model (from one frame of a clip):

    finite        every value of the motion is finite;
    height        the pelvis height stays within the training data's range +- 0.2 m for >= 99% of frames;
    moving        the joint-rotation std over the last minute is >= 25% of the training data's,
                  and >= 25% of the rollout's own first minute (it has not frozen);
    not exploding >= 99% of frames have every joint's angular speed <= 1.5 x the training
                  data's 99.9th percentile.

Definitions (all on a ``Motion``, in its world frame; Z up, metres, radians, seconds):

    pose std     std over frames of each of the 21 body joints' local 6D entries (the root's
                 global orientation is left out: a turning walker is not "more varied"),
                 averaged over the 126 entries. Unitless (6D entries are cosines).
    height       pelvis z, metres (the shipped samples stand on z = 0).
    speed        horizontal pelvis speed |xy_{t+1} - xy_t| * fps, m/s.
    angular speed per joint, the angle of R_t^T R_{t+1} (local rotations; the root's global) * fps,
                 rad/s; (T-1, 22).

    >>> ref = reference_stats(lab.data.load_split("train", fps=30.0))
    >>> stats = per_window_stats(long_motion, window_s=60)      # one row per minute
    >>> verdict(long_motion, ref)["ok"]
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import matplotlib.pyplot as plt
import numpy as np
import torch

from ..geometry.rotations import geodesic_angle
from ..motion import Motion
from ..viz import plot_trajectory

__all__ = ["ReferenceStats", "reference_stats", "pose_std", "pelvis_height", "horizontal_speed",
           "angular_speed", "per_window_stats", "verdict", "format_verdict", "plot_summary"]

BODY = slice(1, 22)  # the 21 body joints (joint 0 is the root)


def _check(motion: Motion, min_frames: int = 1) -> None:
    if not isinstance(motion, Motion):
        raise TypeError(f"expected a lab.motion.Motion, got {type(motion).__name__}")
    if len(motion) < min_frames:
        raise ValueError(f"motion {motion.name!r} has {len(motion)} frames; need at least {min_frames}")


def _body_6d(motion: Motion) -> np.ndarray:
    """(T, 126): the two first columns of each body joint's local rotation."""
    r = motion.rot[:, BODY, :, :2].double()  # (T, 21, 3, 2)
    return r.transpose(-1, -2).reshape(len(motion), -1).numpy()


def pose_std(motion: Motion) -> float:
    """Std over frames of the body joints' 6D entries, averaged over entries (see the module doc)."""
    _check(motion, 2)
    return float(_body_6d(motion).std(axis=0).mean())


def pelvis_height(motion: Motion) -> np.ndarray:
    """(T,) pelvis height z in metres."""
    return motion.trans[:, 2].double().numpy()


def horizontal_speed(motion: Motion) -> np.ndarray:
    """(T-1,) horizontal pelvis speed in m/s."""
    _check(motion, 2)
    xy = motion.trans[:, :2].double().numpy()
    return np.linalg.norm(np.diff(xy, axis=0), axis=1) * motion.fps


def angular_speed(motion: Motion) -> np.ndarray:
    """(T-1, 22) angle of each joint's frame-to-frame rotation R_t^T R_{t+1}, times fps (rad/s)."""
    _check(motion, 2)
    R = motion.rot.double()
    return (geodesic_angle(R[:-1], R[1:]) * motion.fps).numpy()


@dataclass
class ReferenceStats:
    """What the training data look like, for the verdict's thresholds."""

    height_min: float  # m, lowest pelvis height in the data
    height_max: float  # m
    pose_std: float  # pose std (see ``pose_std``) of all training frames pooled
    angular_speed_p999: float  # rad/s, 99.9th percentile of all joints' angular speeds
    fps: float
    clips: int

    def to_dict(self) -> dict:
        return asdict(self)


def reference_stats(clips: list[Motion], fps: float = 30.0) -> ReferenceStats:
    """``ReferenceStats`` of real clips (e.g. ``lab.data.load_split("train")``), resampled to ``fps``."""
    if not clips:
        raise ValueError("reference_stats needs at least one clip")
    ms = [m if m.fps == fps else m.resample(fps) for m in clips]
    for m in ms:
        _check(m, 2)
    h = np.concatenate([pelvis_height(m) for m in ms])
    six = np.concatenate([_body_6d(m) for m in ms])
    w = np.concatenate([angular_speed(m).ravel() for m in ms])
    return ReferenceStats(float(h.min()), float(h.max()), float(six.std(axis=0).mean()),
                          float(np.percentile(w, 99.9)), float(fps), len(ms))


def per_window_stats(motion: Motion, window_s: float = 60.0) -> dict[str, np.ndarray]:
    """Statistics of consecutive ``window_s``-second windows (the last, shorter one is dropped
    unless it is the only one). Returns arrays of one value per window:

        t_start (s), pose_std, height_mean / height_min / height_max (m), speed_mean (m/s),
        angular_speed_mean (rad/s, over joints and frames).
    """
    _check(motion, 2)
    w = max(2, int(round(window_s * motion.fps)))
    n = max(1, len(motion) // w)
    keys = ("t_start", "pose_std", "height_mean", "height_min", "height_max", "speed_mean", "angular_speed_mean")
    out = {k: [] for k in keys}
    for i in range(n):
        seg = motion[i * w : (i + 1) * w]
        h = pelvis_height(seg)
        out["t_start"].append(i * w / motion.fps)
        out["pose_std"].append(pose_std(seg))
        out["height_mean"].append(h.mean())
        out["height_min"].append(h.min())
        out["height_max"].append(h.max())
        out["speed_mean"].append(horizontal_speed(seg).mean())
        out["angular_speed_mean"].append(angular_speed(seg).mean())
    return {k: np.asarray(v, dtype=np.float64) for k, v in out.items()}


def verdict(motion: Motion, ref: ReferenceStats, minute_s: float = 60.0, height_margin: float = 0.2,
            moving_frac: float = 0.25, speed_factor: float = 1.5, frame_frac: float = 0.99) -> dict:
    """The checks of the module docstring on one (long) rollout. Returns a dict of plain values:

        finite (bool); height_in_range_frac, height_ok; pose_std_first, pose_std_last,
        last_vs_data, last_vs_first, moving_ok; angular_ok_frac, not_exploding_ok; ok (all four).

    ``minute_s``: length of the "first" and "last" windows (needs a motion at least that long).
    """
    _check(motion, 2)
    w = int(round(minute_s * motion.fps))
    if len(motion) < w:
        raise ValueError(f"verdict: motion {motion.name!r} lasts {motion.duration:.1f} s, shorter than the "
                         f"{minute_s} s windows compared")
    finite = bool(torch.isfinite(motion.trans).all() and torch.isfinite(motion.rot).all())
    if not finite:
        return {"finite": False, "height_ok": False, "moving_ok": False, "not_exploding_ok": False, "ok": False}
    h = pelvis_height(motion)
    in_range = float(((h >= ref.height_min - height_margin) & (h <= ref.height_max + height_margin)).mean())
    first, last = pose_std(motion[:w]), pose_std(motion[-w:])
    ang = angular_speed(motion)
    ang_ok = float((ang.max(axis=1) <= speed_factor * ref.angular_speed_p999).mean())
    res = {
        "finite": True,
        "height_in_range_frac": in_range,
        "height_ok": in_range >= frame_frac,
        "pose_std_first": first,
        "pose_std_last": last,
        "last_vs_data": last / ref.pose_std,
        "last_vs_first": last / first if first > 0 else float("inf"),
        "angular_ok_frac": ang_ok,
        "not_exploding_ok": ang_ok >= frame_frac,
    }
    res["moving_ok"] = bool(res["last_vs_data"] >= moving_frac and res["last_vs_first"] >= moving_frac)
    res["ok"] = bool(res["finite"] and res["height_ok"] and res["moving_ok"] and res["not_exploding_ok"])
    return res


def format_verdict(v: dict) -> str:
    """The verdict as a few lines of booleans and 3-significant-digit numbers (for notebooks)."""
    if not v["finite"]:
        return "finite: False (NaN/inf in the rollout)\nok: False"
    return "\n".join([
        "finite: True",
        f"height in range (>= 99% of frames): {v['height_ok']}  ({v['height_in_range_frac']:.3f} of frames)",
        f"keeps moving: {v['moving_ok']}  (last-minute pose std = {v['last_vs_data']:.2g} x data's, "
        f"{v['last_vs_first']:.2g} x first minute's)",
        f"no exploding joints: {v['not_exploding_ok']}  "
        f"({v['angular_ok_frac']:.3f} of frames within 1.5 x data's p99.9)",
        f"ok: {v['ok']}",
    ])


def plot_summary(motion: Motion, ref: ReferenceStats, window_s: float = 60.0, axes=None):
    """Four panels of a long rollout over time: pose std per window (with the data's and 25% of it),
    pelvis height (with the data's range +- 0.2 m), horizontal speed (1-s average), top-view path.
    ``axes``: four matplotlib axes, or None for a new 2 x 2 figure. Returns the axes (flat list)."""

    if axes is None:
        _, axes = plt.subplots(2, 2, figsize=(13, 8))
    axes = list(np.ravel(axes))
    unit = 60.0 if motion.duration >= 120 else 1.0
    uname = "minute" if unit == 60.0 else "second"
    s = per_window_stats(motion, window_s)
    ax = axes[0]
    ax.bar((s["t_start"] + window_s / 2) / unit, s["pose_std"], width=0.8 * window_s / unit, color="C3",
           label=f"rollout, per {window_s:g} s")
    ax.axhline(ref.pose_std, color="k", label="training data")
    ax.axhline(0.25 * ref.pose_std, color="k", ls="--", label="25% of the data's")
    ax.set(xlabel=uname, ylabel="pose std", title="pose variation")
    ax.legend(fontsize=8)
    ax = axes[1]
    t = np.arange(len(motion)) / motion.fps / unit
    ax.plot(t, pelvis_height(motion), color="C3", lw=0.6)
    ax.axhspan(ref.height_min, ref.height_max, color="C0", alpha=0.15, label="training data range")
    ax.axhspan(ref.height_max, ref.height_max + 0.2, color="C0", alpha=0.05, label="+- 0.2 m")
    ax.axhspan(ref.height_min - 0.2, ref.height_min, color="C0", alpha=0.05)
    ax.set(xlabel=uname, ylabel="m", title="pelvis height")
    ax.legend(fontsize=8)
    ax = axes[2]
    w = max(1, int(round(motion.fps)))
    v = np.convolve(horizontal_speed(motion), np.ones(w) / w, mode="valid")  # 1-s moving average
    ax.plot(t[w // 2 : w // 2 + len(v)], v, color="C3", lw=0.6)
    ax.set(xlabel=uname, ylabel="m/s", title="horizontal pelvis speed (1 s average)")
    plot_trajectory(motion, labels=[motion.name or "rollout"], ax=axes[3], arrows=12)
    axes[3].set_title("top view of the pelvis path")
    return axes
