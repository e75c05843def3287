"""Static matplotlib figures of motions: stick figures, frame strips, top-view paths, GIFs.

All positions are world metres, Z up. ``plane`` picks a 2D view: ``"xz"`` (looking along the
Y axis), ``"yz"`` (looking along X), ``"xy"`` (top), or ``"3d"``. In the canonical frame the
body faces +Y, so ``"yz"`` is a side view and ``"xz"`` a view from behind.
"""

from __future__ import annotations

import io
import os
from collections.abc import Sequence
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import torch
from IPython.display import Image
from matplotlib.animation import FuncAnimation, PillowWriter

from ..geometry.skeleton import SMPL22, Skeleton, root_heading
from ..motion import Motion
from ..utils import atomic_path
from .colors import (
    GENERATED_RED,
    GIVEN_GREY,
    LEFT_BLUE,
    MIDDLE_BLACK,
    PALETTE,
    RIGHT_RED,
    as_given_list,
    frame_colors,
    labels_and_colors,
)

__all__ = ["plot_skeleton", "plot_frames", "plot_gait_strip", "gait_strip_frames", "plot_trajectory", "plot_frame_axes",
           "save_gif", "figure_image"]

_PLANES = {"xz": (0, 2), "yz": (1, 2), "xy": (0, 1)}


def _np(x) -> np.ndarray:
    if isinstance(x, torch.Tensor):
        x = x.detach().to(torch.float64).cpu().numpy()
    return np.asarray(x, dtype=np.float64)


def _check_plane(plane: str) -> None:
    if plane not in (*_PLANES, "3d"):
        raise ValueError(f"plane must be one of 'xz', 'yz', 'xy', '3d'; got {plane!r}")


def _new_ax(ax, plane: str, figsize=(5, 4)):
    if ax is not None:
        if plane == "3d" and ax.name != "3d":
            raise ValueError("plane='3d' needs a 3D axes (fig.add_subplot(projection='3d'))")
        return ax
    fig = plt.figure(figsize=figsize)
    return fig.add_subplot(projection="3d" if plane == "3d" else None)


def plot_skeleton(joints, skeleton: Skeleton = SMPL22, ax=None, color: str = PALETTE[0], plane: str = "xz",
                  offset: float = 0.0, lw: float = 2.0, joint_size: float = 10.0, label: str | None = None,
                  alpha: float = 1.0):
    """Draw one pose as a stick figure.

    Args:
        joints: (J, 3) joint positions, metres (tensor or array).
        plane:  ``"xz"``, ``"yz"``, ``"xy"`` or ``"3d"``.
        offset: metres added to the horizontal plot axis (for strips of figures).
    Returns the axes.
    """
    _check_plane(plane)
    j = _np(joints)
    if j.shape != (skeleton.num_joints, 3):
        raise ValueError(f"joints must be ({skeleton.num_joints}, 3), got {j.shape}")
    ax = _new_ax(ax, plane)
    if plane == "3d":
        pts = j + np.array([offset, 0.0, 0.0])
        for a, b in skeleton.bones():
            ax.plot(*pts[[a, b]].T, color=color, lw=lw, alpha=alpha)
        ax.scatter(*pts.T, color=color, s=joint_size, alpha=alpha, label=label, depthshade=False)
        return ax
    u, v = _PLANES[plane]
    pts = j[:, [u, v]] + np.array([offset, 0.0])
    for a, b in skeleton.bones():
        ax.plot(*pts[[a, b]].T, color=color, lw=lw, alpha=alpha, solid_capstyle="round")
    ax.scatter(*pts.T, color=color, s=joint_size, alpha=alpha, label=label, zorder=3)
    ax.set_aspect("equal")
    return ax


