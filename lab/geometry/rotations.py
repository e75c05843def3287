"""Rotation representations, batched over any leading shape (torch).

Conventions (pinned by ``tests/test_rotations.py``):

- Rotation matrices ``R`` are ``(..., 3, 3)`` and act on column vectors: ``v' = R @ v``.
- Axis-angle ``aa`` is ``(..., 3)``: unit axis times angle in radians (SMPL/AMASS use this).
- Quaternions ``q`` are ``(..., 4)`` in **w, x, y, z** order, unit norm. ``q`` and ``-q`` are
  the same rotation; ``matrix_to_quat`` returns the one with ``w >= 0``.
- 6D ``r6`` is ``(..., 6)``: the **first two columns** of R, column after column
  (Zhou et al., CVPR 2019, and their code): ``r6 = (R00, R10, R20, R01, R11, R21)``.
  pytorch3d's ``matrix_to_rotation_6d`` uses the first two *rows* instead; mixing the two
  silently transposes every rotation.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

__all__ = [
    "ROT6D_EPS",
    "axis_angle_to_matrix",
    "matrix_to_axis_angle",
    "quat_to_matrix",
    "matrix_to_quat",
    "axis_angle_to_quat",
    "quat_to_axis_angle",
    "quat_multiply",
    "quat_conjugate",
    "matrix_to_rot6d",
    "rot6d_to_matrix",
    "euler_to_matrix",
    "matrix_to_euler",
    "geodesic_angle",
    "slerp",
    "rotation_about_z",
]


def _skew(v: Tensor) -> Tensor:
    """(..., 3) -> (..., 3, 3) cross-product matrix [v]_x."""
    x, y, z = v.unbind(-1)
    o = torch.zeros_like(x)
    return torch.stack([o, -z, y, z, o, -x, -y, x, o], dim=-1).reshape(v.shape[:-1] + (3, 3))


def axis_angle_to_matrix(aa: Tensor) -> Tensor:
    """Rodrigues' formula. ``aa`` (..., 3) radians -> R (..., 3, 3).

    Uses Taylor expansions of sin(θ)/θ and (1-cos θ)/θ² near θ = 0 so that the value *and the
    gradient* are finite at the identity.
    """
    theta2 = (aa * aa).sum(-1, keepdim=True)[..., None]  # (..., 1, 1)
    small = theta2 < 1e-8
    safe2 = torch.where(small, torch.ones_like(theta2), theta2)
    theta = safe2.sqrt()
    a = torch.where(small, 1 - theta2 / 6, torch.sin(theta) / theta)
    b = torch.where(small, 0.5 - theta2 / 24, (1 - torch.cos(theta)) / safe2)
    K = _skew(aa)
    eye = torch.eye(3, dtype=aa.dtype, device=aa.device).expand(K.shape)
    return eye + a * K + b * (K @ K)


def quat_to_matrix(q: Tensor) -> Tensor:
    """Quaternion (..., 4) w,x,y,z -> R (..., 3, 3). ``q`` is normalised first."""
    q = q / q.norm(dim=-1, keepdim=True)
    w, x, y, z = q.unbind(-1)
    R = torch.stack(
        [
            1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
        ],
        dim=-1,
    )
    return R.reshape(q.shape[:-1] + (3, 3))


def _quat_outer_table() -> tuple[Tensor, Tensor]:
    """(9, 16) and (16,) such that vec(4 q q^T) = vec(R) @ A + c for the unit quaternion q of R
    (w, x, y, z; vec row-major): each entry of 4 q q^T is 1 or 0 plus a signed sum of R's entries."""
    m = {f"m{i}{j}": 3 * i + j for i in range(3) for j in range(3)}
    entries = {  # (row, column) of 4 q q^T: (its constant, its signed entries of R)
        (0, 0): (1, "+m00 +m11 +m22"), (1, 1): (1, "+m00 -m11 -m22"), (2, 2): (1, "-m00 +m11 -m22"),
        (3, 3): (1, "-m00 -m11 +m22"), (0, 1): (0, "+m21 -m12"), (0, 2): (0, "+m02 -m20"),
        (0, 3): (0, "+m10 -m01"), (1, 2): (0, "+m10 +m01"), (1, 3): (0, "+m02 +m20"), (2, 3): (0, "+m21 +m12"),
    }
    A, c = torch.zeros(9, 16, dtype=torch.float64), torch.zeros(16, dtype=torch.float64)
    for (a, b), (const, terms) in entries.items():
        for k in {4 * a + b, 4 * b + a}:  # the matrix is symmetric
            c[k] = const
            for t in terms.split():
                A[m[t[1:]], k] = 1.0 if t[0] == "+" else -1.0
    return A, c


