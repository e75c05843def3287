"""Gravity for generated motion: a body cannot hover (the lab's generation-time constraint).

The shipped model now and then lifts both feet and holds them up for a second or more while
its pelvis stays at standing height: the body hangs in the air with its legs tucked (in 14 of
169 ten-minute benchmark rollouts, under 1 % of their frames, longer than twice the longest
airborne stretch of a real validation clip). A real body in the air falls. ``Fall`` applies
that to a rollout, frame by frame, after the model's step and before the frame is fed back:

    l_t = z_t - floor - d(pose_t)        the lowest joint's height above the floor (m);
                                         d = pelvis height above the lowest joint, by FK
    a_t = a_{t-1} + 1 if l_t > air_m else 0          frames in the air
    falling_t = a_t > hold, or (v_{t-1} > 0 and l_t > 0)  -- once falling, until it lands
    v_t = v_{t-1} + g / fps^2 if falling_t else 0    fall speed (m per frame), from rest
    z_t <- z_t - min(v_t, l_t)                       the pelvis drops, and lands on the floor

with hold = round(hold_s * fps). Real jumps are never touched: in the clips of >= 10 s that
``lab.plausibility`` calibrates its airborne threshold on, the longest stretch in the air is
0.47 s (validation) and 0.33 s (test), and ``hold_s`` is 0.6 s (a test feeds every one of those
clips through the rule). Shorter clips hold longer stretches -- flips of up to 0.73 s in the
test split, and 2 s in CMU subject 83's steps onto a platform, which a flat floor cannot have.
Nothing happens while any joint is within ``air_m`` of the floor, and a fall that starts after
0.6 s ends within ``air_m``'s reach of the floor in 0.15 s (from 0.2 m), inside the measure's
0.94 s. The paper has no such constraint; ``lab.generate.rollout``
applies ``GRAVITY`` unless called with ``gravity=None``, and ``lab/pretrained/README.md`` records
the benchmark with and without it.

Both generation loops (``lab.generate``, ``lab.models.vrnn_numpy``) count and fall with this
one ``Fall``. The reference loop measures l_t with ``lab.models.common.lowest_joint_drop``
(torch, batched); the numpy loop with ``lowest_joint_height`` here, the same forward kinematics
for the z coordinate only, in plain Python floats, stopping at the first joint within ``air_m``
of the floor (a test keeps the two equal).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .motion import TRANS_DIM
from .skeleton import SMPL22

__all__ = ["Gravity", "GRAVITY", "Fall", "lowest_joint_height"]


@dataclass(frozen=True)
class Gravity:
    """The constraint's three numbers (see the module docstring)."""

    air_m: float = 0.10  # the lowest joint this high above the floor is in the air (lab.plausibility.FLOOR_TOL)
    hold_s: float = 0.6  # in the air this long before the fall starts (real clips of >= 10 s: <= 0.47 s)
    g: float = 9.81  # m/s^2


GRAVITY = Gravity()

# SMPL22 as plain Python numbers: at batch 1 a height check is ~100 float operations, which
# Python does faster than numpy or torch can dispatch the ~50 small array ops of a vectorised FK
_PARENTS = SMPL22.parents
_OFFSETS = [tuple(float(v) for v in row) for row in SMPL22.offsets.tolist()]


def _chain_first(j: int) -> list[int]:
    """Every joint but the root, parents before children, joint j's chain from the root first."""
    chain = []
    while j > 0:
        chain.insert(0, j)
        j = _PARENTS[j]
    return chain + [k for k in range(1, SMPL22.num_joints) if k not in chain]


_ORDERS = [_chain_first(j) for j in range(SMPL22.num_joints)]


def lowest_joint_height(x: list[float], floor: float, stop_below: float = float("-inf"),
                        first: int = SMPL22.index("left_foot")) -> tuple[float, int]:
    """One frame's features (135 floats, orthonormal 6D) -> (h, j): the lowest joint j and its
    height h above ``floor`` (m), h = z_pelvis - floor - d, d as in
    ``lab.models.common.lowest_joint_drop``.

    Forward kinematics for heights only: with r_j the third row of joint j's global rotation
    G_j = G_parent R_j (R_j's columns a_j, b_j, a_j x b_j from its 6D), z_j = z_parent +
    r_parent . offset_j and r_j = r_parent R_j. The joints are visited parents first, joint
    ``first``'s chain from the root before the rest, and the walk stops at the first joint at
    or below ``stop_below``, returning it (then h is only known to be <= stop_below). A
    rollout passes the joint that was lowest in its previous frame as ``first``: it is on the
    floor again in almost every frame, and the check then costs one chain of 3-7 joints.
    """
    def columns(j: int) -> tuple[float, ...]:
        a0, a1, a2, b0, b1, b2 = x[TRANS_DIM + 6 * j: TRANS_DIM + 6 * j + 6]
        return a0, a1, a2, b0, b1, b2, a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0

    a0, a1, a2, b0, b1, b2, c0, c1, c2 = columns(0)
    rows = {0: (a2, b2, c2)}  # the third row of the root's global rotation (= its local one)
    heights = {0: x[2] - floor}
    lowest, which = heights[0], 0
    for j in _ORDERS[first]:
        p = _PARENTS[j]
        r0, r1, r2 = rows[p]
        o0, o1, o2 = _OFFSETS[j]
        h = heights[p] + r0 * o0 + r1 * o1 + r2 * o2
        heights[j] = h
        if h < lowest:
            lowest, which = h, j
            if h <= stop_below:
                return h, j
        a0, a1, a2, b0, b1, b2, c0, c1, c2 = columns(j)
        rows[j] = (r0 * a0 + r1 * a1 + r2 * a2, r0 * b0 + r1 * b1 + r2 * b2, r0 * c0 + r1 * c1 + r2 * c2)
    return lowest, which


class Fall:
    """``Gravity`` over a batch of B rollouts at ``fps``, one frame at a time.

    ``__call__(height)`` takes the lowest joint's height above the floor (B,) of a generated
    frame -- exact where it is above ``air_m``; elsewhere any value <= ``air_m`` will do -- and
    returns how far (B,) each pelvis must drop, or None when no body falls (the common case); it
    keeps the per-rollout counters.
    """

    def __init__(self, gravity: Gravity, fps: float, batch: int):
        self.air_m, self.hold = np.float32(gravity.air_m), int(round(gravity.hold_s * fps))
        self.dv = np.float32(gravity.g / fps**2)
        self.frames_up = np.zeros(batch, dtype=np.int64)
        self.speed = np.zeros(batch, dtype=np.float32)

    def __call__(self, height: np.ndarray) -> np.ndarray | None:
        height = np.asarray(height, dtype=np.float32)
        up = height > self.air_m
        if not up.any() and not self.speed.any():  # every body on the floor: the usual frame, kept cheap
            self.frames_up[:] = 0
            return None
        self.frames_up = np.where(up, self.frames_up + 1, 0)
        falling = (self.frames_up > self.hold) | ((self.speed > 0) & (height > 0))
        self.speed = np.where(falling, self.speed + self.dv, np.float32(0.0))
        if not falling.any():
            return None
        return np.where(falling, np.minimum(self.speed, height), np.float32(0.0)).astype(np.float32)
