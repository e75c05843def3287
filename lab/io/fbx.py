"""ASCII FBX 6.x motion files (the CMU "Huge FBX Mocap Library", Blender/MotionBuilder exports)
to ``Motion`` on ``SMPL22``.

Why a reader of our own: the one FBX binding with a Python 3.11 wheel (``ufbx`` 0.0.5 on PyPI)
reads these files but crashes the interpreter (a segmentation fault, i.e. a dead Jupyter
kernel) on ordinary attribute access to a loaded scene; the other bindings are source-only
builds. The subset of FBX 6.1 that skeletal-animation exports use is small and plain text, so
this module reads it directly and refuses clearly what it does not support (binary FBX, FBX
7.x ASCII, cubic keys between frames).

The format, as far as this reader needs it. An ASCII FBX file is a tree of nodes
``Name: value, value, ... { children }`` (``;`` starts a comment).

- ``Objects/Model: "Model::hip", "Limb"`` blocks are the nodes of the scene graph. Their
  ``Properties60`` hold the rest transform: ``Lcl Translation``, ``Lcl Rotation`` (degrees),
  ``Lcl Scaling``, ``PreRotation``, ``PostRotation``, ``RotationOrder`` (0 XYZ, 1 XZY, 2 YZX,
  3 YXZ, 4 ZXY, 5 ZYX; FBX's "XYZ" applies X first: R = Rz Ry Rx), ``RotationOffset``,
  ``RotationPivot``, ``ScalingOffset``, ``ScalingPivot``.
- ``Connections/Connect: "OO", "Model::child", "Model::parent"`` give the tree.
- ``Takes/Take/Model: "Model::hip"/Channel: "Transform"/Channel: "T"|"R"|"S"/Channel: "X"``
  hold the animation: ``Key: time, value, L, time, value, L, ...`` with time in FBX ticks
  (46,186,158,000 per second); between keys ``L`` interpolates linearly and ``C`` holds the
  earlier key's value. A channel without keys keeps the node's ``Properties60`` value.

The local transform of a node (FBX SDK documentation, "Computing transformation matrix") is
``T · Roff · Rp · Rpre · R · Rpost⁻¹ · Rp⁻¹ · Soff · Sp · S · Sp⁻¹``, and a node's world
transform is its parent's times its own. ``load_fbx`` samples every animated node at the clip's
frame times (the take's ``LocalTime`` span, stepped by the keys' spacing), evaluates the
skeleton in the file's axes (``GlobalSettings/UpAxis``, Y or Z), and retargets it onto SMPL22
exactly as ``load_bvh`` does (``lab.io.retarget``: naming family detected from the joint names, pelvis path scaled to
SMPL22's legs, floor at z = 0). The rest pose is the nodes' ``Properties60`` transform, which
in these exports is the T-pose the skeleton was built in; a first frame equal to it (within
15° on the SMPL22-mapped joints, then a jump to frame 1) is the exporter's
added T-pose and is dropped (``_leading_rest_frame``).
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from ..geometry.rotations import euler_to_matrix, geodesic_angle
from ..geometry.skeleton import SMPL22
from ..motion import Motion
from .errors import MotionFormatError
from .retarget import fit_root, resolve_joint_map, retarget_to_smpl22, up_to_lab

__all__ = ["FBX_TICKS_PER_SECOND", "FbxNode", "FbxSkeleton", "parse_fbx_ascii", "read_fbx", "retarget_fbx", "load_fbx"]

FBX_TICKS_PER_SECOND = 46_186_158_000
# RotationOrder enum -> lab.geometry.rotations order (intrinsic, first letter outermost). FBX "XYZ"
# applies X first, so R = Rz Ry Rx: intrinsic "ZYX" with the angles reversed.
_ROTATION_ORDERS = {0: "XYZ", 1: "XZY", 2: "YZX", 3: "YXZ", 4: "ZXY", 5: "ZYX"}
_SKELETON_TYPES = {"Limb", "LimbNode", "Root", "Null", "Skeleton"}
_TOKEN = re.compile(r'"[^"]*"|[^\s,{}":;]+:|[{},]|;[^\n]*|[^\s,{}";]+')


@dataclass
class FbxNode:
    """One ``Name: values { children }`` node of an ASCII FBX file."""

    name: str
    values: list
    children: list[FbxNode]

    def first(self, name: str) -> FbxNode | None:
        return next((c for c in self.children if c.name == name), None)

    def all(self, name: str) -> list[FbxNode]:
        return [c for c in self.children if c.name == name]


def _value(tok: str):
    if tok[0] == '"':
        return tok[1:-1]
    try:
        return int(tok)
    except ValueError:
        pass
    try:
        return float(tok)
    except ValueError:
        return tok  # bare words: key interpolation letters (L, C, U), Y/N flags


def parse_fbx_ascii(text: str, path: str | os.PathLike = "<fbx>") -> FbxNode:
    """The node tree of an ASCII FBX text (a root node named ``""`` holds the top level)."""
    root = FbxNode("", [], [])
    stack, node = [root], None
    for m in _TOKEN.finditer(text):
        tok = m.group()
        if tok[0] == ";":
            continue
        if tok == "{":
            if node is None:
                raise MotionFormatError(path, f"'{{' without a node name at character {m.start()}")
            stack.append(node)
            node = None
        elif tok == "}":
            if len(stack) == 1:
                raise MotionFormatError(path, f"unbalanced braces: '}}' at character {m.start()} closes nothing")
            stack.pop()
            node = None
        elif tok == ",":
            continue
        elif tok.endswith(":") and tok[0] != '"':
            node = FbxNode(tok[:-1], [], [])
            stack[-1].children.append(node)
        else:
            if node is None:
                raise MotionFormatError(path, f"value {tok[:40]!r} at character {m.start()} belongs to no node")
            node.values.append(_value(tok))
    if len(stack) != 1:
        raise MotionFormatError(path, f"unbalanced braces: node {stack[-1].name!r} is never closed (file truncated?)")
    return root


@dataclass
class FbxSkeleton:
    """A skeleton and its animation read from an FBX file, in the file's units and axes.

    Attributes:
        path:    the file.
        names:   J node names (``Model::`` dropped), parents before children; ``names[0]`` is
                 the top of the skeleton (often the armature object above the hips).
        parents: J parent indices, -1 for the top.
        rest:    (J, 4, 4) float64 local rest transforms (``Properties60``).
        local:   (T, J, 4, 4) float64 local transforms at each frame.
        fps:     frames per second (from the keys' spacing).
        unit:    metres per file unit (``GlobalSettings/UnitScaleFactor`` centimetres).
        up:      the file's up axis, ``"y"`` or ``"z"`` (``GlobalSettings/UpAxis``).
    """

    path: Path
    names: list[str]
    parents: list[int]
    rest: np.ndarray
    local: np.ndarray
    fps: float
    unit: float
    up: str

    def positions(self) -> np.ndarray:
        """(T, J, 3) joint positions in the lab world (Z up), metres, as the file has them."""
        return self.world(self.local)[..., :3, 3] @ up_to_lab(self.up).numpy().T * self.unit

    def world(self, local: np.ndarray) -> np.ndarray:
        """(..., J, 4, 4) local -> world transforms."""
        out = np.empty_like(local)
        for j, p in enumerate(self.parents):
            out[..., j, :, :] = local[..., j, :, :] if p < 0 else out[..., p, :, :] @ local[..., j, :, :]
        return out


def _props(model: FbxNode) -> dict[str, list]:
    props = model.first("Properties60")
    out = {}
    for p in props.all("Property") if props is not None else []:
        if p.values and isinstance(p.values[0], str):
            out[p.values[0]] = p.values[3:]
    return out


def _vec(props: dict, key: str, default: float, path) -> np.ndarray:
    v = props.get(key)
    if v is None or v == []:
        return np.full(3, default)
    if len(v) != 3 or not all(isinstance(x, (int, float)) and math.isfinite(x) for x in v):
        raise MotionFormatError(path, f"property {key!r} must be 3 finite numbers, got {v[:6]!r}")
    return np.asarray(v, dtype=np.float64)


def _euler(deg: np.ndarray, order: int, path, name: str) -> np.ndarray:
    """(..., 3) FBX Euler angles (degrees, X Y Z) -> (..., 3, 3) with FBX's order semantics."""
    if order not in _ROTATION_ORDERS:
        raise MotionFormatError(path, f"node {name!r}: RotationOrder {order} is not supported (0..5: Euler orders)")
    fbx = _ROTATION_ORDERS[order]
    cols = ["XYZ".index(a) for a in reversed(fbx)]
    ang = torch.from_numpy(np.radians(deg[..., cols]))
    return euler_to_matrix(ang, fbx[::-1]).numpy()


def _translation(v: np.ndarray) -> np.ndarray:
    out = np.zeros(v.shape[:-1] + (4, 4))
    out[..., :, :] = np.eye(4)
    out[..., :3, 3] = v
    return out


def _linear(m: np.ndarray) -> np.ndarray:
    out = np.zeros(m.shape[:-2] + (4, 4))
    out[..., :3, :3] = m
    out[..., 3, 3] = 1.0
    return out


class _Model:
    """A Model node's static transform pieces; ``local(t, r, s)`` composes the FBX formula."""

    def __init__(self, name: str, node: FbxNode, path):
        p = _props(node)
        self.name = name
        self.order = int(p.get("RotationOrder", [0])[0]) if p.get("RotationOrder") else 0
        self.t, self.r, self.s = (_vec(p, "Lcl Translation", 0.0, path), _vec(p, "Lcl Rotation", 0.0, path),
                                  _vec(p, "Lcl Scaling", 1.0, path))
        eye = np.eye(3)
        self.pre = _euler(_vec(p, "PreRotation", 0.0, path), 0, path, name) if "PreRotation" in p else eye
        self.post_inv = _euler(_vec(p, "PostRotation", 0.0, path), 0, path, name).T if "PostRotation" in p else eye
        self.roff, self.rp = _vec(p, "RotationOffset", 0.0, path), _vec(p, "RotationPivot", 0.0, path)
        self.soff, self.sp = _vec(p, "ScalingOffset", 0.0, path), _vec(p, "ScalingPivot", 0.0, path)
        self.path = path

    def local(self, t: np.ndarray, r: np.ndarray, s: np.ndarray) -> np.ndarray:
        """(..., 3) translation, Euler degrees, scale -> (..., 4, 4) local transform."""
        R = self.pre @ _euler(r, self.order, self.path, self.name) @ self.post_inv
        S = np.zeros(s.shape[:-1] + (3, 3))
        S[..., [0, 1, 2], [0, 1, 2]] = s
        rot_part = _translation(self.rp) @ _linear(R) @ _translation(-self.rp)
        scale_part = _translation(self.sp) @ _linear(S) @ _translation(-self.sp)
        return _translation(t + self.roff) @ rot_part @ _translation(self.soff) @ scale_part


def _keys(channel: FbxNode, path, where: str) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(times in ticks, values, held) of one scalar channel, or None when it has no keys;
    ``held[k]`` is True for a constant ('C') key, whose value holds until the next key."""
    key = channel.first("Key")
    if key is None or not key.values:
        return None
    v = key.values
    times, vals, held, i = [], [], [], 0
    while i < len(v):
        if i + 2 >= len(v) or not isinstance(v[i], int) or not isinstance(v[i + 1], (int, float)):
            raise MotionFormatError(path, f"{where}: key {len(times)} is not 'time, value, interpolation'")
        interp = v[i + 2]
        if interp == "L":
            step = 3
        elif interp == "C":  # constant keys carry one more flag
            step = 4
        else:
            raise MotionFormatError(path, f"{where}: key interpolation {interp!r} is not supported "
                                          "(only linear 'L' and constant 'C'; bake the animation at every frame)")
        times.append(v[i])
        vals.append(float(v[i + 1]))
        held.append(interp == "C")
        i += step
    t, x = np.asarray(times, dtype=np.int64), np.asarray(vals)
    if not np.isfinite(x).all():
        raise MotionFormatError(path, f"{where}: a key value is NaN or inf")
    if (np.diff(t) <= 0).any():
        raise MotionFormatError(path, f"{where}: key times do not increase")
    return t, x, np.asarray(held)


def _sample(keys: tuple[np.ndarray, np.ndarray, np.ndarray] | None, default: float, times: np.ndarray) -> np.ndarray:
    """A channel's values at ``times`` (ticks): linear between keys, held after constant keys."""
    if keys is None:
        return np.full(len(times), default)
    t, x, held = keys
    out = np.interp(times.astype(np.float64), t.astype(np.float64), x)
    k = np.clip(np.searchsorted(t, times, side="right") - 1, 0, len(t) - 1)
    hold = held[k] & (times > t[k])
    out[hold] = x[k[hold]]
    return out


def read_fbx(path: str | os.PathLike, data: bytes | None = None) -> FbxSkeleton:
    """Parse and validate an ASCII FBX 6.x file's skeleton and its first take.

    ``data``: the file's bytes when they come from elsewhere (an archive member); ``path`` then
    only names it. Raises ``MotionFormatError`` naming the file for: a missing or binary file,
    FBX 7.x, broken syntax, no skeleton, no take or no keys, unsupported key interpolation,
    non-finite values.
    """
    path = Path(path)
    if data is None and not path.is_file():
        raise MotionFormatError(path, "file not found" if not path.exists() else "not a file")
    raw = path.read_bytes() if data is None else data
    if raw.startswith(b"Kaydara FBX Binary"):
        raise MotionFormatError(path, "binary FBX is not supported; export as ASCII FBX 6.1 or as BVH")
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise MotionFormatError(path, f"not a text FBX file (byte {e.start} is not UTF-8)") from None
    root = parse_fbx_ascii(text, path)
    header = root.first("FBXHeaderExtension")
    version = header.first("FBXVersion").values[0] if header is not None and header.first("FBXVersion") else None
    if not isinstance(version, int) or not 6000 <= version < 7000:
        raise MotionFormatError(path, f"FBXVersion {version} is not supported (this reader takes ASCII FBX 6.x)")

    objects = root.first("Objects")
    models = {}
    for node in objects.all("Model") if objects is not None else []:
        if len(node.values) >= 2 and str(node.values[0]).startswith("Model::") and node.values[1] in _SKELETON_TYPES:
            models[node.values[0][len("Model::"):]] = node
    parent_of = {}
    conns = root.first("Connections")
    for c in conns.all("Connect") if conns is not None else []:
        if len(c.values) == 3 and c.values[0] == "OO":
            child, parent = (str(v).removeprefix("Model::") for v in c.values[1:])
            if child in models:
                parent_of[child] = parent
    tops = [n for n in models if parent_of.get(n) not in models]
    if not models:
        raise MotionFormatError(path, "no skeleton: no Model of type Limb/LimbNode/Root/Null")

    takes = root.first("Takes")
    take = takes.first("Take") if takes is not None else None
    if take is None:
        raise MotionFormatError(path, "no animation: the file has no Takes/Take")
    animated = {str(m.values[0]).removeprefix("Model::"): m for m in take.all("Model") if m.values}
    # the skeleton is the tree that holds the animated nodes
    def subtree(n):
        out = [n]
        for c in [c for c in models if parent_of.get(c) == n]:
            out += subtree(c)
        return out
    trees = [subtree(t) for t in tops]
    tree = max(trees, key=lambda t: sum(n in animated for n in t))
    if not any(n in animated for n in tree):
        raise MotionFormatError(path, "the take animates no skeleton node")
    names = tree
    parents = [-1 if parent_of.get(n) not in names else names.index(parent_of[n]) for n in names]

    channels: dict[tuple[str, str, str], tuple[np.ndarray, np.ndarray, np.ndarray] | None] = {}
    for n in names:
        tr = animated[n].first("Channel") if n in animated else None
        for trs in tr.all("Channel") if tr is not None else []:
            for axis in trs.all("Channel"):
                where = f"take {take.values[0]!r}, node {n!r}, channel {trs.values[0]}.{axis.values[0]}"
                channels[(n, trs.values[0], axis.values[0])] = _keys(axis, path, where)
    key_times = [k[0] for k in channels.values() if k is not None]
    if not key_times:
        raise MotionFormatError(path, "the take has no keys")
    moving = [np.diff(t) for t in key_times if len(t) > 1]
    steps = np.concatenate(moving) if moving else None
    if steps is None or len(steps) == 0:
        raise MotionFormatError(path, "the take has a single frame; nothing moves")
    dt = int(np.median(steps))
    fps = FBX_TICKS_PER_SECOND / dt
    fps = float(round(fps)) if abs(fps - round(fps)) < 1e-4 * fps else fps
    span = take.first("LocalTime")
    t0 = min(int(t[0]) for t in key_times)
    t1 = max(int(t[-1]) for t in key_times)
    if span is not None and len(span.values) == 2 and all(isinstance(v, int) for v in span.values):
        t0, t1 = max(t0, span.values[0]), min(t1, span.values[1])
    n_frames = int(round((t1 - t0) / dt)) + 1
    if n_frames > 10_000_000 or n_frames < 1:
        raise MotionFormatError(path, f"take spans {n_frames} frames at {fps:g} fps; not a plausible clip")
    times = t0 + dt * np.arange(n_frames, dtype=np.int64)

    J = len(names)
    rest = np.empty((J, 4, 4))
    local = np.empty((n_frames, J, 4, 4))
    for j, n in enumerate(names):
        mdl = _Model(n, models[n], path)
        rest[j] = mdl.local(mdl.t, mdl.r, mdl.s)
        trs = []
        for kind, default in (("T", mdl.t), ("R", mdl.r), ("S", mdl.s)):
            trs.append(np.stack([_sample(channels.get((n, kind, a)), default[k], times)
                                 for k, a in enumerate("XYZ")], axis=-1))
        local[:, j] = mdl.local(*trs)

    settings = root.first("GlobalSettings")
    gs = _props(settings) if settings is not None else {}
    unit = 0.01 * float(gs.get("UnitScaleFactor", [1.0])[0])  # FBX units are centimetres
    up_axis = int(gs.get("UpAxis", [1])[0])
    if up_axis not in (1, 2):
        raise MotionFormatError(path, f"UpAxis {up_axis} (X up) is not supported")
    return FbxSkeleton(path, names, parents, rest, local, fps, unit, "y" if up_axis == 1 else "z")


def _rotation_part(m: np.ndarray) -> np.ndarray:
    """(..., 4, 4) transforms -> (..., 3, 3) rotations, the nodes' scale divided out of each column."""
    r = m[..., :3, :3]
    return r / np.linalg.norm(r, axis=-2, keepdims=True)


def _leading_rest_frame(skel: FbxSkeleton, joints: list[int]) -> bool:
    """Is frame 0 the rest pose on ``joints``, followed by a jump (an exporter's added T-pose)?

    Frame 0 must be within 15° of the rest transform on every SMPL22-mapped joint (the
    library's T-pose frames hold the legs up to 9° off it: 91_01), and the mean step over those
    joints from frame 0 to 1 must exceed 10° and be more than 3x the mean step from frame 1 to
    2. Measured on the library: 23-37° against 1.5-7°; real motion changes smoothly, so a clip
    that really starts with the arms out keeps its first frame.
    """
    if len(skel.local) < 3 or not joints:
        return False
    R = torch.from_numpy(_rotation_part(skel.local[:3, joints]))
    rest = torch.from_numpy(_rotation_part(skel.rest[joints]))
    near_rest = math.degrees(float(geodesic_angle(R[0], rest).max())) < 15.0
    jump, after = (math.degrees(float(geodesic_angle(R[k + 1], R[k]).mean())) for k in (0, 1))
    return near_rest and jump > 10.0 and jump > 3.0 * after


def retarget_fbx(skel: FbxSkeleton, *, skip_first_frame: bool | str = "auto",
                 joint_map: dict[str, str] | None = None, scale_root: bool = True,
                 floor: str | None = "auto", name: str | None = None) -> tuple[Motion, list[int]]:
    """``load_fbx`` on a parsed file: (Motion on SMPL22, SMPL22 -> source joint indices).

    Drops a leading T-pose frame from ``skel`` itself (``skel.local`` then matches the motion).
    """
    if skip_first_frame not in ("auto", True, False):
        raise ValueError(f"skip_first_frame must be 'auto', True or False, got {skip_first_frame!r}")
    src, _ = resolve_joint_map(skel.names, joint_map)
    mapped = [s for s in src if s >= 0]
    if skip_first_frame is True or (skip_first_frame == "auto" and _leading_rest_frame(skel, mapped)):
        if len(skel.local) < 2:
            raise MotionFormatError(skel.path, "only one frame, and skip_first_frame would drop it")
        skel.local = skel.local[1:]
    A = up_to_lab(skel.up).numpy()
    world = skel.world(skel.local)
    world_rest = skel.world(skel.rest)
    # rotations without the nodes' scale, relative to the rest orientation: rest frame -> world
    glob = torch.from_numpy(A @ _rotation_part(world) @ np.swapaxes(_rotation_part(world_rest), -1, -2))
    pos = torch.from_numpy(world[..., :3, 3] @ A.T * skel.unit)
    rest = torch.from_numpy(world_rest[:, :3, 3])
    rot22, pelvis = retarget_to_smpl22(glob, pos, rest, src, path=skel.path)
    pelvis = fit_root(rot22, pelvis, rest, src, skel.unit, scale_root=scale_root, floor=floor)
    name = skel.path.stem if name is None else name
    return Motion(pelvis.float(), rot22.float(), skel.fps, SMPL22, name), src


def load_fbx(path: str | os.PathLike, *, skip_first_frame: bool | str = "auto",
             joint_map: dict[str, str] | None = None, scale_root: bool = True,
             floor: str | None = "auto", name: str | None = None) -> Motion:
    """Load an ASCII FBX 6.x animation as a ``Motion`` (float32) on ``SMPL22``.

    Args:
        path:             the ``.fbx`` file.
        skip_first_frame: ``"auto"``, ``True`` or ``False``: drop a leading rest-pose frame
                          (``"auto"``: frame 0 near the rest pose, then a jump; see the module docstring).
        joint_map:        source joint name -> SMPL22 joint name; ``None`` detects the naming
                          family (``lab.io.retarget``).
        scale_root:       scale the pelvis path by SMPL22's leg length over the source's.
        floor:            ``"auto"`` puts the floor at z = 0, ``None`` keeps the file's height.
        name:             ``Motion.name`` (default: the file stem).

    Returns:
        ``Motion`` with ``trans`` (T, 3) the pelvis in lab-world metres (Z up) and ``rot``
        (T, 22, 3, 3) SMPL22 local rotations, root global, at the file's frame rate.
    """
    motion, _ = retarget_fbx(read_fbx(path), skip_first_frame=skip_first_frame, joint_map=joint_map,
                             scale_root=scale_root, floor=floor, name=name)
    return motion