_QUAT_OUTER_A, _QUAT_OUTER_C = _quat_outer_table()


def matrix_to_quat(R: Tensor) -> Tensor:
    """R (..., 3, 3) -> unit quaternion (..., 4) w,x,y,z with w >= 0.

    Shepperd's method: each row i of 4 q q^T is 4 q_i q, a candidate for q; use the one with
    the largest diagonal entry 4 q_i^2 (at least 1, as the four sum to 4), which keeps it
    accurate near 180° where the trace formula (row 0) fails. Every entry of 4 q q^T is linear
    in R, so the four candidates are one small matmul (``_quat_outer_table``) and one row is
    gathered and normalised -- the same values as building each candidate from R's entries,
    in a few batched operations (the pose prior's term of training converts ~20 000 matrices
    a step).
    """
    flat = R.reshape(-1, 9)
    K = torch.addmm(_QUAT_OUTER_C.to(R), flat, _QUAT_OUTER_A.to(R)).reshape(R.shape[:-2] + (4, 4))
    # the first of equal ones, as argmax (and faster on a strided view)
    best = K.diagonal(dim1=-2, dim2=-1).max(-1).indices
    q = torch.gather(K, -2, best[..., None, None].expand(best.shape + (1, 4))).squeeze(-2)
    q = q / q.norm(dim=-1, keepdim=True)
    return torch.where(q[..., :1] < 0, -q, q)


def quat_multiply(a: Tensor, b: Tensor) -> Tensor:
    """Hamilton product a*b of (..., 4) w,x,y,z quaternions (rotation b first, then a)."""
    aw, ax, ay, az = a.unbind(-1)
    bw, bx, by, bz = b.unbind(-1)
    return torch.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        dim=-1,
    )


def quat_conjugate(q: Tensor) -> Tensor:
    """Conjugate (= inverse for unit quaternions), (..., 4)."""
    return q * torch.tensor([1.0, -1.0, -1.0, -1.0], dtype=q.dtype, device=q.device)


def axis_angle_to_quat(aa: Tensor) -> Tensor:
    """Axis-angle (..., 3) -> quaternion (..., 4) w,x,y,z (not sign-canonicalised)."""
    theta2 = (aa * aa).sum(-1, keepdim=True)
    small = theta2 < 1e-8
    theta = torch.where(small, torch.ones_like(theta2), theta2).sqrt()
    half_sinc = torch.where(small, 0.5 - theta2 / 48, torch.sin(theta / 2) / theta)
    w = torch.where(small, 1 - theta2 / 8, torch.cos(theta / 2))
    return torch.cat([w, aa * half_sinc], dim=-1)


def quat_to_axis_angle(q: Tensor) -> Tensor:
    """Quaternion (..., 4) w,x,y,z -> axis-angle (..., 3) with angle in [0, π]."""
    q = q / q.norm(dim=-1, keepdim=True)
    q = torch.where(q[..., :1] < 0, -q, q)
    w, xyz = q[..., :1], q[..., 1:]
    s = xyz.norm(dim=-1, keepdim=True)
    angle = 2 * torch.atan2(s, w)
    small = s < 1e-7
    # angle/s -> 2/w as s -> 0
    scale = torch.where(small, 2 / w.clamp_min(1e-12), angle / torch.where(small, torch.ones_like(s), s))
    return xyz * scale


