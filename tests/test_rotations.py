"""Rotation conversions against scipy on thousands of random rotations, plus edge cases."""

import math

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation as SciRot

from lab.geometry import rotations as rt

N = 4000


def _random(n=N, seed=0):
    r = SciRot.random(n, random_state=seed)
    return r, torch.tensor(r.as_matrix(), dtype=torch.float64)


def _wxyz(r):
    q = r.as_quat()  # scipy: x, y, z, w
    q = np.concatenate([q[:, 3:], q[:, :3]], axis=1)
    q[q[:, 0] < 0] *= -1
    return torch.tensor(q)


def test_axis_angle_to_matrix_matches_scipy():
    r, R = _random()
    np.testing.assert_allclose(rt.axis_angle_to_matrix(torch.tensor(r.as_rotvec())), R, atol=1e-12)


def test_matrix_to_axis_angle_matches_scipy():
    r, R = _random(seed=1)
    np.testing.assert_allclose(rt.matrix_to_axis_angle(R), r.as_rotvec(), atol=1e-10)


def test_quaternions_are_wxyz_and_match_scipy():
    r, R = _random(seed=2)
    q = _wxyz(r)
    np.testing.assert_allclose(rt.quat_to_matrix(q), R, atol=1e-12)
    np.testing.assert_allclose(rt.matrix_to_quat(R), q, atol=1e-12)
    # 90° about X has w = cos 45°, x = sin 45°: pins the w-first order
    q90 = rt.matrix_to_quat(rt.axis_angle_to_matrix(torch.tensor([math.pi / 2, 0.0, 0.0], dtype=torch.float64)))
    np.testing.assert_allclose(q90, [math.sqrt(0.5), math.sqrt(0.5), 0, 0], atol=1e-12)


def _quat_by_candidates(R):
    """Shepperd's method written entry by entry: each of the four candidates built from R's
    entries, the one with the largest 4 q_i^2 normalised (what matrix_to_quat computes with one
    matmul)."""
    m = R
    d = [1 + m[..., 0, 0] + m[..., 1, 1] + m[..., 2, 2], 1 + m[..., 0, 0] - m[..., 1, 1] - m[..., 2, 2],
         1 - m[..., 0, 0] + m[..., 1, 1] - m[..., 2, 2], 1 - m[..., 0, 0] - m[..., 1, 1] + m[..., 2, 2]]
    a, b, c = m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]
    e, f, g = m[..., 1, 0] + m[..., 0, 1], m[..., 0, 2] + m[..., 2, 0], m[..., 2, 1] + m[..., 1, 2]
    rows = ([d[0], a, b, c], [a, d[1], e, f], [b, e, d[2], g], [c, f, g, d[3]])
    cands = torch.stack([torch.stack(v, -1) for v in rows], -2)
    best = torch.stack(d, -1).argmax(-1)
    q = cands.gather(-2, best[..., None, None].expand(best.shape + (1, 4))).squeeze(-2)
    q = q / q.norm(dim=-1, keepdim=True)
    return torch.where(q[..., :1] < 0, -q, q)


def test_matrix_to_quat_picks_the_best_candidate_near_180_degrees():
    # half turns (w = 0: two of 4 q_i^2 can tie), near-half turns, the identity, random: float64
    axes = torch.tensor([[1.0, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0], [1, 0, 1], [0, 1, 1], [1, 1, 1]],
                        dtype=torch.float64)
    axes = torch.cat([axes, torch.randn(50, 3, dtype=torch.float64, generator=torch.Generator().manual_seed(0))])
    axes = axes / axes.norm(dim=-1, keepdim=True)
    angles = torch.tensor([math.pi, math.pi - 1e-6, 1e-9, 0.0, 2.0], dtype=torch.float64)
    R = rt.axis_angle_to_matrix((axes[:, None] * angles[None, :, None]).reshape(-1, 3))
    R = torch.cat([R, _random(500, seed=20)[1]])
    q = rt.matrix_to_quat(R)
    np.testing.assert_allclose(q, _quat_by_candidates(R), atol=1e-12)
    np.testing.assert_allclose(rt.quat_to_matrix(q), R, atol=1e-12)
    # float32, any leading shape (including none and an empty batch), and the gradient
    R32 = R.float().reshape(-1, 5, 3, 3)
    np.testing.assert_allclose(rt.matrix_to_quat(R32), _quat_by_candidates(R32), atol=2e-7)
    assert rt.matrix_to_quat(R[0]).shape == (4,) and rt.matrix_to_quat(R[:0]).shape == (0, 4)
    Rg = _random(40, seed=21)[1].requires_grad_(True)
    w = torch.randn(40, 4, dtype=torch.float64)
    (g_new,) = torch.autograd.grad((rt.matrix_to_quat(Rg) * w).sum(), Rg)
    (g_ref,) = torch.autograd.grad((_quat_by_candidates(Rg) * w).sum(), Rg)
    np.testing.assert_allclose(g_new, g_ref, atol=1e-12)