def plot_frames(motion: Motion, frames: Sequence[int] | int = 6, ax=None, plane: str = "xz",
                spacing: float | None = None, centre: bool = True, color: str = PALETTE[0],
                given_frames: int | None = None, title: str | None = None, ground: float | None = 0.0):
    """A strip of stick figures of ``motion`` at ``frames`` (indices, or a count spread evenly).

    With ``centre=True`` each figure is moved so its pelvis sits at ``i * spacing`` along the
    horizontal plot axis (the clip's own travel is removed); ``given_frames`` colours frames
    before it grey and later ones red. ``ground`` is the floor height drawn as a line (``None``:
    no line; in a canonical frame the floor is at minus the first pelvis height). Returns the axes.
    """
    _check_plane(plane)
    if plane in ("xy", "3d"):
        raise ValueError("plot_frames draws a strip in a vertical plane: plane must be 'xz' or 'yz'")
    T = len(motion)
    if isinstance(frames, int):
        frames = np.linspace(0, T - 1, max(1, min(frames, T))).round().astype(int).tolist()
    frames = [int(f) for f in frames]
    bad = [f for f in frames if not -T <= f < T]
    if bad:
        raise IndexError(f"frames {bad} out of range for a motion of {T} frames")
    frames = [f % T for f in frames]
    joints = _np(motion.joint_positions())
    u = _PLANES[plane][0]
    if spacing is None:
        width = np.ptp(joints[frames][..., u], axis=-1).max()
        spacing = float(width) + 0.3
    ax = _new_ax(ax, plane, figsize=(1.3 * len(frames) + 1, 3))
    cols = frame_colors(T, color, given_frames)
    top = joints[:, :, 2].max()
    for i, f in enumerate(frames):
        shift = i * spacing - joints[f, 0, u] if centre else 0.0
        plot_skeleton(joints[f], motion.skeleton, ax=ax, color=cols[f], plane=plane, offset=shift)
        if centre:  # true positions overlap too much to label each figure
            ax.text(i * spacing, top + 0.08, f"{f} · {f / motion.fps:.2f}s", ha="center", va="bottom", fontsize=8)
    if ground is not None:
        ax.axhline(float(ground), color="#999999", lw=0.8, zorder=0)
    ax.set_xlabel(f"{'xyz'[u]} (m, figures shifted)" if centre else f"{'xyz'[u]} (m)")
    ax.set_ylabel("z (m)")
    ax.set_ylim(min(ground or 0.0, joints[:, :, 2].min()) - 0.1, top + 0.35)
    ax.set_title(title if title is not None else (motion.name or "motion"))
    return ax


def gait_strip_frames(motion: Motion, start: int, seconds: float, step_s: float) -> list[int]:
    """The frames ``plot_gait_strip`` draws: from ``start``, one every ``step_s`` seconds (at least
    one frame apart) while within ``seconds``."""
    if not 0 <= start < len(motion):
        raise IndexError(f"start frame {start} out of range for a motion of {len(motion)} frames")
    if not (seconds >= 0 and step_s > 0):
        raise ValueError(f"plot_gait_strip: seconds must be >= 0 and step_s > 0, got {seconds!r} and {step_s!r}")
    step = max(1, round(step_s * motion.fps))
    last = min(len(motion) - 1, start + round(seconds * motion.fps))
    return list(range(start, last + 1, step))