def matrix_to_axis_angle(R: Tensor) -> Tensor:
    """R (..., 3, 3) -> axis-angle (..., 3), angle in [0, π]. Accurate near 0 and near π."""
    return quat_to_axis_angle(matrix_to_quat(R))


def matrix_to_rot6d(R: Tensor) -> Tensor:
    """R (..., 3, 3) -> 6D (..., 6): first column of R, then second column."""
    return torch.cat([R[..., :, 0], R[..., :, 1]], dim=-1)


ROT6D_EPS = 1e-8  # the floor under the two norms of rot6d_to_matrix's Gram-Schmidt


def rot6d_to_matrix(r6: Tensor, eps: float = ROT6D_EPS) -> Tensor:
    """6D (..., 6) -> R (..., 3, 3) by Gram-Schmidt (Zhou et al. 2019).

    Any 6 numbers whose two 3-vectors are not parallel map to a valid rotation, which is why
    a network can output them unconstrained: b1 = a1/|a1|, b2 = normalised part of a2 orthogonal
    to b1, b3 = b1 × b2; R = [b1 b2 b3] as columns.
    """
    a1, a2 = r6[..., :3], r6[..., 3:]
    b1 = a1 / a1.norm(dim=-1, keepdim=True).clamp_min(eps)
    a2 = a2 - (b1 * a2).sum(-1, keepdim=True) * b1
    b2 = a2 / a2.norm(dim=-1, keepdim=True).clamp_min(eps)
    b3 = torch.cross(b1, b2, dim=-1)
    return torch.stack([b1, b2, b3], dim=-1)


_AXES = {"X": 0, "Y": 1, "Z": 2}


def _elementary(axis: str, angle: Tensor) -> Tensor:
    c, s = torch.cos(angle), torch.sin(angle)
    o, i = torch.zeros_like(angle), torch.ones_like(angle)
    if axis == "X":
        m = [i, o, o, o, c, -s, o, s, c]
    elif axis == "Y":
        m = [c, o, s, o, i, o, -s, o, c]
    elif axis == "Z":
        m = [c, -s, o, s, c, o, o, o, i]
    else:
        raise ValueError(f"unknown axis {axis!r}; expected X, Y or Z")
    return torch.stack(m, dim=-1).reshape(angle.shape + (3, 3))


def euler_to_matrix(angles: Tensor, order: str = "XYZ") -> Tensor:
    """Intrinsic Euler angles (..., 3) radians -> R (..., 3, 3).

    ``order="ZXY"`` means R = Rz(a0) @ Rx(a1) @ Ry(a2): rotate about Z, then about the new X,
    then about the newest Y. This is the convention of BVH channel lists, read left to right.
    """
    order = order.upper()
    if sorted(order) != ["X", "Y", "Z"]:
        raise ValueError(f"Euler order must be a permutation of XYZ, got {order!r}")
    R = _elementary(order[0], angles[..., 0])
    R = R @ _elementary(order[1], angles[..., 1])
    return R @ _elementary(order[2], angles[..., 2])


