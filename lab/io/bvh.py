"""BVH (Biovision Hierarchy) motion files, to and from ``Motion`` on ``SMPL22``.

A BVH file has two parts. ``HIERARCHY`` is a tree of joints (``ROOT``/``JOINT`` blocks, leaves
closed by ``End Site``), each with an ``OFFSET`` from its parent in the rest pose and a
``CHANNELS`` list in any order of ``Xposition Yposition Zposition Xrotation Yrotation
Zrotation``. ``MOTION`` gives ``Frames:``, ``Frame Time:`` (seconds) and one row of numbers per
frame, the channels of all joints in hierarchy order. Rotation channels are degrees and compose
*intrinsically* in the listed order: ``Zrotation Xrotation Yrotation`` means
``R = Rz @ Rx @ Ry`` (``lab.geometry.rotations.euler_to_matrix(angles, "ZXY")``). Position channels,
where present, replace the joint's ``OFFSET`` on those axes (the convention of Blender and
MotionBuilder; for the usual root ``OFFSET 0 0 0`` every convention agrees).

Conventions of ``load_bvh`` (each one an argument):

- **Units** (``scale``, metres per BVH unit). ``None`` detects it from the rest skeleton's extent
  along the up axis (joints and end sites, head top to toes): the unit among m, cm, mm, inch and
  the CMU conversions' unit (inch / 0.45 ≈ 5.64 cm) that makes that extent closest to 1.6 m
  wins. This is right for adult skeletons (rest extent ≈ 1.1–2.3 m); for a child or an odd rig
  pass ``scale`` explicitly. ``detect_scale`` exposes the heuristic.
- **Up axis** (``up``). BVH is usually Y up; the lab world is Z up with the ground at z = 0, so a
  Y-up file is rotated by +90° about X ((x, y, z) -> (x, -z, y)); mocap exports put their floor
  at y = 0, which lands at z = 0. ``up="z"`` takes the file as already Z up.
- **Leading T-pose** (``skip_first_frame``). CMU exports often start with one frame of the rest
  pose. ``"auto"`` drops frame 0 when all its rotation channels are within 1° of zero and some
  channel jumps by more than 10° to frame 1 (a clip that really starts at rest moves away
  smoothly). Files written by ``save_bvh`` are never trimmed by ``"auto"``.
- **Retargeting** (``joint_map``). A file whose joints are exactly the SMPL22 joints (by name,
  case-insensitive, same tree) is the lab's own format: its local rotations are taken directly.
  Any other skeleton is retargeted onto SMPL22 (``lab.io.retarget``): the naming family
  (MotionBuilder/Mixamo/SFU/LAFAN, CMU's 3ds-Max names, DAZ, Unity- and Unreal-style game
  rigs) is detected from the joint names, or ``joint_map`` gives source name -> SMPL22 joint.
- **Size and floor** (``scale_root``, ``floor``). A retargeted motion's pelvis path is scaled by
  SMPL22's leg length over the source's, and the motion is put on the floor z = 0 (the 5th
  percentile of its lowest joint's height; ``lab.io.retarget.fit_root``). ``floor=None`` keeps
  the file's own height, ``scale_root=False`` its own stride. The lab's own files are taken as
  they are.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

from ..geometry.rotations import euler_to_matrix, matrix_to_euler
from ..geometry.skeleton import SMPL22, SMPL22_NAMES, Skeleton
from ..motion import Motion
from ..utils import atomic_write
from .errors import FLOAT32_MAX, FPS_RANGE, MAX_FRAMES, MAX_SECONDS, MotionFormatError, check_savable
from .retarget import DEFAULT_JOINT_MAP, fit_root, resolve_joint_map, retarget_to_smpl22, up_to_lab

__all__ = [
    "BvhData",
    "DEFAULT_JOINT_MAP",
    "read_bvh",
    "detect_scale",
    "retarget_to_smpl22",
    "load_bvh",
    "save_bvh",
]

_CHANNELS = ("Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation")
_CHANNEL_BY_LOWER = {c.lower(): c for c in _CHANNELS}

# Metres per BVH unit of the candidates tried by ``detect_scale``.
_UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001, "inch": 0.0254, "cmu": 0.0254 / 0.45}
_NOMINAL_EXTENT_M = 1.6  # toes to head top of an adult rest skeleton

# Bounds of what read_bvh accepts (lab.io.errors), so that a hostile header is an error rather than
# an OOM kill (Frame Time: 1e6 resampled to 30 fps asked for 3e7 frames per frame).
_MAX_DEPTH = 200  # joints nested deeper than any body (and Python's recursion limit)
# A rotation channel's degrees: float64 keeps an angle of 1e7 degrees to 2e-9 degrees (a root that
# turned 27,000 times), one of 1e20 not even to the nearest turn.
_MAX_DEGREES = 1e7

# save_bvh writes every joint with these rotation channels, the root with positions first.
_SAVE_ORDER = "ZXY"
# End sites of the SMPL22 leaves (SMPL rest frame, metres): head top, toe tips, hand centres.
_END_SITES = {"head": (0.0, 0.10, 0.0), "left_foot": (0.0, 0.0, 0.05), "right_foot": (0.0, 0.0, 0.05),
              "left_wrist": (0.08, 0.0, 0.0), "right_wrist": (-0.08, 0.0, 0.0)}


@dataclass
class BvhData:
    """A parsed BVH file, in its own units and axes.

    Attributes:
        path:       the file.
        names:      J joint names in file (depth-first) order; ``names[0]`` is the root.
        parents:    J parent indices, -1 for the root; parents precede children.
        offsets:    (J, 3) float64 rest offset of each joint from its parent, BVH units.
        channels:   J tuples of channel names, e.g. ``("Zrotation", "Xrotation", "Yrotation")``.
        end_sites:  (joint index, (3,) offset) of every ``End Site``.
        frame_time: seconds per frame.
        frames:     (T, C) float64 channel values, C = total number of channels.
    """

    path: Path
    names: list[str]
    parents: list[int]
    offsets: np.ndarray
    channels: list[tuple[str, ...]]
    end_sites: list[tuple[int, np.ndarray]]
    frame_time: float
    frames: np.ndarray

    @property
    def channel_starts(self) -> list[int]:
        """Column of each joint's first channel in ``frames``."""
        return np.cumsum([0] + [len(c) for c in self.channels])[:-1].tolist()

    @property
    def fps(self) -> float:
        """1 / frame_time, snapped to an integer when within 1e-4 relative (0.008333 s -> 120)."""
        fps = 1.0 / self.frame_time
        return float(round(fps)) if abs(fps - round(fps)) < 1e-4 * fps else fps


