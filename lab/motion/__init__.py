"""``Motion``: a clip of body motion on a skeleton, and the paper's feature vector.

The paper (Sec. 3.1) represents a frame by the pelvis location t_i ∈ R³ and the body pose
θ_i ∈ R^132 (22 joints × 6D rotation). ``Motion.to_features`` / ``Motion.from_features``
convert to and from that 135-D vector.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field, replace

import torch
from torch import Tensor

from ..geometry.rotations import matrix_to_rot6d, rot6d_to_matrix, slerp
from ..geometry.skeleton import MIRROR_SMPL22, SMPL22, Skeleton, forward_kinematics

__all__ = ["Motion", "FEATURE_DIM", "TRANS_DIM", "POSE_DIM"]

TRANS_DIM = 3
POSE_DIM = 22 * 6
FEATURE_DIM = TRANS_DIM + POSE_DIM  # 135

# Left/right mirror in either frame: negate X. In the AMASS canonical frame X is the body's
# lateral axis; in SMPL's rest frame the body's left is +X.
_MIRROR = torch.diag(torch.tensor([-1.0, 1.0, 1.0]))


def _all_finite(t: Tensor) -> bool:
    """Whether a tensor holds no NaN and no inf (integer tensors always do). Every Motion, slice and
    resampled copy is checked, so it is one pass: ``aminmax`` propagates NaN, and a NaN, +inf or
    -inf anywhere shows in the smallest or the largest entry, without the boolean tensor of
    ``isfinite(t).all()`` (docs/PERFORMANCE.md)."""
    if not t.is_floating_point() or t.numel() == 0:
        return True
    lo, hi = torch.aminmax(t)
    return bool(lo > -math.inf) and bool(hi < math.inf)


@dataclass
class Motion:
    """A motion clip.

    Attributes:
        trans:    (T, 3) pelvis (root joint) position in world metres (not AMASS ``trans``,
                  see ``lab.geometry.skeleton``).
        rot:      (T, J, 3, 3) local joint rotations; ``rot[:, 0]`` is the root's global
                  orientation (rest frame -> world).
        fps:      frames per second.
        skeleton: the kinematic tree (default ``SMPL22``).
        name:     a label for plots and files.
    """

    trans: Tensor
    rot: Tensor
    fps: float
    skeleton: Skeleton = field(default=SMPL22)
    name: str = ""

    def __post_init__(self):
        self.trans = torch.as_tensor(self.trans)
        self.rot = torch.as_tensor(self.rot)
        T, J = self.rot.shape[0], self.skeleton.num_joints
        if tuple(self.rot.shape[1:]) != (J, 3, 3) or tuple(self.trans.shape) != (T, 3):
            raise ValueError(
                f"Motion {self.name!r}: expected trans (T,3) and rot (T,{J},3,3), got "
                f"{tuple(self.trans.shape)} and {tuple(self.rot.shape)}"
            )
        fps_ok = isinstance(self.fps, numbers.Real) and not isinstance(self.fps, bool)
        if not (fps_ok and math.isfinite(float(self.fps)) and float(self.fps) > 0):
            raise ValueError(f"Motion {self.name!r}: fps must be a positive finite number, got {self.fps!r}")
        for what, t in (("trans", self.trans), ("rot", self.rot)):
            if not _all_finite(t):
                bad = torch.nonzero(~torch.isfinite(t))[0].tolist()
                raise ValueError(f"Motion {self.name!r}: {what} holds NaN or inf (first at index {bad})")

    # --- basic properties -------------------------------------------------------------
    def __len__(self) -> int:
        return self.rot.shape[0]

    @property
    def num_frames(self) -> int:
        return len(self)

    @property
    def duration(self) -> float:
        """Seconds from the first to the last frame."""
        return (len(self) - 1) / self.fps

    def __getitem__(self, frames: slice) -> "Motion":
        """Frame slice, e.g. ``m[:30]``; always returns a ``Motion``."""
        if isinstance(frames, int):
            frames = slice(frames, frames + 1 if frames != -1 else None)
        return replace(self, trans=self.trans[frames], rot=self.rot[frames])

    def to(self, dtype: torch.dtype) -> "Motion":
        return replace(self, trans=self.trans.to(dtype), rot=self.rot.to(dtype))

    def joint_positions(self) -> Tensor:
        """(T, J, 3) joint positions in world metres, by forward kinematics."""
        return forward_kinematics(self.skeleton, self.rot, self.trans)

    # --- the paper's feature vector -----------------------------------------------------
    def to_features(self) -> Tensor:
        """(T, 135): pelvis position (3) then 6D rotations joint by joint (22 × 6)."""
        r6 = matrix_to_rot6d(self.rot).reshape(len(self), -1)
        return torch.cat([self.trans, r6], dim=-1)

    @classmethod
    def from_features(
        cls, features: Tensor, fps: float, skeleton: Skeleton = SMPL22, name: str = ""
    ) -> "Motion":
        """Inverse of ``to_features``; 6D values are made orthonormal by Gram-Schmidt."""
        features = torch.as_tensor(features)
        J = skeleton.num_joints
        if features.dim() != 2 or features.shape[-1] != 3 + 6 * J:
            raise ValueError(f"features must be (T, {3 + 6 * J}), got {tuple(features.shape)}")
        rot = rot6d_to_matrix(features[:, 3:].reshape(-1, J, 6))
        return cls(features[:, :3].clone(), rot, fps, skeleton, name)

    # --- time and symmetry ------------------------------------------------------------
    def resample(self, fps: float) -> "Motion":
        """Resample to ``fps`` by time: linear for translation, slerp for rotations.

        The new clip spans the same time interval [0, duration], so it has
        ``floor(duration * fps) + 1`` frames.
        """
        if fps == self.fps:
            return replace(self)
        n = int(self.duration * fps + 1e-6) + 1
        t = torch.arange(n, dtype=torch.float64) / fps * self.fps  # fractional source index
        i0 = t.floor().long().clamp(max=len(self) - 1)
        i1 = (i0 + 1).clamp(max=len(self) - 1)
        w = (t - i0).to(self.trans.dtype)
        trans = (1 - w)[:, None] * self.trans[i0] + w[:, None] * self.trans[i1]
        rot = slerp(self.rot[i0], self.rot[i1], w[:, None].expand(n, self.skeleton.num_joints))
        return replace(self, trans=trans, rot=rot, fps=fps)

    def mirror(self) -> "Motion":
        """Left/right mirror image: the world is reflected in the plane x = 0.

        Reflect the world with M_w and the body's rest frame with M_b (both diag(-1,1,1)) and
        swap left/right joints j -> σ(j): root R0' = M_w R0 M_b, locals R_j' = M_b R_σ(j) M_b,
        pelvis t' = M_w t. Because the rest offsets are left/right symmetric
        (M_b offset_j = offset_σ(j)), every joint position is reflected: p_j' = M_w p_σ(j).
        """
        if self.skeleton.names != SMPL22.names:
            raise ValueError("mirror() is defined for the SMPL22 skeleton")
        M = _MIRROR.to(self.rot.dtype)
        rot = M @ self.rot[:, list(MIRROR_SMPL22)] @ M
        return replace(self, trans=self.trans @ M, rot=rot, name=f"{self.name} (mirrored)".strip())
