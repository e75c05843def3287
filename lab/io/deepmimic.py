"""DeepMimic motion files (``humanoid3d_*.txt``), retargeted onto ``SMPL22``.

The format (Peng et al., *DeepMimic*, SIGGRAPH 2018; the files ship in the ``pybullet`` wheel
under ``pybullet_data/data/motions/``) is JSON::

    {"Loop": "wrap" | "none", "Frames": [[duration, root_pos(3), root_rot(4), chest(4),
     neck(4), right_hip(4), right_knee(1), right_ankle(4), right_shoulder(4), right_elbow(1),
     left_hip(4), left_knee(1), left_ankle(4), left_shoulder(4), left_elbow(1)], ...]}

44 numbers a frame (``HUMANOID3D_LAYOUT``, checked against ``pybullet_envs/deep_mimic/env/
humanoid_pose_interpolator.py``). World and body frame are **Y up**; the character faces
**+X** and its right side is **+Z**. Quaternions are w, x, y, z and not always unit (we
normalise them). ``duration`` is the time from this frame to the next, in seconds; the last
frame's is unused (usually 0). Knees and elbows are 1-DoF hinge angles (radians) about the
joint's local **Z** axis (the URDF's ``<axis xyz="0 0 1"/>``). The rest pose (all rotations
identity) stands with the **arms hanging down**; SMPL's rest pose is a T-pose.

Retargeting (``retarget_to_smpl22``): for every SMPL22 joint driven by a source joint
(``SMPL22_FROM_DEEPMIMIC``), its world orientation is

    G_smpl[j] = W @ G_src[src(j)] @ C_j,

where ``W`` rotates the Y-up world into the lab's Z-up world and ``C_j`` is a constant
rest-pose correction: the body-frame change ``C_BODY`` (SMPL faces +Z with left +X, the source
faces +X with left -Z) followed by the smallest rotation that turns SMPL's rest bone of ``j``
onto the source's rest bone. So each mapped bone points exactly the way the source bone points,
on every frame, and the twist about the bone is the source's (for the arms the correction is
the 90° that lowers the T-pose arm). Local rotations follow as ``R_j = G_parent^T G_j``.
SMPL22 joints the source lacks: ``spine1``/``spine2`` share the pelvis-to-``spine3`` rotation
equally (a smooth spine bend); collars, head, wrists and toes keep identity locals.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

from ..geometry.rotations import axis_angle_to_matrix, matrix_to_axis_angle, quat_to_matrix, slerp
from ..geometry.skeleton import SMPL22, Skeleton, forward_kinematics
from ..motion import Motion
from .errors import FLOAT32_MAX, FPS_RANGE, MAX_FRAMES, MAX_SECONDS, MotionFormatError, check_fps, short

__all__ = [
    "HUMANOID3D",
    "HUMANOID3D_LAYOUT",
    "SMPL22_FROM_DEEPMIMIC",
    "FRAME_WIDTH",
    "read_deepmimic",
    "load_deepmimic_source",
    "retarget_to_smpl22",
    "load_deepmimic",
    "Y_UP_TO_Z_UP",
    "C_BODY",
    "global_rotations",
    "rest_corrections",
    "source_in_lab_world",
]

# --- the source character -----------------------------------------------------------------
# (name, number of values) in frame order after the duration; root position is 3 numbers.
HUMANOID3D_LAYOUT: tuple[tuple[str, int], ...] = (
    ("root_pos", 3), ("root", 4), ("chest", 4), ("neck", 4),
    ("right_hip", 4), ("right_knee", 1), ("right_ankle", 4), ("right_shoulder", 4), ("right_elbow", 1),
    ("left_hip", 4), ("left_knee", 1), ("left_ankle", 4), ("left_shoulder", 4), ("left_elbow", 1),
)
FRAME_WIDTH = 1 + sum(n for _, n in HUMANOID3D_LAYOUT)  # 44

# The humanoid3d tree: joint origins of pybullet_data/humanoid/humanoid.urdf times the
# globalScaling=0.25 with which pybullet's DeepMimic env loads it (metres, Y up, facing +X,
# right = +Z). The last seven entries are sites without a DoF: the head centre (the neck
# link's sphere), the wrists (fixed URDF joints) and the toe/heel at the bottom front/back of
# the foot box (box centre (0.18, -0.09, 0) and size 0.708 x 0.22 in URDF units).
_H3D = (
    ("root", -1, (0.0, 0.0, 0.0)),
    ("chest", 0, (0.0, 0.236151, 0.0)),
    ("neck", 1, (0.0, 0.223894, 0.0)),
    ("right_hip", 0, (0.0, 0.0, 0.084887)),
    ("right_knee", 3, (0.0, -0.421546, 0.0)),
    ("right_ankle", 4, (0.0, -0.40987, 0.0)),
    ("right_shoulder", 1, (-0.02405, 0.2435, 0.18311)),
    ("right_elbow", 6, (0.0, -0.274788, 0.0)),
    ("left_hip", 0, (0.0, 0.0, -0.084887)),
    ("left_knee", 8, (0.0, -0.421546, 0.0)),
    ("left_ankle", 9, (0.0, -0.40987, 0.0)),
    ("left_shoulder", 1, (-0.02405, 0.2435, -0.18311)),
    ("left_elbow", 11, (0.0, -0.274788, 0.0)),
    ("head", 2, (0.0, 0.175, 0.0)),
    ("right_wrist", 7, (0.0, -0.258947, 0.0)),
    ("left_wrist", 12, (0.0, -0.258947, 0.0)),
    ("right_toe", 5, (0.1335, -0.05, 0.0)),
    ("right_heel", 5, (-0.0435, -0.05, 0.0)),
    ("left_toe", 10, (0.1335, -0.05, 0.0)),
    ("left_heel", 10, (-0.0435, -0.05, 0.0)),
)
HUMANOID3D = Skeleton(
    tuple(n for n, _, _ in _H3D), tuple(p for _, p, _ in _H3D), torch.tensor([o for _, _, o in _H3D])
)
_HINGES = ("right_knee", "right_elbow", "left_knee", "left_elbow")  # 1-DoF about local Z
# Standing rest height of the source root above its ground: hip-to-ankle + ankle-to-sole.
_SOURCE_STANDING_HEIGHT = 0.421546 + 0.40987 + 0.05

# --- the map onto SMPL22 ------------------------------------------------------------------
# SMPL22 joint -> the DeepMimic joint whose world orientation drives it. Override with
# ``retarget_to_smpl22(..., joint_map=...)``.
SMPL22_FROM_DEEPMIMIC: dict[str, str] = {
    "pelvis": "root",
    "spine3": "chest",
    "neck": "neck",
    "left_hip": "left_hip", "right_hip": "right_hip",
    "left_knee": "left_knee", "right_knee": "right_knee",
    "left_ankle": "left_ankle", "right_ankle": "right_ankle",
    "left_shoulder": "left_shoulder", "right_shoulder": "right_shoulder",
    "left_elbow": "left_elbow", "right_elbow": "right_elbow",
}
# The bone each driven joint aims along: SMPL22 joint -> child, source joint -> child/site.
# The ankles have no aim: the source foot box has no ball-of-foot site, so the foot keeps
# SMPL's own rest shape relative to the source foot (C = C_BODY: flat sole, toes slightly out).
_SMPL_AIM = {
    "pelvis": "spine1", "spine3": "neck", "neck": "head",
    "left_hip": "left_knee", "right_hip": "right_knee", "left_knee": "left_ankle", "right_knee": "right_ankle",
    "left_shoulder": "left_elbow", "right_shoulder": "right_elbow",
    "left_elbow": "left_wrist", "right_elbow": "right_wrist",
}
_SOURCE_AIM = {
    "root": "chest", "chest": "neck", "neck": "head",
    "left_hip": "left_knee", "right_hip": "right_knee", "left_knee": "left_ankle", "right_knee": "right_ankle",
    "left_shoulder": "left_elbow", "right_shoulder": "right_elbow",
    "left_elbow": "left_wrist", "right_elbow": "right_wrist",
}
# Unmapped SMPL22 joints that share the rotation of the next driven joint below them in the
# chain (spine1 and spine2 bend with spine3); all other unmapped joints keep identity locals.
_SPREAD = ("spine1", "spine2", "spine3")

# World: Y up (source) -> Z up (lab/AMASS): +90° about X, (x, y, z) -> (x, -z, y). The source
# walks along +X; in the lab it still does, with its left on +Y.
Y_UP_TO_Z_UP = torch.tensor([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]], dtype=torch.float64)
# Body frame: SMPL rest axes (left +X, up +Y, forward +Z) -> source rest axes (left -Z, up +Y,
# forward +X); columns are the images of SMPL's x, y, z. (= +90° about Y.)
C_BODY = torch.tensor([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]], dtype=torch.float64)


# --- reading ------------------------------------------------------------------------------
def read_deepmimic(path: str | os.PathLike) -> dict:
    """Read and validate a DeepMimic motion file.

    Returns ``{"frames": (T, 44) float64 ndarray, "loop": str | None}``; quaternions are left
    as stored. Raises ``MotionFormatError`` naming the file and the problem for a missing
    file, bad JSON, a missing ``"Frames"`` key, a frame of the wrong width, a non-number,
    NaN/inf, a zero quaternion or a non-positive frame duration.
    """
    path = Path(path)
    if not path.is_file():
        raise MotionFormatError(path, "file not found")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise MotionFormatError(path, "not a text file (DeepMimic motions are JSON)") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as e:
        raise MotionFormatError(
            path, f"not valid JSON ({e.msg} at line {e.lineno}, column {e.colno}); truncated or another format?"
        ) from None
    except RecursionError:
        raise MotionFormatError(path, "JSON nested too deeply to be a motion file") from None
    except ValueError:  # json's other ValueError: an integer longer than Python converts
        raise MotionFormatError(path, f"a number of more than {sys.get_int_max_str_digits()} digits") from None
    if not isinstance(data, dict):
        raise MotionFormatError(path, f"expected a JSON object with a 'Frames' key, got a JSON {type(data).__name__}")
    if "Frames" not in data:
        raise MotionFormatError(path, f"missing key 'Frames' (keys present: {', '.join(sorted(data)) or 'none'})")
    rows = data["Frames"]
    if not isinstance(rows, list) or not rows:
        raise MotionFormatError(path, "'Frames' must be a non-empty list of frames")
    for i, row in enumerate(rows):
        if not isinstance(row, list):
            raise MotionFormatError(path, f"frame {i} is a {type(row).__name__}, expected a list of numbers")
        if len(row) != FRAME_WIDTH:
            raise MotionFormatError(
                path, f"frame {i} has {len(row)} numbers; expected {FRAME_WIDTH} (the humanoid3d layout)"
            )
        for c, v in enumerate(row):
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise MotionFormatError(path, f"frame {i} contains a non-number ({short(v)})")
            if not abs(v) <= FLOAT32_MAX:  # NaN, inf, 1e39 and 10**400 (an int numpy cannot convert)
                raise MotionFormatError(path, f"frame {i}, column {c} is NaN or inf in float32 ({short(v)})")
    frames = np.asarray(rows, dtype=np.float64)
    q_cols = _quat_columns()
    norms = np.stack([np.linalg.norm(frames[:, c : c + 4], axis=1) for c in q_cols], axis=1)
    if (norms < 1e-6).any():
        i, k = np.argwhere(norms < 1e-6)[0]
        raise MotionFormatError(path, f"frame {i}: quaternion at column {q_cols[k]} is zero")
    if len(frames) > 1 and (frames[:-1, 0] <= 0).any():
        i = int(np.argwhere(frames[:-1, 0] <= 0)[0, 0])
        raise MotionFormatError(path, f"frame {i} has non-positive duration {frames[i, 0]}")
    longest = 1.0 / FPS_RANGE[0]  # a longer frame is a gap in the recording, which resampling would fill
    if len(frames) > 1 and (frames[:-1, 0] > longest).any():
        i = int(np.argwhere(frames[:-1, 0] > longest)[0, 0])
        raise MotionFormatError(path, f"frame {i} lasts {frames[i, 0]:g} s; a frame lasts at most {longest:g} s "
                                      f"({FPS_RANGE[0]:g}-{FPS_RANGE[1]:g} fps): a gap in the recording?")
    if frames[:-1, 0].sum() > MAX_SECONDS:
        raise MotionFormatError(path, f"lasts {frames[:-1, 0].sum() / 3600:.3g} h; at most {MAX_SECONDS / 3600:g} h "
                                      "are read")
    return {"frames": frames, "loop": data.get("Loop")}


def _quat_columns() -> list[int]:
    cols, c = [], 1
    for _, n in HUMANOID3D_LAYOUT:
        if n == 4:
            cols.append(c)
        c += n
    return cols


def _frames_to_pose(frames: Tensor) -> tuple[Tensor, Tensor]:
    """(T, 44) -> root position (T, 3) and local rotations (T, J_src, 3, 3) on HUMANOID3D."""
    T = frames.shape[0]
    rot = torch.eye(3, dtype=frames.dtype).repeat(T, HUMANOID3D.num_joints, 1, 1)
    c = 1
    root_pos = None
    for name, n in HUMANOID3D_LAYOUT:
        v = frames[:, c : c + n]
        c += n
        if name == "root_pos":
            root_pos = v
            continue
        j = HUMANOID3D.index(name)
        if n == 4:
            rot[:, j] = quat_to_matrix(v)  # normalises
        else:  # hinge about local Z
            rot[:, j] = axis_angle_to_matrix(torch.nn.functional.pad(v, (2, 0)))
    return root_pos, rot


def _uniform_fps(durations: np.ndarray) -> float:
    """1 / median frame duration, snapped to an integer rate when within 0.1% of one."""
    if len(durations) == 0:
        return 30.0
    fps = 1.0 / float(np.median(durations))
    return float(round(fps)) if abs(fps - round(fps)) < 1e-3 * fps else fps


def load_deepmimic_source(path: str | os.PathLike, fps: float | None = None, name: str | None = None) -> Motion:
    """The DeepMimic clip on its own skeleton ``HUMANOID3D`` (Y-up world, metres), float64.

    The per-frame durations are resampled by time to a uniform ``fps`` (default: 1 / median
    duration, snapped to an integer rate, e.g. 60, 30, 24 or 16): root position linearly,
    rotations by slerp (hinges thereby linearly in angle), as DeepMimic itself interpolates.
    """
    path = Path(path)
    frames = torch.from_numpy(read_deepmimic(path)["frames"])
    dur = frames[:-1, 0].numpy()
    fps = check_fps(path, _uniform_fps(dur) if fps is None else fps,
                    "1 / the median frame duration:" if fps is None else "the fps argument")
    root_pos, rot = _frames_to_pose(frames)
    t_src = np.concatenate([[0.0], np.cumsum(dur)])
    # A hundredth-of-a-frame tolerance keeps the last frame when the durations are a rounded
    # 1/fps (e.g. 0.033332 s at 30 fps); its sample time is clamped onto the last frame.
    n = int(t_src[-1] * fps + 1e-2) + 1
    if n > MAX_FRAMES:
        raise MotionFormatError(path, f"{t_src[-1]:.6g} s at {fps:g} fps are {n} frames; at most {MAX_FRAMES} are read")
    t = np.minimum(np.arange(n) / fps, t_src[-1])
    i0 = np.clip(np.searchsorted(t_src, t, side="right") - 1, 0, len(t_src) - 1)
    i1 = np.minimum(i0 + 1, len(t_src) - 1)
    span = np.where(i1 > i0, t_src[i1] - t_src[i0], 1.0)
    w = torch.from_numpy(np.clip((t - t_src[i0]) / span, 0.0, 1.0))
    i0, i1 = torch.from_numpy(i0), torch.from_numpy(i1)
    trans = (1 - w)[:, None] * root_pos[i0] + w[:, None] * root_pos[i1]
    rot = slerp(rot[i0], rot[i1], w[:, None].expand(n, HUMANOID3D.num_joints))
    return Motion(trans, rot, fps, HUMANOID3D, name if name is not None else _clip_name(path))


def _clip_name(path: Path) -> str:
    stem = path.stem
    return stem[len("humanoid3d_"):] if stem.startswith("humanoid3d_") else stem


# --- retargeting --------------------------------------------------------------------------
def global_rotations(skeleton: Skeleton, rot: Tensor) -> Tensor:
    """(..., J, 3, 3) local rotations -> (..., J, 3, 3) world orientations G_j = G_parent R_j."""
    glob = [rot[..., 0, :, :]]
    for j in range(1, skeleton.num_joints):
        glob.append(glob[skeleton.parents[j]] @ rot[..., j, :, :])
    return torch.stack(glob, dim=-3)


def _min_rotation(a: Tensor, b: Tensor) -> Tensor:
    """Smallest rotation (3, 3) taking direction a onto direction b (neither need be unit)."""
    a, b = a / a.norm(), b / b.norm()
    axis = torch.linalg.cross(a, b)
    s, c = axis.norm(), (a * b).sum()
    if s < 1e-12:
        if c > 0:
            return torch.eye(3, dtype=a.dtype)
        raise ValueError("cannot align opposite bone directions unambiguously")
    return axis_angle_to_matrix(axis / s * torch.atan2(s, c))


def rest_corrections(joint_map: dict[str, str] = SMPL22_FROM_DEEPMIMIC) -> dict[str, Tensor]:
    """C_j (3, 3) float64 for each driven SMPL22 joint: SMPL rest frame -> source joint frame.

    C_j = (smallest rotation taking C_BODY @ smpl_bone onto source_bone) @ C_BODY, with
    both bones taken from the rest offsets; joints without an aim get C_BODY.
    """
    out = {}
    smpl_off = SMPL22.offsets.double()
    src_off = HUMANOID3D.offsets.double()
    for tgt, src in joint_map.items():
        C = C_BODY
        if tgt in _SMPL_AIM and src in _SOURCE_AIM:
            d_t = C_BODY @ smpl_off[SMPL22.index(_SMPL_AIM[tgt])]
            d_s = src_off[HUMANOID3D.index(_SOURCE_AIM[src])]
            C = _min_rotation(d_t, d_s) @ C_BODY
        out[tgt] = C
    return out


def _leg_length(skel: Skeleton) -> float:
    """Hip-to-knee plus knee-to-ankle rest length of the left leg, metres."""
    off = skel.offsets.double()
    return float(off[skel.index("left_knee")].norm() + off[skel.index("left_ankle")].norm())


def retarget_to_smpl22(source: Motion, joint_map: dict[str, str] | None = None, name: str | None = None) -> Motion:
    """Retarget a ``HUMANOID3D`` motion (Y up) onto ``SMPL22`` (Z-up world, ground z = 0).

    Rotations: see the module docstring. Translation: the source root is the hip centre, so
    the SMPL22 pelvis is put where the scaled source root puts SMPL's hip centre,

        pelvis = s · W p_root + (0, 0, dz) − G_pelvis h,

    with ``s`` = SMPL22 leg length / source leg length (horizontal speed scales with it), ``h``
    the SMPL22 hip-centre offset, and ``dz`` fixed once on the source rest pose standing on its
    ground (root at hip + shin + 5 cm sole): there the SMPL22 feet (``*_foot``, the ball of the
    foot, which in the lab's rest pose is at sole level) sit at z = 0. No per-clip fitting, so
    jumps keep their air time and lying poses their height.

    Returns a float32 ``Motion`` with the source's fps.
    """
    joint_map = dict(SMPL22_FROM_DEEPMIMIC if joint_map is None else joint_map)
    for tgt, src in joint_map.items():  # KeyError names the joint and the choices
        SMPL22.index(tgt)
        HUMANOID3D.index(src)
    if "pelvis" not in joint_map:
        raise ValueError("joint_map must drive 'pelvis' (the root)")
    rot_l = _retarget_rotations(source.rot.double(), joint_map)
    s, h, dz = _placement(joint_map)
    pelvis = s * source.trans.double() @ Y_UP_TO_Z_UP.T - (rot_l[:, 0] @ h[:, None])[..., 0]
    pelvis[:, 2] += dz
    return Motion(pelvis.float(), rot_l.float(), source.fps, SMPL22, source.name if name is None else name)


def source_in_lab_world(source: Motion, joint_map: dict[str, str] | None = None) -> Tensor:
    """(T, J_src, 3) source joint positions placed as ``retarget_to_smpl22`` places the body.

    Scaled by ``s``, rotated into the Z-up world and lifted by ``dz`` (see there), so they can
    be drawn over, or compared with, the retargeted SMPL22 joints (float64).
    """
    s, _, dz = _placement(dict(SMPL22_FROM_DEEPMIMIC if joint_map is None else joint_map))
    p = s * forward_kinematics(HUMANOID3D, source.rot.double(), source.trans.double()) @ Y_UP_TO_Z_UP.T
    p[..., 2] += dz
    return p


def _placement(joint_map: dict[str, str]) -> tuple[float, Tensor, float]:
    """Scale s, SMPL22 hip-centre offset h (3,) and ground lift dz of ``retarget_to_smpl22``."""
    s = _leg_length(SMPL22) / _leg_length(HUMANOID3D)
    h = SMPL22.offsets.double()[[SMPL22.index("left_hip"), SMPL22.index("right_hip")]].mean(0)
    return s, h, _ground_offset(joint_map, s, h)


def _ground_offset(joint_map: dict[str, str], s: float, h: Tensor) -> float:
    """dz that puts the lowest SMPL22 foot joint at z = 0 for the source rest pose standing."""
    rest = torch.eye(3, dtype=torch.float64).repeat(1, HUMANOID3D.num_joints, 1, 1)
    rot_l = _retarget_rotations(rest, joint_map)
    pelvis = torch.tensor([[0.0, 0.0, s * _SOURCE_STANDING_HEIGHT]], dtype=torch.float64)
    pelvis = pelvis - (rot_l[:, 0] @ h[:, None])[..., 0]
    p = forward_kinematics(SMPL22, rot_l, pelvis)
    feet = [SMPL22.index("left_foot"), SMPL22.index("right_foot")]
    return float(-p[0, feet, 2].min())


def _retarget_rotations(src_rot: Tensor, joint_map: dict[str, str]) -> Tensor:
    """(T, J_src, 3, 3) source locals -> (T, 22, 3, 3) SMPL22 locals (float64)."""
    G_src = global_rotations(HUMANOID3D, src_rot)
    C = rest_corrections(joint_map)
    W = Y_UP_TO_Z_UP
    target = {t: W @ G_src[:, HUMANOID3D.index(s)] @ C[t] for t, s in joint_map.items()}
    T = src_rot.shape[0]
    eye = torch.eye(3, dtype=torch.float64).expand(T, 3, 3)
    G: list[Tensor] = []
    local: list[Tensor] = []
    for j, name in enumerate(SMPL22.names):
        p = SMPL22.parents[j]
        Gp = G[p] if p >= 0 else eye
        if name in target:
            G.append(target[name])
        elif name in _SPREAD and (chain := _spread_chain(j, joint_map)) is not None:
            above, below, k = chain  # share Gp_above^T G_below equally over k joints
            delta = G[above].transpose(-1, -2) @ target[below]
            G.append(Gp @ axis_angle_to_matrix(matrix_to_axis_angle(delta) / k))
        else:
            G.append(Gp)  # identity local
        local.append(Gp.transpose(-1, -2) @ G[-1])
    return torch.stack(local, dim=1)


def _spread_chain(j: int, joint_map: dict[str, str]) -> tuple[int, str, int] | None:
    """For an unmapped spread joint j: (driven ancestor index, driven joint below, chain length).

    Walks down single children through unmapped spread joints to a driven joint, and up through
    unmapped spread joints to the driven (or identity) ancestor; ``k`` counts the joints from
    just below the ancestor to the driven one, inclusive, that share the rotation.
    """
    down = j
    while SMPL22.names[down] not in joint_map:
        kids = SMPL22.children(down)
        if len(kids) != 1 or SMPL22.names[down] not in _SPREAD:
            return None
        down = kids[0]
    up = j
    while SMPL22.names[SMPL22.parents[up]] in _SPREAD and SMPL22.names[SMPL22.parents[up]] not in joint_map:
        up = SMPL22.parents[up]
    above = SMPL22.parents[up]
    k, x = 1, down
    while x != up:
        x = SMPL22.parents[x]
        k += 1
    return above, SMPL22.names[down], k


def load_deepmimic(path: str | os.PathLike, name: str | None = None, fps: float | None = None,
                   joint_map: dict[str, str] | None = None) -> Motion:
    """Load a DeepMimic ``humanoid3d`` motion JSON as a ``Motion`` on ``SMPL22`` (Z up, float32).

    Args:
        path: the ``.txt``/``.json`` file.
        name: the motion's label (default: the file stem without ``humanoid3d_``).
        fps: uniform frame rate to resample the per-frame durations to (default: 1 / median
            duration, snapped to an integer: 60, 30, 24 or 16 fps for the pybullet clips).
        joint_map: SMPL22 joint -> DeepMimic joint (default ``SMPL22_FROM_DEEPMIMIC``).

    Raises ``MotionFormatError`` (naming the file and the problem) for bad input.
    """
    return retarget_to_smpl22(load_deepmimic_source(path, fps=fps, name=name), joint_map)