# --- parsing ------------------------------------------------------------------------------


def _tokenize(lines: list[str]) -> list[tuple[str, int]]:
    """(token, 1-based line number) for the hierarchy lines; braces are always their own token."""
    out = []
    for n, line in enumerate(lines, 1):
        out += [(t, n) for t in line.replace("{", " { ").replace("}", " } ").split()]
    return out


class _HierarchyParser:
    """Recursive descent over the HIERARCHY tokens; errors carry the line number."""

    def __init__(self, path: Path, tokens: list[tuple[str, int]], end_line: int):
        self.path, self.toks, self.i, self.end_line = path, tokens, 0, end_line
        self.names: list[str] = []
        self.parents: list[int] = []
        self.offsets: list[tuple[float, float, float]] = []
        self.channels: list[tuple[str, ...]] = []
        self.end_sites: list[tuple[int, np.ndarray]] = []
        self.depths: list[int] = []  # nesting depth of each joint (root 1)

    def fail(self, problem: str, line: int | None = None):
        raise MotionFormatError(self.path, f"line {line}: {problem}" if line else problem)

    def next(self, what: str) -> tuple[str, int]:
        if self.i >= len(self.toks):
            self.fail(f"hierarchy ends early (expected {what} before line {self.end_line})")
        self.i += 1
        return self.toks[self.i - 1]

    def numbers(self, k: int, what: str, line: int) -> list[float]:
        vals = []
        for _ in range(k):
            tok, n = self.next(what)
            if n != line:
                self.fail(f"{what} needs {k} numbers on its line", line)
            try:
                vals.append(float(tok))
            except ValueError:
                self.fail(f"{what}: {tok!r} is not a number", n)
            if not math.isfinite(vals[-1]) or abs(vals[-1]) > FLOAT32_MAX:
                self.fail(f"{what}: {tok!r} is not finite in float32", n)
        if self.i < len(self.toks) and self.toks[self.i][1] == line:
            self.fail(f"{what} needs exactly {k} numbers, found more", line)
        return vals

    def parse(self) -> None:
        tok, n = self.next("HIERARCHY")
        if tok != "HIERARCHY":
            self.fail(f"expected 'HIERARCHY', found {tok!r}", n)
        if self.i >= len(self.toks):
            self.fail("HIERARCHY has no ROOT joint (zero joints)")
        tok, n = self.next("ROOT")
        if tok != "ROOT":
            self.fail(f"expected 'ROOT', found {tok!r}", n)
        self.joint(-1, n)
        if self.i < len(self.toks):
            tok, n = self.toks[self.i]
            if tok == "ROOT":
                self.fail("a second ROOT; files with several skeletons are not supported", n)
            if tok in ("Frames:", "Frame"):
                self.fail(f"no MOTION section (found {tok!r} right after the hierarchy)", n)
            self.fail(f"unexpected {tok!r} after the ROOT joint's closing '}}'", n)

    def joint(self, parent: int, line: int) -> None:
        # the name is the rest of the keyword's line (a few exporters put spaces in names)
        words = []
        while self.i < len(self.toks) and self.toks[self.i][1] == line and self.toks[self.i][0] != "{":
            words.append(self.next("a joint name")[0])
        if not words:
            self.fail("joint without a name", line)
        name = " ".join(words)
        if name in self.names:
            self.fail(f"duplicate joint name {name!r}", line)
        j = len(self.names)
        depth = 1 + (self.depths[parent] if parent >= 0 else 0)
        if depth > _MAX_DEPTH:
            self.fail(f"joint {name!r} is nested {depth} levels deep (more than {_MAX_DEPTH})", line)
        self.depths.append(depth)
        self.names.append(name)
        self.parents.append(parent)
        self.offsets.append(None)
        self.channels.append(None)
        tok, n = self.next("'{'")
        if tok != "{":
            self.fail(f"expected '{{' after joint {name!r}, found {tok!r}", n)
        opened = n
        while True:
            if self.i >= len(self.toks):
                self.fail(f"unbalanced braces: '{{' of joint {name!r} (line {opened}) is never closed")
            tok, n = self.next("'}'")
            if tok == "}":
                break
            if tok == "OFFSET":
                if self.offsets[j] is not None:
                    self.fail(f"joint {name!r} has a second OFFSET", n)
                self.offsets[j] = tuple(self.numbers(3, "OFFSET", n))
            elif tok == "CHANNELS":
                if self.channels[j] is not None:
                    self.fail(f"joint {name!r} has a second CHANNELS", n)
                self.channels[j] = self.channel_list(name, n)
            elif tok == "JOINT":
                self.joint(j, n)
            elif tok == "End":
                site, n2 = self.next("'Site'")
                if site != "Site":
                    self.fail(f"expected 'End Site', found 'End {site}'", n2)
                self.end_site(j, n)
            elif tok == "ROOT":
                self.fail(f"ROOT inside joint {name!r}", n)
            elif tok == "{":
                self.fail(f"unexpected '{{' inside joint {name!r}", n)
            else:
                self.fail(f"unknown keyword {tok!r} in joint {name!r}", n)
        if self.offsets[j] is None:
            self.fail(f"joint {name!r} has no OFFSET", opened)
        if self.channels[j] is None:
            self.channels[j] = ()

    def channel_list(self, name: str, line: int) -> tuple[str, ...]:
        tok, n = self.next("a channel count")
        if not re.fullmatch(r"[0-6]", tok):  # ASCII only: "²".isdigit() is True
            self.fail(f"CHANNELS of {name!r}: count {tok!r} is not an integer 0..6", n)
        chans = []
        for _ in range(int(tok)):
            c, n = self.next("a channel name")
            if n != line or c.lower() not in _CHANNEL_BY_LOWER:
                self.fail(f"CHANNELS of {name!r}: expected {tok} channel names on the line, "
                          f"found {c!r} (known: {' '.join(_CHANNELS)})", line)
            chans.append(_CHANNEL_BY_LOWER[c.lower()])
        if len(set(chans)) != len(chans):
            self.fail(f"CHANNELS of {name!r} lists a channel twice", line)
        if self.i < len(self.toks) and self.toks[self.i][1] == line:
            self.fail(f"CHANNELS of {name!r}: more names than the count {tok}", line)
        return tuple(chans)

    def end_site(self, j: int, line: int) -> None:
        tok, n = self.next("'{'")
        if tok != "{":
            self.fail(f"expected '{{' after End Site, found {tok!r}", n)
        tok, n = self.next("OFFSET")
        if tok != "OFFSET":
            self.fail(f"End Site must hold exactly one OFFSET, found {tok!r}", n)
        off = self.numbers(3, "OFFSET", n)
        tok, n = self.next("'}'")
        if tok != "}":
            self.fail(f"End Site (line {line}) must hold exactly one OFFSET, found {tok!r}", n)
        self.end_sites.append((j, np.array(off)))


