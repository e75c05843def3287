"""Retargeting any humanoid skeleton's motion onto SMPL22, shared by the BVH and FBX loaders.

Three steps, each its own function:

1. **Which source joint is which SMPL22 joint.** ``resolve_joint_map`` finds, for each SMPL22
   joint, the source joint of that role. Without a ``joint_map`` the naming family is detected
   from the joint names (``detect_family``): every family in ``JOINT_MAP_FAMILIES`` is scored by
   how many of its names the file has, and the best one wins. Names are compared after
   ``canonical_joint_name`` (namespace such as ``mixamorig:`` dropped, lower case, ``_ . -``
   and spaces removed, a side marker turned into a ``left``/``right`` prefix: ``lThigh``,
   ``LHipJoint``, ``UpperLeg_L``, ``thigh_l``, ``Left Arm`` -> ``leftthigh``, ``lefthipjoint``,
   ``leftupperleg``, ``leftthigh``, ``leftarm``). Families differ where one name means two
   things: ``LeftShoulder`` is the clavicle in MotionBuilder/Mixamo names and the shoulder
   joint in CMU's 3ds-Max names; ``Chest`` is the upper spine in DAZ names and the middle one
   in 3ds-Max names. Joints with no SMPL22 role (``LHipJoint``, ``lButtock``, ``Neck1``, an
   extra ``joint_Root`` above the hips, fingers, eyes) stay unmapped and still move their
   children.
2. **Bone directions.** ``retarget_to_smpl22`` turns the source's global rotations and joint
   positions into SMPL22 local rotations whose bones point along the source bones.
3. **Proportions and floor.** ``fit_root`` scales the pelvis trajectory by SMPL22's leg length
   over the source's (so that a stride of the source's legs is a stride of SMPL22's: no foot
   sliding from a size mismatch) and puts the floor at z = 0: the floor is taken as the 5th
   percentile over frames of the lowest SMPL22 joint's height (robust to jumps, flips and the
   odd frame below ground; on a clip that spends most of its time in the air it is wrong, pass
   ``floor=None`` there and place the motion yourself).
"""

from __future__ import annotations

import os
import re

import torch
from torch import Tensor

from ..geometry.rotations import axis_angle_to_matrix
from ..geometry.skeleton import SMPL22, SMPL22_NAMES, forward_kinematics
from .errors import MotionFormatError

__all__ = [
    "JOINT_MAP_FAMILIES",
    "DEFAULT_JOINT_MAP",
    "FLOOR_PERCENTILE",
    "canonical_joint_name",
    "detect_family",
    "resolve_joint_map",
    "retarget_to_smpl22",
    "fit_root",
    "bone_direction_errors",
    "up_to_lab",
]


def _sided(pairs: list[tuple[str, str]], extra: dict[str, str] | None = None) -> dict[str, str]:
    """{left<src>: left_<dst>, right<src>: right_<dst>} for each (src, dst), plus ``extra``."""
    out = {f"{side}{src}": f"{side}_{dst}" for side in ("left", "right") for src, dst in pairs}
    return {**(extra or {}), **out}


