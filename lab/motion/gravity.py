"""Gravity for generated motion: a body cannot hover (the lab's generation-time constraint).

The shipped model now and then lifts both feet and holds them up for a second or more while
its pelvis stays at standing height: the body hangs in the air with its legs tucked, longer than
twice the longest airborne stretch of a real validation clip. A real body in the air falls.
``Fall`` applies that to a rollout, frame by frame, after the model's step and before the frame
is fed back:

    l_t = z_t - floor - d(pose_t)        the lowest joint's height above the floor (m);
                                         d = pelvis height above the lowest joint, by FK
    a_t = a_{t-1} + 1 if l_t > air_m else 0          frames in the air
    falling_t = a_t > hold, or (v_{t-1} > 0 and l_t > 0)  -- once falling, until it lands
    v_t = v_{t-1} + g / fps^2 if falling_t else 0    fall speed (m per frame), from rest
    z_t <- z_t - min(v_t, l_t)                       the pelvis drops, and lands on the floor
    z_t <- z_t - (l_t + sink_m) if l_t < -sink_m     ... and the floor holds it up

The floor's half matters as much as gravity's: the model's pelvis height follows its own past
more than its legs, so a body lowered onto its tucked feet, which then straightens its legs,
would push them through the floor and stay sunk unless the floor pushes back.

with hold = round(hold_s * fps). Real jumps are never touched: in the clips of >= 10 s that
``lab.eval.plausibility`` calibrates its airborne threshold on, the longest stretch in the air is
0.47 s (validation) and 0.33 s (test), and ``hold_s`` is 0.6 s (a test feeds every one of those
clips through the rule). Shorter clips hold longer stretches -- flips of up to 0.73 s in the
test split, and 2 s in CMU subject 83's steps onto a platform, which a flat floor cannot have.
Nothing happens while any joint is between ``sink_m`` below and ``air_m`` above the floor (the
deepest joint of those clips: 0.067 m below), and a fall that starts after 0.6 s reaches
``air_m`` in 0.15 s (from 0.2 m): about 0.75 s in the air, longer than the airborne measure's
threshold (``lab.eval.plausibility.THRESHOLDS``), so a hover the rule ends still fails that
measure. The paper has no such constraint; ``lab.generate.rollout`` applies ``GRAVITY`` unless
called with ``gravity=None``, and ``lab/pretrained/README.md`` records the benchmark with and
without it.

The reference loop (``lab.generate``) counts and falls with this one ``Fall``, measuring l_t with
``lab.models.common.lowest_joint_drop`` (torch, batched); the compiled loop
(``lab.models.vrnn_compiled``) writes the rule out per sample, and its l_t with the arithmetic of
``lowest_joint_height`` here -- forward kinematics for the z coordinate only, the arms and head
skipped when they cannot be lowest -- on this module's link tables (``fk_link_table``). Tests keep
the two loops alike, and ``lowest_joint_height`` equal to the torch forward kinematics and to the
compiled one, bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry.skeleton import SMPL22
from . import TRANS_DIM

__all__ = ["Gravity", "GRAVITY", "Fall", "fk_link_table", "lowest_joint_height"]


@dataclass(frozen=True)
class Gravity:
    """The constraint's three numbers (see the module docstring)."""

    air_m: float = 0.10  # the lowest joint this high above the floor is in the air (lab.eval.plausibility.FLOOR_TOL)
    hold_s: float = 0.6  # in the air this long before the fall starts (real clips of >= 10 s: <= 0.47 s)
    g: float = 9.81  # m/s^2
    sink_m: float = 0.07  # the floor holds: no joint goes deeper than this (real clips of >= 10 s: 0.067 m)


GRAVITY = Gravity()

# SMPL22 as plain Python numbers (see the module docstring)
_PARENTS = SMPL22.parents
_OFFSETS = [tuple(float(v) for v in row) for row in SMPL22.offsets.tolist()]


def _links(joints) -> tuple[tuple[int, int, float, float, float, bool], ...]:
    """(joint, parent, offset x, y, z, has children) for ``joints`` (parents first)."""
    has_children = {p for p in _PARENTS[1:]}
    return tuple((j, _PARENTS[j], *_OFFSETS[j], j in has_children) for j in joints)


def _descendants(j: int) -> list[int]:
    children = [c for c in range(1, len(_PARENTS)) if _PARENTS[c] == j]
    return [d for c in children for d in [c, *_descendants(c)]]


def _reach(j: int) -> float:
    """The longest path (m) from joint j down to a joint below it: no joint under j is lower than
    z_j - reach(j), whatever the rotations."""
    return max((sum(v * v for v in _OFFSETS[c]) ** 0.5 + _reach(c) for c in range(1, len(_PARENTS))
                if _PARENTS[c] == j), default=0.0)