def _parse_motion(path: Path, lines: list[str], first: int, num_channels: int) -> tuple[float, np.ndarray]:
    """Parse the lines after ``MOTION`` (``first`` = 1-based number of the first of them)."""
    body = [(n, ln.strip()) for n, ln in enumerate(lines, first) if ln.strip()]
    m = re.fullmatch(r"Frames:\s*(\S+)", body[0][1]) if body else None
    if m is None:
        raise MotionFormatError(path, f"line {body[0][0] if body else first}: expected 'Frames: <count>' after MOTION")
    if not re.fullmatch(r"[0-9]{1,9}", m.group(1)):  # ASCII digits: "²".isdigit() is True, int("²") fails
        raise MotionFormatError(path, f"line {body[0][0]}: frame count {m.group(1)!r} is not a whole number"
                                      f"{' of at most 9 digits' if m.group(1).isdigit() else ''}")
    count = int(m.group(1))
    if count > MAX_FRAMES:
        raise MotionFormatError(path, f"line {body[0][0]}: Frames: {count} is more than {MAX_FRAMES} frames")
    m = re.fullmatch(r"Frame\s+Time:\s*(\S+)", body[1][1]) if len(body) > 1 else None
    if m is None:
        raise MotionFormatError(path, f"line {body[1][0] if len(body) > 1 else first}: "
                                      "expected 'Frame Time: <seconds>'")
    try:
        frame_time = float(m.group(1))
    except ValueError:
        raise MotionFormatError(path, f"line {body[1][0]}: Frame Time {m.group(1)!r} is not a number") from None
    if not (math.isfinite(frame_time) and frame_time > 0):
        raise MotionFormatError(path, f"line {body[1][0]}: Frame Time must be a positive number of seconds, "
                                      f"got {m.group(1)}")
    if not FPS_RANGE[0] <= 1.0 / frame_time <= FPS_RANGE[1]:
        raise MotionFormatError(path, f"line {body[1][0]}: Frame Time {m.group(1)} s is {1.0 / frame_time:.3g} fps; "
                                      f"expected {FPS_RANGE[0]:g}-{FPS_RANGE[1]:g} fps")
    if count * frame_time > MAX_SECONDS:
        raise MotionFormatError(path, f"{count} frames of {m.group(1)} s is {count * frame_time / 3600:.3g} h; "
                                      f"at most {MAX_SECONDS / 3600:g} h are read")
    rows = body[2:]
    if num_channels == 0:
        raise MotionFormatError(path, "the hierarchy declares no channels, so frames cannot hold anything")
    split = [r.split() for _, r in rows]
    for (n, _), vals in zip(rows, split):
        if len(vals) != num_channels:
            raise MotionFormatError(path, f"line {n}: frame has {len(vals)} values; "
                                          f"the hierarchy declares {num_channels} channels")
    if len(rows) != count:
        raise MotionFormatError(path, f"header says Frames: {count} but {len(rows)} frame rows follow")
    if count == 0:
        raise MotionFormatError(path, "no frames (Frames: 0)")
    try:
        frames = np.array(split, dtype=np.float64)
    except ValueError:
        for (n, _), vals in zip(rows, split):
            for v in vals:
                try:
                    float(v)
                except ValueError:
                    raise MotionFormatError(path, f"line {n}: {v!r} is not a number") from None
        raise  # pragma: no cover - numpy and float() disagree
    bad = ~np.isfinite(frames) | (np.abs(frames) > FLOAT32_MAX)  # what float32 would turn into inf
    if bad.any():
        r, c = np.argwhere(bad)[0]
        raise MotionFormatError(path, f"line {rows[r][0]}: value {split[r][c]!r} (column {c + 1}) is NaN or inf "
                                      "(in float32)")
    return frame_time, frames