# Naming family -> {canonical source name: SMPL22 joint}. Source names are canonical
# (``canonical_joint_name``), so "mixamorig:LeftUpLeg", "LeftUpLeg" and "Left_UpLeg" all match.
JOINT_MAP_FAMILIES: dict[str, dict[str, str]] = {
    # CMU's MotionBuilder-friendly BVH, SFU, LAFAN1 and Mixamo (after the namespace)
    "motionbuilder": _sided(
        [("upleg", "hip"), ("leg", "knee"), ("foot", "ankle"), ("toebase", "foot"), ("toe", "foot"),
         ("shoulder", "collar"), ("arm", "shoulder"), ("forearm", "elbow"), ("hand", "wrist")],
        {"hips": "pelvis", "spine": "spine1", "spine1": "spine2", "spine2": "spine3", "neck": "neck", "head": "head"}),
    # CMU's 3ds-Max-friendly BVH (Hips, LHipJoint, LeftHip, LeftKnee, ..., LowerBack, Chest, Chest2)
    "3dsmax": _sided(
        [("hip", "hip"), ("knee", "knee"), ("ankle", "ankle"), ("toe", "foot"),
         ("collar", "collar"), ("shoulder", "shoulder"), ("elbow", "elbow"), ("wrist", "wrist")],
        {"hips": "pelvis", "lowerback": "spine1", "chest": "spine2", "chest2": "spine3", "neck": "neck",
         "head": "head"}),
    # DAZ / Poser (the CMU "Daz-friendly" BVH and the Huge FBX Mocap Library): hip, abdomen, chest, lThigh, ...
    "daz": _sided(
        [("thigh", "hip"), ("shin", "knee"), ("foot", "ankle"), ("toe", "foot"),
         ("collar", "collar"), ("shldr", "shoulder"), ("forearm", "elbow"), ("hand", "wrist")],
        {"hip": "pelvis", "abdomen": "spine1", "chest": "spine3", "neck": "neck", "head": "head"}),
    # game engines, Unity-humanoid style: UpperLeg_L, LowerLeg_L, Foot_L, Toes_L, Shoulder_L, UpperArm_L, ...
    "unity": _sided(
        [("upperleg", "hip"), ("lowerleg", "knee"), ("foot", "ankle"), ("toes", "foot"),
         ("shoulder", "collar"), ("upperarm", "shoulder"), ("lowerarm", "elbow"), ("hand", "wrist")],
        {"hips": "pelvis", "spine": "spine1", "chest": "spine2", "upperchest": "spine3", "neck": "neck",
         "head": "head"}),
    # game engines, Unreal style: pelvis, spine_01..03, thigh_l, calf_l, foot_l, ball_l, clavicle_l, ...
    "unreal": _sided(
        [("thigh", "hip"), ("calf", "knee"), ("foot", "ankle"), ("ball", "foot"),
         ("clavicle", "collar"), ("upperarm", "shoulder"), ("lowerarm", "elbow"), ("hand", "wrist")],
        {"pelvis": "pelvis", "spine01": "spine1", "spine02": "spine2", "spine03": "spine3",
         "neck01": "neck", "neck": "neck", "head": "head"}),
}
# The map the BVH loader used before families were detected (kept for ``{**DEFAULT_JOINT_MAP, ...}``).
DEFAULT_JOINT_MAP: dict[str, str] = JOINT_MAP_FAMILIES["motionbuilder"]

FLOOR_PERCENTILE = 5.0  # the floor: this percentile over frames of the lowest joint's height

# a side word at the start ("Left", "right"), a single l/r before a capital ("lThigh", "LHipJoint"),
# or a separated side at the end ("UpperLeg_L", "thigh_l", "arm.Left")
_SIDE_PREFIX = re.compile(r"^(?:([Ll]eft|LEFT|[Rr]ight|RIGHT)|([lLrR])(?=[A-Z]))")
_SIDE_SUFFIX = re.compile(r"[_.\s-]([lLrR]|[Ll]eft|[Rr]ight|LEFT|RIGHT)$")


def canonical_joint_name(name: str) -> str:
    """A joint name reduced to a comparable form: ``"mixamorig:LeftUpLeg"`` -> ``"leftupleg"``.

    Drops a ``namespace:`` prefix, turns a side marker into a ``left``/``right`` prefix (a lower
    or upper ``l``/``r`` before a capital, ``Left``/``Right`` at the start, ``_L``/``.l``/``_Left``
    at the end), then lower-cases and removes ``_ . -`` and spaces.
    """
    n = name.split(":")[-1].strip()
    side = ""
    m = _SIDE_SUFFIX.search(n)
    if m:
        side, n = m.group(1), n[:m.start()]
    else:
        m = _SIDE_PREFIX.match(n)
        if m:
            side, n = m.group(0), n[m.end():]
    side = {"l": "left", "r": "right"}.get(side.lower(), side.lower())
    return side + re.sub(r"[_.\s-]", "", n).lower()


