"""The paper's canonical world frame, the "AMASS coordinate" (Sec. 3.1).

For each sequence the paper sets up a new world frame from the **first frame** of the clip:

- Z axis = negative gravity (up). AMASS worlds are already Z up, so Z is kept;
- X axis = horizontal component of (right hip − left hip);
- Y axis = Z × X (right-handed), so Y points the way the body faces;
- origin = the pelvis position in the first frame.

Every training clip is taken into this frame before training, and generated motion is taken
back out to the original world afterwards (``CanonicalFrame.invert``). Because the frame is
built from the body itself, the representation no longer depends on where in the world, or
facing which way, a clip was recorded.

The transform is rigid: world point ``p`` -> ``p' = R (p − o)`` with ``R`` (3, 3) whose
*rows* are the new X, Y, Z axes written in world coordinates, and ``o`` (3,) the origin.
For a ``Motion`` (whose ``trans`` is the **pelvis** position, see ``lab.geometry.skeleton``) that means
``trans' = R (trans − o)`` and root orientation ``R0' = R @ R0``; the local joint rotations
do not change.

Pitfall with raw AMASS arrays. AMASS ``trans`` is the SMPL *model origin*, not the pelvis,
and SMPL rotates the body about the pelvis, which sits at ``r = root_offset`` from that
origin: ``pelvis = trans + r``. Transforming AMASS ``trans`` as if it were a point,
``R (trans − o)``, moves the body by ``|R r − r|`` (centimetres for a turn about Z). The
correct update is ``trans' = R (trans + r − o) − r``; see ``CanonicalFrame.apply_amass``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import torch
from torch import Tensor

from ..geometry.skeleton import SMPL22, Skeleton
from . import Motion

__all__ = ["CanonicalFrame", "canonicalize"]

_UP = (0.0, 0.0, 1.0)
# Below this horizontal hip width (metres) the X axis is undefined (e.g. a body lying with
# its hips stacked vertically); we refuse rather than pick an arbitrary heading.
_MIN_HIP_WIDTH = 1e-4


def _check_rotation(R: Tensor) -> None:
    if tuple(R.shape) != (3, 3):
        raise ValueError(f"CanonicalFrame.rotation must be (3, 3), got {tuple(R.shape)}")
    Rd = R.double()
    err = (Rd @ Rd.T - torch.eye(3, dtype=torch.float64)).abs().max().item()
    if err > 1e-4 or torch.linalg.det(Rd).item() < 0:
        raise ValueError("CanonicalFrame.rotation is not a rotation "
                         f"(|RRᵀ − I| = {err:.2g}, det = {torch.linalg.det(Rd).item():.3g})")


@dataclass(frozen=True)
class CanonicalFrame:
    """A rigid world -> canonical transform ``p' = rotation @ (p − origin)``.

    Attributes:
        rotation: (3, 3) float64; its rows are the canonical X, Y, Z axes in world coordinates.
        origin:   (3,) float64, metres: the world point that becomes (0, 0, 0).

    Plain data: ``to_dict`` / ``from_dict`` give and take NumPy arrays, e.g. for ``np.savez``.
    """

    rotation: Tensor
    origin: Tensor

    def __post_init__(self):
        R = torch.as_tensor(self.rotation, dtype=torch.float64)
        o = torch.as_tensor(self.origin, dtype=torch.float64)
        if tuple(o.shape) != (3,):
            raise ValueError(f"CanonicalFrame.origin must be (3,), got {tuple(o.shape)}")
        _check_rotation(R)
        object.__setattr__(self, "rotation", R)
        object.__setattr__(self, "origin", o)

    # --- construction -------------------------------------------------------------------
    @classmethod
    def from_joints(cls, joints: Tensor, skeleton: Skeleton = SMPL22) -> "CanonicalFrame":
        """The frame of one pose: ``joints`` (J, 3) world positions (metres) of the first frame.

        Needs joints named ``pelvis``, ``left_hip`` and ``right_hip`` in ``skeleton``.
        """
        joints = torch.as_tensor(joints, dtype=torch.float64)
        if joints.dim() != 2 or tuple(joints.shape) != (skeleton.num_joints, 3):
            raise ValueError(f"joints must be (J={skeleton.num_joints}, 3), got {tuple(joints.shape)}")
        up = torch.tensor(_UP, dtype=torch.float64)
        hips = joints[skeleton.index("right_hip")] - joints[skeleton.index("left_hip")]
        x = hips - (hips @ up) * up  # drop the vertical part: X must be horizontal
        width = x.norm().item()
        if width < _MIN_HIP_WIDTH:
            raise ValueError(
                f"the hip vector has no horizontal component (|horizontal| = {width:.2g} m): "
                "cannot define the canonical X axis for this first frame"
            )
        x = x / width
        y = torch.linalg.cross(up, x)
        return cls(torch.stack([x, y, up]), joints[skeleton.index("pelvis")])

    @classmethod
    def from_motion(cls, motion: Motion) -> "CanonicalFrame":
        """The canonical frame of ``motion``, built from its first frame."""
        if len(motion) < 1:
            raise ValueError(f"Motion {motion.name!r} has no frames")
        return cls.from_joints(motion[:1].joint_positions()[0], motion.skeleton)

    @classmethod
    def identity(cls) -> "CanonicalFrame":
        return cls(torch.eye(3, dtype=torch.float64), torch.zeros(3, dtype=torch.float64))

    # --- plain data -----------------------------------------------------------------------
    def to_dict(self) -> dict[str, np.ndarray]:
        return {"rotation": self.rotation.numpy().copy(), "origin": self.origin.numpy().copy()}

    @classmethod
    def from_dict(cls, d) -> "CanonicalFrame":
        """Inverse of ``to_dict``; also accepts an ``np.load`` result with those two keys."""
        missing = [k for k in ("rotation", "origin") if k not in d]
        if missing:
            raise KeyError(f"CanonicalFrame.from_dict: missing key(s) {missing}")
        return cls(torch.as_tensor(np.asarray(d["rotation"])), torch.as_tensor(np.asarray(d["origin"])))

    # --- points -----------------------------------------------------------------------------
    def apply_points(self, p: Tensor) -> Tensor:
        """World points (..., 3) -> canonical points (..., 3): ``R (p − o)``, same dtype."""
        R, o = self.rotation.to(p.dtype), self.origin.to(p.dtype)
        return (p - o) @ R.T

    def invert_points(self, p: Tensor) -> Tensor:
        """Canonical points (..., 3) -> world points (..., 3): ``Rᵀ p + o``."""
        R, o = self.rotation.to(p.dtype), self.origin.to(p.dtype)
        return p @ R + o

    # --- motions ----------------------------------------------------------------------------
    def apply(self, motion: Motion) -> Motion:
        """Take ``motion`` (in the world this frame was built in) into the canonical frame.

        ``trans' = R (trans − o)`` (trans is the pelvis, so no offset correction is needed)
        and ``R0' = R @ R0``; local joint rotations are unchanged.
        """
        R = self.rotation.to(motion.rot.dtype)
        rot = motion.rot.clone()
        rot[:, 0] = R @ motion.rot[:, 0]
        return replace(motion, trans=self.apply_points(motion.trans), rot=rot)

    def invert(self, motion: Motion) -> Motion:
        """Take a canonical-frame ``motion`` (e.g. generated) back to the original world."""
        R = self.rotation.to(motion.rot.dtype)
        rot = motion.rot.clone()
        rot[:, 0] = R.T @ motion.rot[:, 0]
        return replace(motion, trans=self.invert_points(motion.trans), rot=rot)

    # --- raw AMASS arrays ---------------------------------------------------------------
    def apply_amass(self, trans: Tensor, root_rot: Tensor, root_offset: Tensor | None = None) -> tuple[Tensor, Tensor]:
        """Canonicalise raw AMASS arrays (model-origin ``trans``, not the pelvis).

        Args:
            trans:       (T, 3) AMASS ``trans``: the SMPL model origin, world metres.
            root_rot:    (T, 3, 3) root (global) orientation.
            root_offset: (3,) pelvis position relative to the model origin in the rest pose
                         (default ``SMPL22.root_offset``).

        Returns:
            ``(trans', root_rot')`` with ``trans' = R (trans + r − o) − r`` and
            ``root_rot' = R @ root_rot``. SMPL rotates the body about the pelvis
            ``trans + r``, so it is the pelvis that must move rigidly; treating ``trans`` as a
            point (``R (trans − o)``) would shift the body by ``R r − r``.
        """
        trans = torch.as_tensor(trans)
        r = (SMPL22.root_offset if root_offset is None else torch.as_tensor(root_offset)).to(trans.dtype)
        R = self.rotation.to(root_rot.dtype)
        return self.apply_points(trans + r) - r, R @ root_rot

    def invert_amass(self, trans: Tensor, root_rot: Tensor, root_offset: Tensor | None = None) -> tuple[Tensor, Tensor]:
        """Inverse of ``apply_amass``: ``trans = Rᵀ (trans' + r) + o − r``, ``root_rot = Rᵀ root_rot'``."""
        trans = torch.as_tensor(trans)
        r = (SMPL22.root_offset if root_offset is None else torch.as_tensor(root_offset)).to(trans.dtype)
        R = self.rotation.to(root_rot.dtype)
        return self.invert_points(trans + r) - r, R.T @ root_rot

    def __repr__(self) -> str:
        R = np.round(self.rotation.numpy(), 4).tolist()
        o = np.round(self.origin.numpy(), 4).tolist()
        return f"CanonicalFrame(rotation={R}, origin={o})"


def canonicalize(motion: Motion) -> tuple[Motion, CanonicalFrame]:
    """Take ``motion`` into its own canonical ("AMASS coordinate") frame.

    Returns ``(canonical_motion, frame)``; ``frame.invert(canonical_motion)`` gives the
    original back, and ``frame.invert(generated)`` takes a motion generated in the canonical
    frame back to the original world.
    """
    frame = CanonicalFrame.from_motion(motion)
    return frame.apply(motion), frame