def read_bvh(path: str | os.PathLike) -> BvhData:
    """Parse and validate a BVH file; any problem raises ``MotionFormatError`` naming the file.

    Checks: the file exists and is text; HIERARCHY / ROOT / balanced braces / known keywords;
    OFFSET with 3 finite numbers per joint; CHANNELS names and counts; unique joint names; a
    MOTION section with ``Frames:`` matching the number of rows, ``Frame Time:`` > 0, and rows
    of exactly as many finite numbers as there are channels.
    """
    path = Path(path)
    if not path.is_file():
        raise MotionFormatError(path, "file not found" if not path.exists() else "not a file")
    try:
        text = path.read_bytes().decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise MotionFormatError(path, f"not a text BVH file (byte {e.start} is not UTF-8)") from None
    lines = text.splitlines()
    if not any(ln.strip() for ln in lines):
        raise MotionFormatError(path, "empty file")
    motion_at = next((k for k, ln in enumerate(lines) if ln.split()[:1] == ["MOTION"]), None)
    hier = lines if motion_at is None else lines[:motion_at]
    parser = _HierarchyParser(path, _tokenize(hier), len(hier) + 1)
    try:
        parser.parse()
    except (RecursionError, MemoryError, OverflowError) as e:  # a hostile file, not a lab bug
        raise MotionFormatError(path, f"hierarchy cannot be parsed ({type(e).__name__})") from None
    if motion_at is None:
        raise MotionFormatError(path, "no MOTION section after the hierarchy")
    try:
        frame_time, frames = _parse_motion(path, lines[motion_at + 1:], motion_at + 2, sum(map(len, parser.channels)))
    except (MemoryError, OverflowError) as e:
        raise MotionFormatError(path, f"MOTION section cannot be read ({type(e).__name__})") from None
    data = BvhData(path, parser.names, parser.parents, np.array(parser.offsets, dtype=np.float64),
                   parser.channels, parser.end_sites, frame_time, frames)
    cols = _rotation_columns(data)
    big = np.abs(frames[:, cols]) > _MAX_DEGREES
    if big.any():
        r, c = np.argwhere(big)[0]
        raise MotionFormatError(path, f"frame {r}: rotation {frames[r, cols[c]]:.6g} degrees (column {cols[c] + 1}) is "
                                      f"beyond ±{_MAX_DEGREES:g} degrees, where float rounding loses the angle")
    return data