def plot_gait_strip(motion: Motion, start: int = 0, seconds: float = 2.2, step_s: float = 0.2, ax=None,
                    spacing: float = 0.6, title: str | None = None):
    """The gait of ``seconds`` of ``motion`` from frame ``start``, a figure every ``step_s``
    seconds, seen from the side: every frame is turned about Z by minus the window's mean heading,
    so the body faces along the strip and its legs swing in the picture's plane. Unlike
    ``plot_frames`` the pelvis keeps its own travel, and each figure is moved a further
    ``spacing`` metres; left limbs are blue, right limbs red. A real walk shows the legs taking
    turns with each foot still while it carries the body; a glide shows the travel growing under
    legs that keep one pose. The title ends with the pelvis's horizontal travel over the window
    (m). Returns the axes."""
    frames = gait_strip_frames(motion, start, seconds, step_s)
    seg = motion[frames[0]:frames[-1] + 1]
    joints = _np(seg.joint_positions()).astype(np.float64)  # (T, J, 3)
    h = _np(root_heading(seg.rot[:, 0].double()))  # (T, 2): cos, sin of each frame's heading
    psi = float(np.arctan2(h[:, 1].mean(), h[:, 0].mean()))
    c, s = np.cos(-psi), np.sin(-psi)
    x = c * joints[..., 0] - s * joints[..., 1]  # along the mean heading
    x = x - x[0, 0]
    z = joints[..., 2]
    names = seg.skeleton.names
    side = [LEFT_BLUE if n.startswith("left") else RIGHT_RED if n.startswith("right") else MIDDLE_BLACK for n in names]
    if ax is None:
        _, ax = plt.subplots(figsize=(1.1 * len(frames) + 1, 2.6))
    for i, f in enumerate(frames):
        k = f - frames[0]
        for a, b in seg.skeleton.bones():
            ax.plot(x[k, [a, b]] + i * spacing, z[k, [a, b]], color=side[b], lw=1.8, solid_capstyle="round")
        ax.text(x[k, 0] + i * spacing, z[k].max() + 0.08, f"{f / motion.fps:.1f}s", ha="center", va="bottom",
                fontsize=7)
    ax.axhline(float(min(0.0, z.min())), color="#999999", lw=0.8, zorder=0)
    travel = float(np.linalg.norm(joints[-1, 0, :2] - joints[0, 0, :2]))
    ax.set_aspect("equal")
    ax.set_ylim(min(0.0, z.min()) - 0.1, z.max() + 0.35)
    ax.set_yticks([])
    ax.set_xlabel(f"m along the heading (+{spacing:g} m a figure)")
    head = title if title is not None else (motion.name or "motion")
    ax.set_title(f"{head}: pelvis travels {travel:.2f} m in {(frames[-1] - frames[0]) / motion.fps:.1f} s", fontsize=9)
    return ax


def _facing(motion: Motion, joints: np.ndarray) -> np.ndarray:
    """(T, 2) unit horizontal facing direction: Z × (right hip − left hip), the canonical Y."""
    sk = motion.skeleton
    hips = joints[:, sk.index("right_hip")] - joints[:, sk.index("left_hip")]
    f = np.stack([-hips[:, 1], hips[:, 0]], axis=-1)  # z × (x, y, 0) = (−y, x, 0)
    return f / np.maximum(np.linalg.norm(f, axis=-1, keepdims=True), 1e-9)


def plot_trajectory(motions: Motion | Sequence[Motion], labels: Sequence[str] | None = None, ax=None,
                    colors: Sequence[str] | None = None, given_frames=None, heading: bool = True,
                    arrows: int = 6):
    """Top view (x, y) of each motion's pelvis path; ``o`` marks the start, ``x`` the end.

    ``heading=True`` adds ``arrows`` arrows along the path pointing the way the body faces.
    ``given_frames`` (int or one per motion) draws the given part grey and the rest red.
    Returns the axes.
    """
    motions = [motions] if isinstance(motions, Motion) else list(motions)
    labels, colors = labels_and_colors([m.name for m in motions], labels, colors, "plot_trajectory")
    given = as_given_list(given_frames, len(motions))
    if ax is None:
        _, ax = plt.subplots(figsize=(5, 5))
    for m, lab, col, g in zip(motions, labels, colors, given):
        joints = _np(m.joint_positions())
        xy = joints[:, 0, :2]
        if g is None:
            ax.plot(*xy.T, color=col, lw=2, label=lab)
        else:
            g = min(g, len(m))
            ax.plot(*xy[: g + 1].T, color=GIVEN_GREY, lw=2, label=f"{lab} (given)")
            ax.plot(*xy[max(g, 0):].T, color=GENERATED_RED, lw=2, label=f"{lab} (generated)")
            col = GENERATED_RED
        ax.plot(*xy[0], "o", color=col, ms=7)
        ax.plot(*xy[-1], "x", color=col, ms=8, mew=2)
        if heading:
            face = _facing(m, joints)
            idx = np.linspace(0, len(m) - 1, max(1, min(arrows, len(m)))).round().astype(int)
            ax.quiver(xy[idx, 0], xy[idx, 1], face[idx, 0], face[idx, 1], color=col, angles="xy",
                      scale_units="xy", scale=4.0, width=0.006)
            ax.update_datalim(xy[idx] + face[idx, :2] / 4.0)  # arrow tips inside the axes (quiver adds none)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    return ax