def test_axis_angle_quat_round_trip():
    r, _ = _random(seed=3)
    aa = torch.tensor(r.as_rotvec())
    np.testing.assert_allclose(rt.quat_to_axis_angle(rt.axis_angle_to_quat(aa)), aa, atol=1e-10)


def test_quat_multiply_composes_like_matrices():
    r1, R1 = _random(500, seed=4)
    r2, R2 = _random(500, seed=5)
    q = rt.quat_multiply(_wxyz(r1), _wxyz(r2))
    np.testing.assert_allclose(rt.quat_to_matrix(q), R1 @ R2, atol=1e-12)
    np.testing.assert_allclose(rt.quat_to_matrix(rt.quat_conjugate(_wxyz(r1))), R1.transpose(-1, -2), atol=1e-12)


@pytest.mark.parametrize("order", ["XYZ", "ZXY", "ZYX", "YXZ", "XZY", "YZX"])
def test_euler_matches_scipy_intrinsic(order):
    r, R = _random(1000, seed=6)
    e = torch.tensor(r.as_euler(order))  # upper case = intrinsic in scipy
    np.testing.assert_allclose(rt.euler_to_matrix(e, order), R, atol=1e-12)
    np.testing.assert_allclose(rt.euler_to_matrix(rt.matrix_to_euler(R, order), order), R, atol=1e-10)


ORDERS = ["XYZ", "ZXY", "ZYX", "YXZ", "XZY", "YZX"]


def _near_lock(n, seed):
    """(n, 3) Euler angles whose middle angle is exactly ±90° or within 1e-9..1e-2 rad of it,
    the first and last uniform in (-π, π] (the existing cases only had those at zero)."""
    g = torch.Generator().manual_seed(seed)
    outer = (torch.rand(n, 2, generator=g, dtype=torch.float64) * 2 - 1) * math.pi
    side = torch.where(torch.rand(n, generator=g) < 0.5, -1.0, 1.0).double()
    off = 10 ** (-9 + 7 * torch.rand(n, generator=g, dtype=torch.float64))
    off = torch.where(torch.arange(n) % 4 == 0, 0.0, off * side.neg())  # a quarter exactly at the lock
    mid = side * math.pi / 2 + off
    return torch.stack([outer[:, 0], mid, outer[:, 1]], dim=-1)


@pytest.mark.parametrize("order", ORDERS)
@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
def test_euler_round_trip_at_and_near_gimbal_lock(order, dtype):
    # R is built in `dtype` (float32: what a Motion holds) and converted in float64, as save_bvh does
    R = rt.euler_to_matrix(_near_lock(3000, seed=ORDERS.index(order)).to(dtype), order).double()
    e = rt.matrix_to_euler(R, order)
    err = torch.rad2deg(rt.geodesic_angle(rt.euler_to_matrix(e, order), R)).max().item()
    limit = 1e-8 if dtype == torch.float64 else 1e-4  # degrees; float32 rounding of R is ~1e-5°
    assert err < limit, f"{order} {dtype}: max round-trip error {err:.3g}° at the gimbal lock"
    assert (e[..., 1].abs() <= math.pi / 2 + 1e-12).all()


def test_matrix_to_euler_rejects_a_bad_order():
    with pytest.raises(ValueError, match="permutation of XYZ"):
        rt.matrix_to_euler(torch.eye(3), "XXY")


def test_rot6d_layout_is_columns():
    """The lab's 6D is the first two COLUMNS of R (Zhou et al.), not rows (pytorch3d)."""
    R = torch.arange(9.0).reshape(3, 3)
    assert rt.matrix_to_rot6d(R).tolist() == [0.0, 3.0, 6.0, 1.0, 4.0, 7.0]
    _, Rr = _random(100, seed=7)
    r6 = rt.matrix_to_rot6d(Rr)
    np.testing.assert_array_equal(r6[:, :3], Rr[:, :, 0])
    np.testing.assert_array_equal(r6[:, 3:], Rr[:, :, 1])