# The arms and the head hang from spine3: when spine3 is more than their reach above the lowest
# joint so far (the legs', standing), they cannot be lower and their forward kinematics is
# skipped -- the result is the same number, in half the time. The 1 mm covers float rounding.
_UPPER_ROOT = SMPL22.index("spine3")
_UPPER = set(_descendants(_UPPER_ROOT))
_LOWER_LINKS = _links(sorted(set(range(1, len(_PARENTS))) - _UPPER))
_UPPER_LINKS = _links(sorted(_UPPER))
_UPPER_REACH = _reach(_UPPER_ROOT) + 1e-3


def _forward_heights(x: list[float], links, rows: list, heights: list, lowest: float) -> float:
    """Heights of ``links``' joints into ``heights`` (their rotations' third rows into ``rows``);
    returns the lowest of them and ``lowest``."""
    for j, p, o0, o1, o2, inner in links:
        r0, r1, r2 = rows[p]
        h = heights[p] + r0 * o0 + r1 * o1 + r2 * o2
        if h < lowest:
            lowest = h
        if inner:
            k = TRANS_DIM + 6 * j
            a0, a1, a2, b0, b1, b2 = x[k:k + 6]
            heights[j] = h
            rows[j] = (r0 * a0 + r1 * a1 + r2 * a2, r0 * b0 + r1 * b1 + r2 * b2,
                       r0 * (a1 * b2 - a2 * b1) + r1 * (a2 * b0 - a0 * b2) + r2 * (a0 * b1 - a1 * b0))
    return lowest


def fk_link_table() -> tuple[np.ndarray, np.ndarray, int, float]:
    """``lowest_joint_height``'s tables as arrays, for the compiled loop (``lab.models.vrnn_compiled``):
    (lower links (L, 6), upper links (U, 6), each row (joint, parent, offset x, y, z, has children)
    in float64; spine3's index; the arms' and head's reach below it (m), 1 mm included)."""
    return (np.array(_LOWER_LINKS, np.float64), np.array(_UPPER_LINKS, np.float64), _UPPER_ROOT, _UPPER_REACH)


def lowest_joint_height(x: list[float], floor: float) -> float:
    """One frame's features (135 floats, orthonormal 6D) -> the lowest joint's height above
    ``floor`` (m), z_pelvis - floor - d, d as in ``lab.models.common.lowest_joint_drop``.

    Forward kinematics for heights only: with r_j the third row of joint j's global rotation
    G_j = G_parent R_j (R_j's columns a_j, b_j, a_j x b_j from its 6D), z_j = z_parent +
    r_parent . offset_j and r_j = r_parent R_j (not needed for the five end joints).
    """
    a2, b2 = x[TRANS_DIM + 2], x[TRANS_DIM + 5]
    c2 = x[TRANS_DIM] * x[TRANS_DIM + 4] - x[TRANS_DIM + 1] * x[TRANS_DIM + 3]
    # the third row of the root's global rotation (= its local one)
    rows = [(a2, b2, c2)] + [None] * (len(_PARENTS) - 1)
    heights = [x[2] - floor] + [0.0] * (len(_PARENTS) - 1)
    lowest = _forward_heights(x, _LOWER_LINKS, rows, heights, heights[0])
    if heights[_UPPER_ROOT] - _UPPER_REACH < lowest:
        lowest = _forward_heights(x, _UPPER_LINKS, rows, heights, lowest)
    return lowest


class Fall:
    """``Gravity`` over a batch of B rollouts at ``fps``, one frame at a time.

    ``__call__(height)`` takes the lowest joint's height above the floor (B,) of a generated
    frame and returns how far (B,) each pelvis must drop (negative: rise), or None when every
    body is on the floor (the common case); it keeps the per-rollout counters.
    """

    def __init__(self, gravity: Gravity, fps: float, batch: int):
        self.air_m, self.hold = float(gravity.air_m), int(round(gravity.hold_s * fps))
        self.dv = np.float32(gravity.g / fps**2)
        self.sink_m = float(gravity.sink_m)
        self.frames_up = np.zeros(batch, dtype=np.int64)
        self.speed = np.zeros(batch, dtype=np.float32)
        self.active = False  # any body counting frames in the air or falling

    def __call__(self, height: np.ndarray) -> np.ndarray | None:
        if not self.active:  # every body on the floor so far: the usual case, in plain Python
            h = height.tolist() if isinstance(height, np.ndarray) else list(height)
            if max(h) <= self.air_m and min(h) >= -self.sink_m:
                return None
        height = np.asarray(height, dtype=np.float32)
        up = height > self.air_m
        sunk = height < -self.sink_m
        self.frames_up = np.where(up, self.frames_up + 1, 0)
        falling = (self.frames_up > self.hold) | ((self.speed > 0) & (height > 0))
        self.speed = np.where(falling, self.speed + self.dv, np.float32(0.0))
        self.active = bool(self.frames_up.any() or self.speed.any())
        if not (falling.any() or sunk.any()):
            return None
        drop = np.where(falling, np.minimum(self.speed, height), np.float32(0.0))
        return np.where(sunk, height + self.sink_m, drop).astype(np.float32)  # sunk: a negative drop lifts