def detect_family(names: list[str]) -> tuple[str, int]:
    """(family, number of its names present) for the family of ``JOINT_MAP_FAMILIES`` that
    covers most of ``names``; ties go to the family listed first."""
    canon = {canonical_joint_name(n) for n in names}
    scores = {fam: len(canon & set(m)) for fam, m in JOINT_MAP_FAMILIES.items()}
    best = max(scores, key=lambda f: scores[f])
    return best, scores[best]


def resolve_joint_map(names: list[str], joint_map: dict[str, str] | None = None) -> tuple[list[int], str]:
    """SMPL22 joint -> source joint index (-1 when unmapped), and the map's name.

    ``joint_map`` (source name -> SMPL22 name, names compared canonically) replaces detection;
    ``None`` uses the detected family. The first source joint of a target wins.
    """
    if joint_map is None:
        label, _ = detect_family(names)
        lookup = JOINT_MAP_FAMILIES[label]
    else:
        bad = sorted(set(joint_map.values()) - set(SMPL22_NAMES))
        if bad:
            raise ValueError(f"joint_map targets must be SMPL22 joint names; not: {', '.join(bad)}")
        label, lookup = "joint_map", {canonical_joint_name(k): v for k, v in joint_map.items()}
    src = [-1] * SMPL22.num_joints
    for i, name in enumerate(names):
        target = lookup.get(canonical_joint_name(name))
        if target is not None and src[SMPL22.index(target)] < 0:
            src[SMPL22.index(target)] = i
    return src, label


def up_to_lab(up: str) -> Tensor:
    """A (3, 3) float64: a file's axes -> lab world (Z up). Y up: +90° about X, (x, y, z) -> (x, -z, y)."""
    if up == "y":
        return torch.tensor([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]], dtype=torch.float64)
    if up == "z":
        return torch.eye(3, dtype=torch.float64)
    raise ValueError(f"up must be 'y' or 'z', got {up!r}")


def _normalize(v: Tensor) -> Tensor:
    return v / v.norm(dim=-1, keepdim=True).clamp_min(1e-12)


def _swing(a: Tensor, b: Tensor) -> Tensor:
    """Smallest rotation (..., 3, 3) taking direction a (..., 3) onto direction b (..., 3)."""
    a, b = _normalize(a), _normalize(b)
    axis = torch.linalg.cross(a, b, dim=-1)
    s, c = axis.norm(dim=-1, keepdim=True), (a * b).sum(-1, keepdim=True)
    # a ≈ -b: any axis perpendicular to a will do for the half turn
    helper = torch.where(a[..., :1].abs() < 0.9, torch.tensor([1.0, 0, 0], dtype=a.dtype),
                         torch.tensor([0, 1.0, 0], dtype=a.dtype))
    axis = torch.where(s > 1e-9, axis / s.clamp_min(1e-12), _normalize(torch.linalg.cross(a, helper, dim=-1)))
    return axis_angle_to_matrix(axis * torch.atan2(s, c))


def _frame(left: Tensor, up: Tensor) -> Tensor:
    """Body frame (..., 3, 3) with columns (left, up', forward) from a left and a rough up vector."""
    x = _normalize(left)
    z = _normalize(torch.linalg.cross(x, up, dim=-1))
    return torch.stack([x, torch.linalg.cross(z, x, dim=-1), z], dim=-1)


def _primary_child(j: int) -> int | None:
    """The SMPL22 child that continues j's chain (spine3 -> neck; pelvis is handled apart)."""
    kids = SMPL22.children(j)
    if j == SMPL22.index("spine3"):
        return SMPL22.index("neck")
    return kids[0] if len(kids) == 1 else None


def _missing_roles(src: list[int], rest: Tensor) -> list[str]:
    need = [n for n in ("pelvis", "left_hip", "right_hip") if src[SMPL22.index(n)] < 0]
    spine = [SMPL22.index(n) for n in ("spine1", "spine2", "spine3", "neck", "head")]
    if src[0] < 0 or not any(src[j] >= 0 and (rest[src[j]] - rest[src[0]]).norm() > 1e-9 for j in spine):
        need.append("a spine, neck or head joint above the hips")
    return need