def matrix_to_euler(R: Tensor, order: str = "XYZ") -> Tensor:
    """R (..., 3, 3) -> intrinsic Euler angles (..., 3) in ``order`` (inverse of ``euler_to_matrix``).

    The middle angle lies in [-π/2, π/2]; at gimbal lock (middle angle ±π/2) the split between
    the first and last angle is arbitrary, as it must be, but the three angles always compose
    back to R: the last angle is read from (R_first R_mid)ᵀ R, so it absorbs whatever the first
    one got. (Reading first and last independently, as from two different pairs of entries,
    gives two angles that near the lock are each dominated by rounding and need not add up;
    a float32 elbow at 90° came back 70° off.)
    """
    order = order.upper()
    if sorted(order) != ["X", "Y", "Z"]:
        raise ValueError(f"Euler order must be a permutation of XYZ, got {order!r}")
    i, j, k = (_AXES[c] for c in order)
    # parity of the permutation decides the signs (Shoemake, Graphics Gems IV)
    sign = 1.0 if (j - i) % 3 == 1 else -1.0
    first = torch.atan2(-sign * R[..., j, k], R[..., k, k])
    # atan2(sin, cos) rather than asin(sin): asin(1 - d) has an error of ~sqrt(d), 0.03° for
    # float32 rounding at the lock; |cos(mid)| comes from the two entries that carry it
    mid = torch.atan2(sign * R[..., i, k], torch.hypot(R[..., j, k], R[..., k, k]))
    rest = (_elementary(order[0], first) @ _elementary(order[1], mid)).transpose(-1, -2) @ R  # = R_k(last)
    p, q = (k + 1) % 3, (k + 2) % 3  # R_k(c) has cos(c) at [p, p] and sin(c) at [q, p]
    last = torch.atan2(rest[..., q, p], rest[..., p, p])
    # Where the direct readings agree with these to rounding (everywhere but near the lock) keep
    # them, so that angles away from the lock are bit-identical to what the lab always produced.
    tol = 100 * torch.finfo(R.dtype).eps
    mid_direct = torch.asin((sign * R[..., i, k]).clamp(-1, 1))
    last_direct = torch.atan2(-sign * R[..., i, j], R[..., i, i])
    mid = torch.where(_wrapped(mid_direct - mid).abs() <= tol, mid_direct, mid)
    last = torch.where(_wrapped(last_direct - last).abs() <= tol, last_direct, last)
    return torch.stack([first, mid, last], dim=-1)


def _wrapped(a: Tensor) -> Tensor:
    """Angles (radians) wrapped into [-π, π)."""
    return torch.remainder(a + math.pi, 2 * math.pi) - math.pi


def geodesic_angle(R1: Tensor, R2: Tensor) -> Tensor:
    """Angle (radians, in [0, π]) of the relative rotation R1ᵀR2; shapes (..., 3, 3) -> (...).

    Computed from the quaternion of the relative rotation (atan2), which stays accurate for
    tiny angles where acos of the trace loses half the digits.
    """
    q = matrix_to_quat(R1.transpose(-1, -2) @ R2)
    return 2 * torch.atan2(q[..., 1:].norm(dim=-1), q[..., 0].abs())


def slerp(R0: Tensor, R1: Tensor, t: Tensor | float) -> Tensor:
    """Spherical linear interpolation between rotations R0 and R1 (..., 3, 3) at fraction t.

    ``t`` is a float or a tensor broadcastable to the leading shape; t=0 gives R0, t=1 gives R1,
    and the path is the shortest geodesic at constant angular speed.
    """
    q0, q1 = matrix_to_quat(R0), matrix_to_quat(R1)
    t = torch.as_tensor(t, dtype=q0.dtype, device=q0.device)
    dot = (q0 * q1).sum(-1, keepdim=True)
    q1 = torch.where(dot < 0, -q1, q1)  # take the short way round
    dot = dot.abs().clamp(max=1.0)
    omega = torch.acos(dot)
    so = torch.sin(omega)
    t = t[..., None] if t.dim() > 0 else t
    near = so < 1e-6
    so_safe = torch.where(near, torch.ones_like(so), so)
    w0 = torch.where(near, 1 - t, torch.sin((1 - t) * omega) / so_safe)
    w1 = torch.where(near, t, torch.sin(t * omega) / so_safe)
    return quat_to_matrix(w0 * q0 + w1 * q1)


def rotation_about_z(angle: Tensor | float) -> Tensor:
    """Rotation matrix (..., 3, 3) about the world Z (up) axis by ``angle`` radians."""
    angle = torch.as_tensor(angle, dtype=torch.get_default_dtype())
    return _elementary("Z", angle)
