"""Kinematic trees and forward kinematics (torch, batched).

The lab's body is the SMPL 22-body-joint tree (``SMPL22``): the joint names and parents
are those of the ``smplx`` package, the first 22 of ``smplx.joint_names.JOINT_NAMES``. The
rest offsets are the lab's **own** approximate T-pose for a 1.75 m adult, written down from
anthropometric proportions in metres; nothing is copied from SMPL model files (which are
licence-gated).

Rest frame. SMPL's rest pose is expressed in its own frame: **Y up, facing +Z, the body's
left on +X**. AMASS stores the root (pelvis) orientation that rotates this frame into the
Z-up world, so a rest skeleton drawn "Z up" would lie every AMASS body on its back. We keep
the offsets in SMPL's frame and let the root rotation do its job.

Translation. ``forward_kinematics`` takes the **pelvis** world position. AMASS ``trans`` is the
SMPL *model origin*; SMPL rotates the body about the pelvis joint, which sits at
``skeleton.root_offset`` from that origin, so ``pelvis = amass_trans + root_offset`` with no
rotation applied to the offset. ``lab.io.load_amass``/``save_amass`` do this conversion.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

__all__ = ["Skeleton", "SMPL22", "SMPL22_NAMES", "SMPL22_PARENTS", "forward_kinematics", "MIRROR_SMPL22",
           "heading_direction", "root_heading", "FOOT_CONTACT"]


SMPL22_NAMES: tuple[str, ...] = (
    "pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2",
    "left_ankle", "right_ankle", "spine3", "left_foot", "right_foot", "neck",
    "left_collar", "right_collar", "head", "left_shoulder", "right_shoulder",
    "left_elbow", "right_elbow", "left_wrist", "right_wrist",
)

SMPL22_PARENTS: tuple[int, ...] = (
    -1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19,
)

# Rest offsets of each joint from its parent, SMPL rest frame (Y up, facing +Z, left = +X),
# metres. Proportions of a ~1.75 m adult (pelvis-to-ground ≈ 0.93 m when standing).
# Entry 0 is the pelvis relative to the SMPL model origin (see module docstring).
_SMPL22_OFFSETS = (
    (0.000, -0.220, 0.025),   # pelvis (from model origin)
    (0.060, -0.085, -0.005),  # left_hip
    (-0.060, -0.085, -0.005),  # right_hip
    (0.000, 0.110, -0.020),   # spine1
    (0.040, -0.380, 0.005),   # left_knee
    (-0.040, -0.380, 0.005),  # right_knee
    (0.000, 0.130, 0.010),    # spine2
    (-0.010, -0.410, -0.040),  # left_ankle
    (0.010, -0.410, -0.040),  # right_ankle
    (0.000, 0.055, 0.000),    # spine3
    (0.030, -0.060, 0.125),   # left_foot (ball of the foot)
    (-0.030, -0.060, 0.125),  # right_foot
    (0.000, 0.215, -0.035),   # neck
    (0.075, 0.115, -0.010),   # left_collar
    (-0.075, 0.115, -0.010),  # right_collar
    (0.000, 0.090, 0.050),    # head
    (0.120, 0.040, -0.015),   # left_shoulder
    (-0.120, 0.040, -0.015),  # right_shoulder
    (0.260, 0.000, -0.020),   # left_elbow
    (-0.260, 0.000, -0.020),  # right_elbow
    (0.250, 0.000, 0.000),    # left_wrist
    (-0.250, 0.000, 0.000),   # right_wrist
)


@dataclass(frozen=True)
class Skeleton:
    """A kinematic tree.

    Attributes:
        names:   J joint names.
        parents: J parent indices, ``parents[0] == -1`` (the root), parents precede children.
        offsets: (J, 3) rest offset of each joint from its parent, metres, in the rest frame.
                 ``offsets[0]`` is the root's offset from the model origin (SMPL: the pelvis
                 position in the rest pose); FK itself does not use it.
    """

    names: tuple[str, ...]
    parents: tuple[int, ...]
    offsets: Tensor

    def __post_init__(self):
        J = len(self.names)
        if len(self.parents) != J or tuple(self.offsets.shape) != (J, 3):
            raise ValueError(
                f"Skeleton needs J names, J parents and (J,3) offsets; got {J}, "
                f"{len(self.parents)}, {tuple(self.offsets.shape)}"
            )
        if self.parents[0] != -1 or any(not (0 <= p < j) for j, p in enumerate(self.parents) if j):
            raise ValueError("parents must start with -1 and each parent must precede its child")

    @property
    def num_joints(self) -> int:
        return len(self.names)

    @property
    def root_offset(self) -> Tensor:
        """(3,) rest position of the root relative to the model origin."""
        return self.offsets[0]

    def index(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"no joint named {name!r} in this skeleton; joints: {', '.join(self.names)}") from None

    def children(self, j: int) -> list[int]:
        return [c for c, p in enumerate(self.parents) if p == j]

    def bones(self) -> list[tuple[int, int]]:
        """(parent, child) pairs, for drawing."""
        return [(p, c) for c, p in enumerate(self.parents) if p >= 0]

    def rest_positions(self) -> Tensor:
        """(J, 3) joint positions of the rest pose in the rest frame, root at the origin."""
        eye = torch.eye(3, dtype=self.offsets.dtype).expand(self.num_joints, 3, 3)
        return forward_kinematics(self, eye, torch.zeros(3, dtype=self.offsets.dtype))


def forward_kinematics(skeleton: Skeleton, rot: Tensor, trans: Tensor) -> Tensor:
    """Joint world positions from local rotations.

    Args:
        skeleton: the tree; its offsets are cast to ``rot``'s dtype/device.
        rot:   (..., J, 3, 3) local joint rotations; ``rot[..., 0, :, :]`` is the root's global
               orientation (rest frame -> world).
        trans: (..., 3) world position of the root joint (the pelvis), metres.

    Returns:
        (..., J, 3) joint positions in world metres. p_j = p_parent + G_parent @ offset_j,
        G_j = G_parent @ R_j.
    """
    offsets = skeleton.offsets.to(dtype=rot.dtype, device=rot.device)
    local = rot.unbind(-3)  # one view per joint; its backward stacks their gradients once
    glob = [local[0]]
    pos = [trans]
    for j in range(1, skeleton.num_joints):
        p = skeleton.parents[j]
        pos.append(pos[p] + (glob[p] @ offsets[j, :, None])[..., 0])
        glob.append(glob[p] @ local[j])
    return torch.stack(pos, dim=-2)


def heading_direction(left: Tensor, facing: Tensor, eps: float = 1e-8) -> Tensor:
    """The body's heading as a unit horizontal vector (cos psi, sin psi), shape (..., 2).

    ``left`` = R e_x and ``facing`` = R e_z (..., 3) are the root's left and facing axes in the
    Z-up world (SMPL's rest frame faces +Z with the left on +X; R is the root's global rotation).
    Two readings of the heading are summed, h = f_xy + Rz(-90 deg) l_xy = (f_x + l_y, f_y - l_x):
    the facing axis alone fails when the body bends forward (f near vertical: crawling, lying
    prone), the left axis alone when it lies on its side; the sum fails only if both are
    vertical at once, which a rotation cannot do. psi = atan2(h_y, h_x).
    """
    h = torch.stack([facing[..., 0] + left[..., 1], facing[..., 1] - left[..., 0]], dim=-1)
    return torch.nn.functional.normalize(h, dim=-1, eps=eps)  # h / max(|h|, eps)


def root_heading(R: Tensor) -> Tensor:
    """(..., 3, 3) root global rotations -> (..., 2) unit heading (cos psi, sin psi); see
    ``heading_direction``."""
    return heading_direction(R[..., :, 0], R[..., :, 2])


SMPL22 = Skeleton(SMPL22_NAMES, SMPL22_PARENTS, torch.tensor(_SMPL22_OFFSETS, dtype=torch.float32))

# SMPL22 foot joint -> the height (m, above the floor) below which it is on the floor: its planted
# height in the CMU corpus (toes 0.00-0.02 m, ankles 0.06-0.08 m: the 5th-30th percentiles over
# the training frames) + 2-3 cm. Used by ``lab.eval.plausibility`` (skating, contact) and ``lab.losses``.
FOOT_CONTACT = {SMPL22.index("left_ankle"): 0.09, SMPL22.index("right_ankle"): 0.09,
                SMPL22.index("left_foot"): 0.04, SMPL22.index("right_foot"): 0.04}


def _mirror_map(names: tuple[str, ...]) -> tuple[int, ...]:
    def swap(n: str) -> str:
        if n.startswith("left_"):
            return "right_" + n[5:]
        if n.startswith("right_"):
            return "left_" + n[6:]
        return n

    return tuple(names.index(swap(n)) for n in names)


# MIRROR_SMPL22[j] is the joint that j becomes under a left/right mirror.
MIRROR_SMPL22: tuple[int, ...] = _mirror_map(SMPL22_NAMES)