def _rotation_columns(data: BvhData) -> list[int]:
    """The columns of ``data.frames`` that hold rotation channels."""
    return [s + k for chans, s in zip(data.channels, data.channel_starts) for k, c in enumerate(chans)
            if c.endswith("rotation")]


# --- kinematics of the source skeleton ---------------------------------------------------


def _local_transforms(data: BvhData) -> tuple[Tensor, Tensor]:
    """Channel values -> local rotations (T, J, 3, 3) and translations (T, J, 3), float64, BVH units."""
    frames = torch.from_numpy(data.frames)
    T, J = frames.shape[0], len(data.names)
    rot = torch.eye(3, dtype=torch.float64).repeat(T, J, 1, 1)
    trans = torch.from_numpy(data.offsets).repeat(T, 1, 1)
    for j, (chans, start) in enumerate(zip(data.channels, data.channel_starts)):
        rcols = [start + k for k, c in enumerate(chans) if c.endswith("rotation")]
        if rcols:
            order = "".join(c[0] for c in chans if c.endswith("rotation"))
            # absent axes rotate by 0; appending them keeps euler_to_matrix's permutation form
            missing = "".join(a for a in "XYZ" if a not in order)
            angles = torch.cat([frames[:, rcols], frames.new_zeros(T, len(missing))], dim=1)
            rot[:, j] = euler_to_matrix(torch.deg2rad(angles), order + missing)
        for k, c in enumerate(chans):
            if c.endswith("position"):
                trans[:, j, "XYZ".index(c[0])] = frames[:, start + k]
    return rot, trans


