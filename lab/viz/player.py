"""``MotionPlayer``: an interactive 3D stick-figure player (pythreejs + ipywidgets).

Design, so that a 10-minute clip stays smooth:

- joint positions of every motion are computed **once** (forward kinematics) and kept as
  float32 NumPy arrays on the Python side;
- the scene is built once: per motion one ``LineSegments`` (bones) and one ``Points``
  (joints, drawn as round discs) whose ``position`` attribute holds **one frame**;
- on each frame only those two small arrays (≈ 200 floats per motion) are replaced and sent
  to the browser; the clip itself is never sent;
- the root trail is one precomputed ``Line`` (at most ``_TRAIL_POINTS`` vertices);
- the Play widget ticks in the browser at the motion's fps (× speed), linked in JS to the
  frame slider; the slider's value change drives the Python update.

World convention: Z up (``camera.up = (0, 0, 1)``), ground grid in the z = 0 plane.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import ipywidgets as widgets
import numpy as np
import pythreejs as p3
import torch
from matplotlib.colors import to_rgb

from ..motion import Motion
from .colors import GENERATED_RED, GIVEN_GREY, as_given_list, labels_and_colors

__all__ = ["MotionPlayer"]

_TRAIL_POINTS = 4000  # longer trails are subsampled: the line only has to look right
_SPEEDS = (("0.25×", 0.25), ("0.5×", 0.5), ("1×", 1.0), ("2×", 2.0), ("4×", 4.0))


_DISC: p3.DataTexture | None = None


def _disc_texture(n: int = 32) -> p3.DataTexture:
    """An RGBA texture of a white disc, so ``Points`` render as round joints, not squares.

    One texture widget is shared by every player (it is the same picture)."""
    global _DISC
    if _DISC is not None and _DISC.comm is not None:  # (a closed widget has no comm)
        return _DISC
    yy, xx = np.mgrid[:n, :n]
    r = np.hypot(xx - (n - 1) / 2, yy - (n - 1) / 2) / (n / 2)
    img = np.zeros((n, n, 4), dtype=np.uint8)
    img[..., :3] = np.where(r > 0.75, 200, 255)[..., None]  # a light edge ring gives some depth
    img[..., 3] = np.where(r <= 1.0, 255, 0)
    _DISC = p3.DataTexture(data=img, format="RGBAFormat", type="UnsignedByteType",
                           magFilter="LinearFilter", minFilter="LinearFilter")
    return _DISC


class MotionPlayer(widgets.VBox):
    """Play one or several motions side by side as 3D stick figures.

    Args:
        motions:      a ``Motion`` or a list of them (any lengths and fps).
        labels:       one label per motion (default: ``motion.name`` or "motion i").
        colors:       one CSS/hex colour per motion (default: a palette).
        given_frames: ``None``, an int, or a list of (int or None) per motion. Frames before
                      that index are drawn grey ("given") and later ones red ("generated"),
                      the colouring of the paper's user study; it overrides ``colors``.
        arrangement:  ``"side_by_side"`` (default): shift motion i along X so that no two
                      motions overlap (or by ``spacing`` metres between first-frame pelvises);
                      ``"true"``: draw every motion at its true world position.
        spacing:      metres between neighbours for ``"side_by_side"``; ``None`` = automatic
                      (each motion's X extent over the whole clip + 0.5 m).
        fps:          playback frame rate (default: the first motion's fps). Motions with a
                      different fps are shown at the same *time*.
        trail:        draw each root (pelvis) trajectory as a line on the ground.
        width, height: canvas size in pixels.
        loop:         restart at the end.

    Attributes:
        frame:     the current player frame (int, settable).
        play_widget, slider, speed: the ipywidgets controls (``play_widget.playing = True``
                   starts playback).
        positions: per motion, the (T_i, J, 3) float32 joint positions as drawn (metres,
                   with the side-by-side shift applied).
    """

    def __init__(
        self,
        motions: Motion | Sequence[Motion],
        labels: Sequence[str] | None = None,
        colors: Sequence[str] | None = None,
        given_frames: int | Sequence[int | None] | None = None,
        arrangement: str = "side_by_side",
        spacing: float | None = None,
        fps: float | None = None,
        trail: bool = True,
        width: int = 720,
        height: int = 420,
        loop: bool = True,
    ):
        motions = [motions] if isinstance(motions, Motion) else list(motions)
        if not motions or not all(isinstance(m, Motion) for m in motions):
            raise TypeError("MotionPlayer needs a Motion or a non-empty list of Motions")
        if any(len(m) == 0 for m in motions):
            raise ValueError("MotionPlayer: every motion needs at least one frame")
        labels, colors = labels_and_colors([m.name for m in motions], labels, colors, "MotionPlayer")
        if arrangement not in ("side_by_side", "true"):
            raise ValueError(f"arrangement must be 'side_by_side' or 'true', got {arrangement!r}")
        self.motions, self.labels, self.colors = motions, labels, colors
        self.given = as_given_list(given_frames, len(motions))
        self.fps = float(fps if fps is not None else motions[0].fps)
        if not self.fps > 0:
            raise ValueError(f"fps must be positive, got {fps}")

        self.positions = self._precompute(arrangement, spacing)
        # player frame -> each motion's own frame (same time)
        self.num_frames = max(int(round(m.duration * self.fps)) + 1 for m in motions)
        self._bones = np.array(motions[0].skeleton.bones(), dtype=np.int64).reshape(-1)  # (2B,)

        self._build_scene(trail, width, height)
        self._build_controls(loop)
        super().__init__([self._legend, self.renderer, self._controls])
        self.add_class("motion-player")  # lets the browser test find it
        self._shown = [None] * len(motions)
        self._update(0)

    # --- data ---------------------------------------------------------------------------
    def _precompute(self, arrangement: str, spacing: float | None) -> list[np.ndarray]:
        pos = []
        for m in self.motions:
            with torch.no_grad():
                pos.append(m.joint_positions().to(torch.float32).numpy().copy())
        if arrangement == "side_by_side" and len(pos) > 1:
            x = 0.0
            for i, p in enumerate(pos):
                if spacing is None:
                    lo, hi = p[..., 0].min(), p[..., 0].max()
                    shift = (x - lo) if i else -p[0, 0, 0]  # first motion: pelvis at x = 0
                    x = hi + shift + 0.5
                else:
                    shift = i * spacing - p[0, 0, 0]
                p[..., 0] += shift
        return pos

    def _motion_frame(self, i: int, frame: int) -> int:
        m = self.motions[i]
        return min(int(round(frame * m.fps / self.fps)), len(m) - 1)

    def _color(self, i: int, f: int) -> str:
        g = self.given[i]
        if g is None:
            return self.colors[i]
        return GIVEN_GREY if f < g else GENERATED_RED

    # --- scene --------------------------------------------------------------------------
    def _build_scene(self, trail: bool, width: int, height: int) -> None:
        disc = _disc_texture()
        objects, self._bone_attr, self._joint_attr, self._mats = [], [], [], []
        for i, p in enumerate(self.positions):
            c = self._color(i, 0)
            bone_attr = p3.LineSegmentsGeometry(positions=p[0][self._bones].reshape(-1, 2, 3))
            joint_attr = p3.BufferAttribute(array=p[0], normalized=False)
            bone_mat = p3.LineMaterial(color=c, linewidth=4)
            joint_mat = p3.PointsMaterial(color=c, size=0.16, sizeAttenuation=True, map=disc,
                                          alphaTest=0.5, transparent=False)
            objects.append(p3.LineSegments2(bone_attr, bone_mat))
            objects.append(p3.Points(p3.BufferGeometry(attributes={"position": joint_attr}), joint_mat))
            if trail:
                objects.append(self._trail(i, p))
            self._bone_attr.append(bone_attr)
            self._joint_attr.append(joint_attr)
            self._mats.append((bone_mat, joint_mat))

        allp = np.concatenate([p[:, 0] for p in self.positions])  # pelvis paths (N, 3)
        lo, hi = allp.min(0), allp.max(0)
        centre = (lo + hi) / 2
        centre[2] = 0.8  # look at about hip height
        size = float(max(hi[0] - lo[0], hi[1] - lo[1])) + 4.0
        size = 2 * math.ceil(size / 2)  # whole metres, even so the grid lines fall on metres
        grid = p3.GridHelper(size, size, colorCenterLine="#888888", colorGrid="#cccccc",
                             position=(float(centre[0]), float(centre[1]), 0.0),
                             # three.js grids lie in XZ; turn 90° about X into the z = 0 plane.
                             # Set the quaternion too: pythreejs syncs both and the default
                             # quaternion would otherwise undo the rotation in the browser.
                             rotation=(math.pi / 2, 0, 0, "XYZ"),
                             quaternion=(math.sin(math.pi / 4), 0, 0, math.cos(math.pi / 4)))
        objects.append(grid)

        joints = np.concatenate([p.reshape(-1, 3) for p in self.positions])
        extent = float((joints.max(0) - joints.min(0))[:2].max())  # horizontal span of the scene
        dist = float(np.clip(0.75 * extent + 1.8, 3.0, 25.0))
        target = tuple(float(v) for v in centre)
        cam_pos = (target[0] + 0.3 * dist, target[1] - 0.92 * dist, target[2] + 0.25 * dist)
        self.camera = p3.PerspectiveCamera(position=cam_pos, up=(0, 0, 1), fov=45,
                                           aspect=width / height, near=0.05, far=500)
        self.scene = p3.Scene(children=objects + [self.camera], background="#f7f7f7")
        self.controls = p3.OrbitControls(controlling=self.camera, target=target)
        self.camera.lookAt(target)
        self.renderer = p3.Renderer(camera=self.camera, scene=self.scene, controls=[self.controls],
                                    width=width, height=height, antialias=True)

    def _trail(self, i: int, p: np.ndarray) -> p3.Line:
        """The pelvis path projected on the ground, coloured like the figure (grey/red split)."""
        T = len(p)
        idx = np.unique(np.linspace(0, T - 1, min(T, _TRAIL_POINTS)).round().astype(np.int64))
        path = p[idx, 0].copy()
        path[:, 2] = 0.002  # just above the grid so it is not z-fighting with it
        cols = np.array([_rgb(self._color(i, int(f))) for f in idx], dtype=np.float32)
        geom = p3.BufferGeometry(attributes={"position": p3.BufferAttribute(array=path),
                                             "color": p3.BufferAttribute(array=cols)})
        return p3.Line(geom, p3.LineBasicMaterial(vertexColors="VertexColors", linewidth=1))

    # --- controls -----------------------------------------------------------------------
    def _build_controls(self, loop: bool) -> None:
        last = self.num_frames - 1
        self.play_widget = widgets.Play(value=0, min=0, max=last, step=1, interval=self._interval(1.0),
                                        repeat=loop, show_repeat=True, description="Play")
        self.slider = widgets.IntSlider(value=0, min=0, max=last, description="frame",
                                        continuous_update=True, layout=widgets.Layout(width="420px"))
        widgets.jslink((self.play_widget, "value"), (self.slider, "value"))  # ticks in the browser
        self.speed = widgets.Dropdown(options=_SPEEDS, value=1.0, description="speed",
                                      layout=widgets.Layout(width="150px"))
        self.speed.observe(lambda ch: setattr(self.play_widget, "interval", self._interval(ch["new"])), "value")
        self._time = widgets.HTML()
        self.slider.observe(lambda ch: self._update(ch["new"]), "value")
        self._controls = widgets.HBox([self.play_widget, self.slider, self.speed, self._time])
        items = []
        counts = {g for g in self.given if g is not None}
        for i, (lab, col) in enumerate(zip(self.labels, self.colors)):
            g = self.given[i]
            if g is None:
                sw = f'<span style="color:{col}">&#9632;</span>'
            else:
                sw = (f'<span style="color:{GIVEN_GREY}">&#9632;</span>'
                      f'<span style="color:{GENERATED_RED}">&#9632;</span>')
                if len(counts) > 1:  # the given frames differ between motions: say it per motion
                    lab = f"{lab} (first {g} given)"
            items.append(f"{sw} {_html_escape(lab)}")
        if counts:  # the colour key once, not once per motion
            n = counts.pop() if len(counts) == 1 else None
            key = "the first frames" if n is None else f"first {n} frame{'' if n == 1 else 's'}"
            items.append(_html_escape(f"(grey: given, {key}; red: generated)"))
        self._legend = widgets.HTML("&nbsp;&nbsp;&nbsp;".join(items))

    def _interval(self, speed: float) -> int:
        """Play widget tick in ms for ``speed`` × real time (browsers clamp below ~4 ms)."""
        return max(1, int(round(1000.0 / (self.fps * speed))))

    @property
    def frame(self) -> int:
        return int(self.slider.value)

    @frame.setter
    def frame(self, value: int) -> None:
        value = int(value)
        if not 0 <= value < self.num_frames:
            raise IndexError(f"frame {value} out of range [0, {self.num_frames - 1}]")
        self.slider.value = value

    def play(self) -> None:
        """Start playback (the ticking happens in the browser)."""
        self.play_widget.playing = True

    def pause(self) -> None:
        self.play_widget.playing = False

    def _update(self, frame: int) -> None:
        """Show player frame ``frame``: replace the two small per-frame arrays of each motion."""
        for i, p in enumerate(self.positions):
            f = self._motion_frame(i, frame)
            if self._shown[i] == f:
                continue
            self._shown[i] = f
            self._bone_attr[i].positions = p[f][self._bones].reshape(-1, 2, 3)
            self._joint_attr[i].array = p[f]
            c = self._color(i, f)
            for mat in self._mats[i]:
                if mat.color != c:  # only send a colour when it changes
                    mat.color = c
        self._time.value = f"{frame / self.fps:6.2f} s / {(self.num_frames - 1) / self.fps:.2f} s"


def _rgb(color: str) -> tuple[float, float, float]:
    return to_rgb(color)


def _html_escape(s: str) -> str:
    return s.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