def plot_frame_axes(ax, rotation, origin, length: float = 0.5, plane: str = "xy", label: str = "",
                    colors=("#d62728", "#2ca02c", "#1f77b4")):
    """Draw a frame's axes (rows of ``rotation`` (3, 3), at ``origin`` (3,)) on a 2D or 3D axes.

    For a ``lab.motion.canonical.CanonicalFrame`` pass ``frame.rotation, frame.origin``: the rows
    are the canonical X, Y, Z in world coordinates (red, green, blue).
    """
    _check_plane(plane)
    R, o = _np(rotation), _np(origin)
    if R.shape != (3, 3) or o.shape != (3,):
        raise ValueError(f"rotation must be (3, 3) and origin (3,), got {R.shape} and {o.shape}")
    for k, (axis, col) in enumerate(zip(R, colors)):
        name = f"{label}{'XYZ'[k]}"
        if plane == "3d":
            ax.quiver(*o, *(axis * length), color=col, lw=2)
            ax.text(*(o + axis * length * 1.1), name, color=col)
            continue
        u, v = _PLANES[plane]
        d = axis[[u, v]] * length
        if np.hypot(*d) < 1e-6 * length:  # axis points out of the plot plane
            continue
        ax.annotate("", xy=(o[u] + d[0], o[v] + d[1]), xytext=(o[u], o[v]),
                    arrowprops=dict(arrowstyle="-|>", color=col, lw=2))
        ax.text(o[u] + 1.15 * d[0], o[v] + 1.15 * d[1], name, color=col, ha="center", va="center")
    return ax


def save_gif(motion: Motion, path: str | os.PathLike, fps: float | None = None, plane: str = "3d",
             given_frames: int | None = None, stride: int = 1, color: str = PALETTE[0],
             figsize=(4, 4), dpi: int = 80) -> Path:
    """Write ``motion`` as an animated GIF (Pillow) and return the path.

    Args:
        fps:    GIF frame rate (default: the motion's fps / ``stride``, i.e. real time).
        plane:  ``"3d"`` or a 2D view ``"xz"``/``"yz"``/``"xy"``; axes are fixed to the clip.
        stride: draw every ``stride``-th frame (GIFs of long clips get big).
    """

    _check_plane(plane)
    if stride < 1:
        raise ValueError(f"stride must be >= 1, got {stride}")
    path = Path(path)
    if path.suffix.lower() != ".gif":
        raise ValueError(f"save_gif writes a .gif file; got {path.name!r}")
    joints = _np(motion.joint_positions())
    frames = list(range(0, len(motion), stride))
    fps = motion.fps / stride if fps is None else fps
    cols = frame_colors(len(motion), color, given_frames)
    lo, hi = joints.reshape(-1, 3).min(0), joints.reshape(-1, 3).max(0)
    mid, half = (lo + hi) / 2, max((hi - lo).max() / 2, 1.0) + 0.1

    fig = plt.figure(figsize=figsize, dpi=dpi)
    ax = fig.add_subplot(projection="3d" if plane == "3d" else None)

    def draw(f):
        ax.clear()
        plot_skeleton(joints[f], motion.skeleton, ax=ax, color=cols[f], plane=plane)
        if plane == "3d":
            ax.set_xlim(mid[0] - half, mid[0] + half)
            ax.set_ylim(mid[1] - half, mid[1] + half)
            ax.set_zlim(0, 2 * half)
            ax.set_box_aspect((1, 1, 1))
        else:
            u, v = _PLANES[plane]
            ax.set_xlim(mid[u] - half, mid[u] + half)
            ax.set_ylim(mid[v] - half, mid[v] + half)
        ax.set_title(f"{motion.name}  {f / motion.fps:.2f} s", fontsize=9)

    anim = FuncAnimation(fig, draw, frames=frames)
    try:
        with atomic_path(path) as tmp:  # a GIF is written frame by frame: never leave half of one
            anim.save(tmp, writer=PillowWriter(fps=fps))
    finally:
        plt.close(fig)
    return path


def figure_image(fig, dpi: int = 100):
    """``fig`` rendered to PNG as an ``IPython.display.Image`` (a bare Figure has no inline display of
    its own, and rendering it here keeps pyplot out of widget callbacks)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    return Image(data=buf.getvalue(), format="png")