def _fk(parents: list[int], rot: Tensor, trans: Tensor) -> tuple[Tensor, Tensor]:
    """Forward kinematics with per-frame local translations.

    rot (T, J, 3, 3), trans (T, J, 3) local -> global rotations (T, J, 3, 3), positions (T, J, 3).
    (``lab.geometry.skeleton.forward_kinematics`` takes constant offsets; BVH joints may animate theirs.)
    """
    glob, pos = [], []
    for j, p in enumerate(parents):
        if p < 0:
            glob.append(rot[:, j])
            pos.append(trans[:, j])
        else:
            glob.append(glob[p] @ rot[:, j])
            pos.append(pos[p] + (glob[p] @ trans[:, j, :, None])[..., 0])
    return torch.stack(glob, 1), torch.stack(pos, 1)


def _rest_positions(data: BvhData) -> tuple[Tensor, Tensor]:
    """(J, 3) joint and (E, 3) end-site positions of the rest pose (all rotations 0), BVH units."""
    J = len(data.names)
    eye = torch.eye(3, dtype=torch.float64).repeat(1, J, 1, 1)
    _, pos = _fk(data.parents, eye, torch.from_numpy(data.offsets)[None])
    ends = [pos[0, j] + torch.from_numpy(off) for j, off in data.end_sites]
    return pos[0], torch.stack(ends) if ends else pos.new_zeros(0, 3)


def detect_scale(data: BvhData, up: str = "y") -> tuple[float, str]:
    """Guess the unit: (metres per BVH unit, unit name).

    The rest skeleton's extent along the up axis (joints and end sites) is compared with an
    adult's ~1.6 m; the candidate unit (m, cm, mm, inch, CMU's inch/0.45) closest in log scale
    wins. Raises ``MotionFormatError`` when the skeleton has no vertical extent.
    """
    joints, ends = _rest_positions(data)
    axis = {"y": 1, "z": 2}[up]
    h = torch.cat([joints, ends])[:, axis]
    extent = float(h.max() - h.min())
    if not extent > 0:
        raise MotionFormatError(data.path, f"cannot detect the unit: the rest skeleton is flat along {up}; pass scale=")
    unit = min(_UNITS, key=lambda u: abs(math.log(extent * _UNITS[u] / _NOMINAL_EXTENT_M)))
    return _UNITS[unit], unit