def retarget_to_smpl22(glob: Tensor, pos: Tensor, rest: Tensor, src: list[int], *,
                       path: str | os.PathLike = "<motion>") -> tuple[Tensor, Tensor]:
    """Retarget a source skeleton's motion onto SMPL22 by matching bone directions.

    Args:
        glob: (T, Js, 3, 3) source global joint rotations, rest frame -> lab world.
        pos:  (T, Js, 3) source joint positions, lab world, metres.
        rest: (Js, 3) source rest-pose joint positions in the source rest frame (any unit).
        src:  22 source joint indices, one per SMPL22 joint, -1 where unmapped.

    Returns:
        rot (T, 22, 3, 3) SMPL22 local rotations (root global) and pelvis positions (T, 3).

    Method. Root: a body frame (left = left hip − right hip, up = pelvis -> first mapped spine
    joint) is built for the source at every frame and for the SMPL22 rest pose; the pelvis
    rotation maps one onto the other (two directions fix all three angles). The same frame in
    the source *rest* pose gives B, the constant rotation from SMPL's rest frame to the source's.
    Other mapped joint j, source s, with c its next mapped joint down the chain: the constant
    rest correction C_j = swing(B·d_smpl -> d_src_rest) · B turns SMPL's rest bone onto the
    source's rest bone (this absorbs T-pose vs A-pose); the estimate G_s(t)·C_j keeps the source
    joint's twist, and a final swing makes the bone point exactly along the source bone
    p_c(t) − p_s(t). Mapped leaves (head, feet, wrists) and zero-length source bones keep
    G_s(t)·C_parent. Unmapped joints get the identity local rotation.
    """
    missing = _missing_roles(src, rest)
    if missing:
        raise MotionFormatError(path, f"cannot retarget onto SMPL22: no source joint for {', '.join(missing)}; "
                                      "pass joint_map= (source name -> SMPL22 name)")
    spine = [SMPL22.index(n) for n in ("spine1", "spine2", "spine3", "neck", "head")]
    up_j = next(j for j in spine if src[j] >= 0 and (rest[src[j]] - rest[src[0]]).norm() > 1e-9)
    tgt = SMPL22.rest_positions().to(glob.dtype)
    lh, rh = SMPL22.index("left_hip"), SMPL22.index("right_hip")
    F_t = _frame(tgt[lh] - tgt[rh], tgt[up_j] - tgt[0])
    B = _frame(rest[src[lh]] - rest[src[rh]], rest[src[up_j]] - rest[src[0]]) @ F_t.T
    G = [_frame(pos[:, src[lh]] - pos[:, src[rh]], pos[:, src[up_j]] - pos[:, src[0]]) @ F_t.T]
    C = [B]
    for j in range(1, SMPL22.num_joints):
        p, s = SMPL22.parents[j], src[j]
        if s < 0:
            G.append(G[p])
            C.append(C[p])
            continue
        c = _primary_child(j)
        while c is not None and src[c] < 0:
            c = _primary_child(c)
        d_src = rest[src[c]] - rest[s] if c is not None else None
        if c is None or d_src.norm() < 1e-9:
            C.append(C[p])
            G.append(glob[:, s] @ C[p])
            continue
        d_t = tgt[c] - tgt[j]  # SMPL rest chain j -> c, unmapped joints in between at identity
        C.append(_swing(B @ d_t, d_src) @ B)
        est = glob[:, s] @ C[j]
        G.append(_swing(est @ d_t, pos[:, src[c]] - pos[:, s]) @ est)
    G = torch.stack(G, 1)
    parents = list(SMPL22.parents)
    rot = torch.cat([G[:, :1], G[:, parents[1:]].transpose(-1, -2) @ G[:, 1:]], dim=1)
    return rot, pos[:, src[0]]