def test_rot6d_round_trip_and_gram_schmidt():
    _, R = _random(seed=8)
    np.testing.assert_allclose(rt.rot6d_to_matrix(rt.matrix_to_rot6d(R)), R, atol=1e-12)
    # arbitrary 6 numbers map to a proper rotation
    M = rt.rot6d_to_matrix(torch.randn(1000, 6, dtype=torch.float64, generator=torch.Generator().manual_seed(0)))
    np.testing.assert_allclose(M.transpose(-1, -2) @ M, torch.eye(3).expand(1000, 3, 3), atol=1e-12)
    np.testing.assert_allclose(torch.linalg.det(M), torch.ones(1000), atol=1e-12)


def test_near_identity_and_near_pi():
    g = torch.Generator().manual_seed(0)
    axes = torch.nn.functional.normalize(torch.randn(500, 3, dtype=torch.float64, generator=g), dim=-1)
    for angle in [0.0, 1e-9, 1e-6, 1e-3, math.pi - 1e-3, math.pi - 1e-6, math.pi]:
        aa = axes * angle
        R = rt.axis_angle_to_matrix(aa)
        ref = torch.tensor(SciRot.from_rotvec(aa.numpy()).as_matrix())
        np.testing.assert_allclose(R, ref, atol=1e-12)
        back = rt.axis_angle_to_matrix(rt.matrix_to_axis_angle(R))
        np.testing.assert_allclose(back, R, atol=1e-9)
        np.testing.assert_allclose(rt.geodesic_angle(torch.eye(3, dtype=torch.float64).expand_as(R), R),
                                   torch.full((500,), angle, dtype=torch.float64), atol=1e-7)


def test_gradients_finite_at_identity():
    aa = torch.zeros(4, 3, dtype=torch.float64, requires_grad=True)
    rt.axis_angle_to_matrix(aa).sum().backward()
    assert torch.isfinite(aa.grad).all()
    R = torch.eye(3, dtype=torch.float64).repeat(4, 1, 1).requires_grad_(True)
    (rt.matrix_to_axis_angle(R).sum() + rt.matrix_to_quat(R).sum() + rt.geodesic_angle(R, R.detach()).sum()).backward()
    assert torch.isfinite(R.grad).all()
    r6 = rt.matrix_to_rot6d(torch.eye(3, dtype=torch.float64)).repeat(4, 1).requires_grad_(True)
    rt.rot6d_to_matrix(r6).sum().backward()
    assert torch.isfinite(r6.grad).all()


def test_geodesic_angle_matches_scipy():
    r1, R1 = _random(seed=9)
    r2, R2 = _random(seed=10)
    ref = (r1.inv() * r2).magnitude()
    np.testing.assert_allclose(rt.geodesic_angle(R1, R2), ref, atol=1e-10)


def test_slerp_endpoints_midpoint_and_constant_speed():
    r1, R1 = _random(300, seed=11)
    r2, R2 = _random(300, seed=12)
    np.testing.assert_allclose(rt.slerp(R1, R2, 0.0), R1, atol=1e-10)
    np.testing.assert_allclose(rt.slerp(R1, R2, 1.0), R2, atol=1e-10)
    total = rt.geodesic_angle(R1, R2)
    for t in [0.25, 0.5, 0.8]:
        Rt = rt.slerp(R1, R2, t)
        np.testing.assert_allclose(rt.geodesic_angle(R1, Rt), t * total, atol=1e-9)
        np.testing.assert_allclose(rt.geodesic_angle(Rt, R2), (1 - t) * total, atol=1e-9)
    # per-element t
    t = torch.linspace(0, 1, 300, dtype=torch.float64)
    np.testing.assert_allclose(rt.geodesic_angle(R1, rt.slerp(R1, R2, t)), t * total, atol=1e-9)


def test_batched_over_leading_shapes():
    R = rt.axis_angle_to_matrix(torch.randn(2, 5, 7, 3))
    assert R.shape == (2, 5, 7, 3, 3)
    assert rt.matrix_to_rot6d(R).shape == (2, 5, 7, 6)
    assert rt.matrix_to_quat(R).shape == (2, 5, 7, 4)
    assert rt.matrix_to_axis_angle(R).shape == (2, 5, 7, 3)