# --- load / save --------------------------------------------------------------------------


def _is_lab_skeleton(data: BvhData) -> bool:
    """True when the joints are exactly SMPL22's (names case-insensitive, same parents)."""
    names = [n.lower() for n in data.names]
    if sorted(names) != sorted(SMPL22_NAMES):
        return False
    return all((p < 0 and SMPL22.parents[SMPL22.index(n)] < 0) or
               (p >= 0 and SMPL22.parents[SMPL22.index(n)] == SMPL22.index(names[p]))
               for n, p in zip(names, data.parents))


def _leading_rest_frame(data: BvhData) -> bool:
    """Does frame 0 look like an exported rest (T-)pose in front of the real motion?"""
    cols = _rotation_columns(data)
    f = data.frames[:, cols]
    if len(f) < 2 or not cols or np.abs(f[0]).max() > 1.0:
        return False
    jump = lambda a, b: float(np.abs((a - b + 180.0) % 360.0 - 180.0).max())  # degrees, wrapped
    # a clip that really starts at rest moves away smoothly; an exported T-pose jumps
    return jump(f[1], f[0]) > 10.0


def load_bvh(path: str | os.PathLike, *, scale: float | None = None, up: str = "y",
             skip_first_frame: bool | str = "auto", joint_map: dict[str, str] | None = None,
             retarget: bool = True, scale_root: bool = True, floor: str | None = "auto",
             name: str | None = None) -> Motion:
    """Load a BVH file as a ``Motion`` (float32), by default on ``SMPL22``.

    Args:
        path:             the ``.bvh`` file.
        scale:            metres per BVH unit; ``None`` detects it (``detect_scale``).
        up:               ``"y"`` (usual BVH) or ``"z"``: the file's up axis.
        skip_first_frame: ``"auto"``, ``True`` or ``False``: drop a leading rest-pose frame
                          (see the module docstring for the ``"auto"`` test).
        joint_map:        source joint name -> SMPL22 joint name; replaces the detected naming
                          family (extend one: ``{**JOINT_MAP_FAMILIES["daz"], "MyHips": "pelvis"}``).
        retarget:         ``False`` returns the file's own skeleton instead (offsets in metres,
                          rest frame = the file's axes); non-root position channels are then
                          dropped, as ``Motion`` has no per-joint translations.
        scale_root:       scale the pelvis path by SMPL22's leg length over the source's.
        floor:            ``"auto"`` puts the floor at z = 0, ``None`` keeps the file's height.
        name:             ``Motion.name`` (default: the file stem).

    Returns:
        ``Motion`` with ``trans`` (T, 3) the root (pelvis) position in lab-world metres (Z up),
        ``rot`` (T, J, 3, 3) local rotations, root global, ``fps = 1 / Frame Time``.
    """
    if skip_first_frame not in ("auto", True, False):
        raise ValueError(f"skip_first_frame must be 'auto', True or False, got {skip_first_frame!r}")
    A = up_to_lab(up)
    data = read_bvh(path)
    if scale is None:
        scale, _ = detect_scale(data, up)
    elif not (math.isfinite(scale) and scale > 0):
        raise ValueError(f"scale must be a positive number of metres per BVH unit, got {scale!r}")
    lab_file = _is_lab_skeleton(data)
    if skip_first_frame is True or (skip_first_frame == "auto" and not lab_file and _leading_rest_frame(data)):
        if len(data.frames) < 2:
            raise MotionFormatError(data.path, "only one frame, and skip_first_frame would drop it")
        data.frames = data.frames[1:]
    rot, trans = _local_transforms(data)
    name = data.path.stem if name is None else name

    if not retarget:
        rot[:, 0] = A @ rot[:, 0]
        skel = Skeleton(tuple(data.names), tuple(data.parents), torch.from_numpy(data.offsets * scale).float())
        return Motion((trans[:, 0] @ A.T * scale).float(), rot.float(), data.fps, skel, name)
    if lab_file:  # the lab's own format: SMPL22 local rotations, root in the file's axes
        order = [[n.lower() for n in data.names].index(n) for n in SMPL22_NAMES]
        rot = rot[:, order]
        rot[:, 0] = A @ rot[:, 0]
        return Motion((trans[:, 0] @ A.T * scale).float(), rot.float(), data.fps, SMPL22, name)

    src, _ = resolve_joint_map(data.names, joint_map)
    glob, pos = _fk(data.parents, rot, trans)
    rest, _ = _rest_positions(data)
    rot22, pelvis = retarget_to_smpl22(A @ glob, pos @ A.T * scale, rest, src, path=data.path)
    pelvis = fit_root(rot22, pelvis, rest, src, scale, scale_root=scale_root, floor=floor)
    return Motion(pelvis.float(), rot22.float(), data.fps, SMPL22, name)