def _leg_length(rest: Tensor, chain: list[int]) -> float:
    """Sum of bone lengths along ``chain`` (joint indices into ``rest``, (J, 3))."""
    return float(sum((rest[b] - rest[a]).norm() for a, b in zip(chain, chain[1:])))


def fit_root(rot: Tensor, pelvis: Tensor, rest: Tensor, src: list[int], unit: float, *,
             scale_root: bool = True, floor: str | None = "auto") -> Tensor:
    """SMPL22 pelvis positions (T, 3) for retargeted local rotations, sized and floored.

    Args:
        rot:        (T, 22, 3, 3) SMPL22 local rotations from ``retarget_to_smpl22``.
        pelvis:     (T, 3) the source pelvis positions, lab world, metres.
        rest:       (Js, 3) source rest joint positions, source units; ``unit`` = metres per unit.
        src:        the joint map of ``resolve_joint_map``.
        scale_root: multiply the trajectory by SMPL22's leg length over the source's (pelvis ->
                    hip -> knee -> ankle, averaged over the two legs; unmapped knees or ankles
                    fall back to the next mapped joint down the leg).
        floor:      ``"auto"``: shift vertically so that the ``FLOOR_PERCENTILE``-th percentile of
                    the lowest SMPL22 joint's height is 0; ``None``: keep the source's z.
    """
    if floor not in ("auto", None):
        raise ValueError(f"floor must be 'auto' or None, got {floor!r}")
    pelvis = pelvis.clone()
    if scale_root:
        ratios = []
        tgt = SMPL22.rest_positions().to(rest.dtype)
        for side in ("left", "right"):
            chain = [0] + [SMPL22.index(f"{side}_{n}") for n in ("hip", "knee", "ankle")]
            chain = [j for j in chain if src[j] >= 0]
            src_len = _leg_length(rest, [src[j] for j in chain]) * unit
            if len(chain) >= 3 and src_len > 0:
                ratios.append(_leg_length(tgt, chain) / src_len)
        if ratios:
            pelvis = pelvis * (sum(ratios) / len(ratios))
    if floor == "auto":
        lowest = forward_kinematics(SMPL22, rot, pelvis)[..., 2].amin(-1)
        pelvis[:, 2] -= torch.quantile(lowest, FLOOR_PERCENTILE / 100.0)
    return pelvis


def bone_direction_errors(rot: Tensor, pelvis: Tensor, source_pos: Tensor, src: list[int]) -> tuple[Tensor, list[str]]:
    """Angles (T, B) in degrees between SMPL22 bones and the source bones they were fitted to.

    For each mapped SMPL22 joint j whose chain continues to a mapped joint c (the bones the
    retargeting aligns: thighs, shins, upper arms, forearms, collars, spine, neck), the angle
    between p_c − p_j of SMPL22 (FK of ``rot``, ``pelvis``) and of the source (``source_pos``
    (T, Js, 3), lab world). Direction only: the trajectory's scale and floor shift do not matter.
    Returns the angles and the bones' names ("left_knee->left_ankle", ...).
    """
    p = forward_kinematics(SMPL22, rot.to(source_pos.dtype), pelvis.to(source_pos.dtype))
    pairs = []
    for j in range(1, SMPL22.num_joints):
        c = _primary_child(j)
        while c is not None and src[c] < 0:
            c = _primary_child(c)
        if src[j] >= 0 and c is not None and (source_pos[:, src[c]] - source_pos[:, src[j]]).norm(dim=-1).min() > 1e-6:
            pairs.append((j, c))
    a = torch.stack([_normalize(p[:, c] - p[:, j]) for j, c in pairs], 1)
    b = torch.stack([_normalize(source_pos[:, src[c]] - source_pos[:, src[j]]) for j, c in pairs], 1)
    ang = torch.rad2deg(torch.arccos((a * b).sum(-1).clamp(-1, 1)))
    return ang, [f"{SMPL22_NAMES[j]}->{SMPL22_NAMES[c]}" for j, c in pairs]