def save_bvh(motion: Motion, path: str | os.PathLike) -> Path:
    """Write a ``Motion`` on SMPL22 as a Y-up BVH in centimetres that other tools open.

    The hierarchy is SMPL22 with its own joint names and the lab's rest offsets (SMPL's rest
    frame is already Y up, facing +Z); leaves get an ``End Site``. The root has channels
    ``Xposition Yposition Zposition Zrotation Xrotation Yrotation``, every other joint the three
    rotations; values are degrees from ``matrix_to_euler(R, "ZXY")``; ``Frame Time = 1/fps``.
    ``load_bvh`` recognises the joint names and reads the rotations back unchanged.
    """
    path = Path(path)
    check_savable(motion, path, SMPL22.names, "BVH")
    A = up_to_lab("y")
    offsets_cm = SMPL22.offsets.double() * 100.0
    rot = motion.rot.double().clone()
    rot[:, 0] = A.T @ rot[:, 0]  # lab world -> Y-up BVH world
    root_cm = motion.trans.double() @ A * 100.0  # row vectors: p @ A == (A.T @ p)

    lines, order = ["HIERARCHY"], []
    chans = " ".join(f"{a}rotation" for a in _SAVE_ORDER)

    def write(j: int, depth: int) -> None:
        tab = "\t" * depth
        name = SMPL22_NAMES[j]
        lines.append(f"{tab}{'ROOT' if j == 0 else 'JOINT'} {name}")
        lines.append(f"{tab}{{")
        off = (0.0, 0.0, 0.0) if j == 0 else offsets_cm[j].tolist()  # root: positions are absolute
        lines.append(f"{tab}\tOFFSET {off[0]:.6f} {off[1]:.6f} {off[2]:.6f}")
        lines.append(f"{tab}\tCHANNELS 6 Xposition Yposition Zposition {chans}" if j == 0
                     else f"{tab}\tCHANNELS 3 {chans}")
        order.append(j)
        for c in SMPL22.children(j):
            write(c, depth + 1)
        if name in _END_SITES:
            e = [100.0 * v for v in _END_SITES[name]]
            lines.extend([f"{tab}\tEnd Site", f"{tab}\t{{", f"{tab}\t\tOFFSET {e[0]:.6f} {e[1]:.6f} {e[2]:.6f}",
                          f"{tab}\t}}"])
        lines.append(f"{tab}}}")

    write(0, 0)
    euler = torch.rad2deg(matrix_to_euler(rot[:, order], _SAVE_ORDER)).reshape(len(motion), -1)
    values = torch.cat([root_cm, euler], dim=1).numpy()
    lines += ["MOTION", f"Frames: {len(motion)}", f"Frame Time: {1.0 / motion.fps:.9g}"]
    lines += [" ".join(f"{v:.6f}" for v in row) for row in values]

    return atomic_write(path, "\n".join(lines) + "\n")
