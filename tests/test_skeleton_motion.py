"""SMPL22 tree, forward kinematics conventions and the Motion container."""

import math
import re

import numpy as np
import pytest
import torch

from lab.geometry.rotations import axis_angle_to_matrix, geodesic_angle
from lab.geometry.skeleton import (
    MIRROR_SMPL22,
    SMPL22,
    SMPL22_NAMES,
    SMPL22_PARENTS,
    Skeleton,
    forward_kinematics,
)
from lab.motion import FEATURE_DIM, Motion

# smplx.joint_names.JOINT_NAMES[:22] and the SMPL kintree parents, written out here so the
# test does not need smplx installed.
SMPLX_FIRST_22 = [
    "pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2", "left_ankle",
    "right_ankle", "spine3", "left_foot", "right_foot", "neck", "left_collar", "right_collar", "head",
    "left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist",
]
SMPL_PARENTS = [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19]


def test_smpl22_names_and_parents_match_smplx():
    assert list(SMPL22_NAMES) == SMPLX_FIRST_22
    assert list(SMPL22_PARENTS) == SMPL_PARENTS
    assert [SMPL22_NAMES[j] for j in MIRROR_SMPL22][:3] == ["pelvis", "right_hip", "left_hip"]


def test_rest_pose_is_y_up_facing_z_left_on_x():
    p = SMPL22.rest_positions()
    head, lf = p[SMPL22.index("head")], p[SMPL22.index("left_foot")]
    assert head[1] > 0.5 and lf[1] < -0.8          # Y up
    assert p[SMPL22.index("left_wrist"), 0] > 0.5   # body's left on +X
    assert lf[2] > p[SMPL22.index("left_ankle"), 2]  # toes point to +Z (facing +Z)
    # a human: ~1.6-1.9 m from foot to head top (head joint sits ~10 cm below the crown)
    assert 1.45 < float(head[1] - lf[1]) < 1.8


def test_amass_root_rotation_stands_the_body_up_in_z_up_world():
    # AMASS's typical root orientation: +90° about X maps SMPL's Y-up rest frame to Z-up
    R = torch.eye(3).repeat(22, 1, 1)
    R[0] = axis_angle_to_matrix(torch.tensor([math.pi / 2, 0, 0]))
    p = forward_kinematics(SMPL22, R, torch.tensor([0.0, 0.0, 0.93]))
    assert p[SMPL22.index("head"), 2] > 1.4
    assert abs(float(p[SMPL22.index("left_foot"), 2])) < 0.05  # feet on the ground


def test_forward_kinematics_rotates_children_about_the_parent_joint():
    R = torch.eye(3).repeat(3, 1, 1)
    sk = Skeleton(("a", "b", "c"), (-1, 0, 1), torch.tensor([[0, 0, 0], [1.0, 0, 0], [1.0, 0, 0]]))
    R[1] = axis_angle_to_matrix(torch.tensor([0, 0, math.pi / 2]))
    p = forward_kinematics(sk, R, torch.tensor([5.0, 0, 0]))
    np.testing.assert_allclose(p, [[5, 0, 0], [6, 0, 0], [6, 1, 0]], atol=1e-6)
    # batched over leading dims
    assert forward_kinematics(sk, R.expand(4, 2, 3, 3, 3), torch.zeros(4, 2, 3)).shape == (4, 2, 3, 3)


def test_skeleton_rejects_bad_trees():
    with pytest.raises(ValueError):
        Skeleton(("a", "b"), (-1, 1), torch.zeros(2, 3))
    with pytest.raises(KeyError, match="no joint named"):
        SMPL22.index("tail")


def _random_motion(T=40, seed=0, fps=30.0):
    g = torch.Generator().manual_seed(seed)
    aa = 0.4 * torch.randn(T, 22, 3, generator=g)
    return Motion(torch.randn(T, 3, generator=g), axis_angle_to_matrix(aa), fps, name="rand")


def test_features_round_trip_and_layout():
    m = _random_motion()
    f = m.to_features()
    assert f.shape == (40, FEATURE_DIM) == (40, 135)
    np.testing.assert_array_equal(f[:, :3], m.trans)
    np.testing.assert_allclose(f[:, 3:9], torch.cat([m.rot[:, 0, :, 0], m.rot[:, 0, :, 1]], -1))
    back = Motion.from_features(f, m.fps)
    np.testing.assert_allclose(back.rot, m.rot, atol=1e-6)
    np.testing.assert_allclose(back.joint_positions(), m.joint_positions(), atol=1e-5)
    with pytest.raises(ValueError, match="135"):
        Motion.from_features(torch.zeros(3, 134), 30)


def test_resample_by_time():
    m = _random_motion(T=31, fps=30.0)  # 1 s
    up = m.resample(120.0)
    assert len(up) == 121 and up.fps == 120.0
    np.testing.assert_allclose(up.rot[::4], m.rot, atol=1e-5)
    np.testing.assert_allclose(up.trans[::4], m.trans, atol=1e-5)
    # halfway sample is the slerp midpoint: equal angle to both neighbours
    a = geodesic_angle(m.rot[0], up.rot[2])
    b = geodesic_angle(up.rot[2], m.rot[1])
    np.testing.assert_allclose(a, b, atol=1e-5)
    down = m.resample(10.0)
    assert len(down) == 11
    np.testing.assert_allclose(down.rot, m.rot[::3], atol=1e-5)


def test_mirror_reflects_joint_positions_and_is_an_involution():
    m = _random_motion()
    mm = m.mirror()
    p, pm = m.joint_positions(), mm.joint_positions()
    expected = p[:, list(MIRROR_SMPL22)] * torch.tensor([-1.0, 1.0, 1.0])
    np.testing.assert_allclose(pm, expected, atol=1e-5)
    np.testing.assert_allclose(mm.mirror().rot, m.rot, atol=1e-6)
    assert torch.linalg.det(mm.rot).min() > 0.999  # still proper rotations


def test_motion_validates_shapes_and_slices():
    m = _random_motion()
    assert len(m[:10]) == 10 and len(m[5]) == 1
    assert m.duration == pytest.approx(39 / 30)
    with pytest.raises(ValueError, match="expected trans"):
        Motion(torch.zeros(5, 3), torch.zeros(4, 22, 3, 3), 30)
    with pytest.raises(ValueError, match="fps"):
        Motion(torch.zeros(4, 3), torch.eye(3).repeat(4, 22, 1, 1), 0)


@pytest.mark.parametrize("what", ["trans", "rot"])
@pytest.mark.parametrize("value", [float("nan"), float("inf"), -float("inf")])
@pytest.mark.parametrize("where", [0, -1])
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_motion_refuses_non_finite_values(what, value, where, dtype):
    trans, rot = torch.zeros(4, 3, dtype=dtype), torch.eye(3, dtype=dtype).expand(4, 22, 3, 3).clone()
    t = trans if what == "trans" else rot
    t.view(-1)[where] = value
    index = [int(i) for i in np.unravel_index(t.numel() - 1 if where == -1 else 0, t.shape)]
    with pytest.raises(ValueError, match=rf"{what} holds NaN or inf \(first at index {re.escape(str(index))}\)"):
        Motion(trans, rot, 30.0, name="bad")


def test_motion_accepts_finite_extremes_and_no_frames():
    big = torch.finfo(torch.float32).max
    Motion(torch.tensor([[big, -big, 0.0]]), torch.eye(3).expand(1, 22, 3, 3), 30.0)
    empty = Motion(torch.zeros(0, 3), torch.zeros(0, 22, 3, 3), 30.0)
    assert len(empty) == 0 and len(_random_motion()[5:5]) == 0


@pytest.mark.parametrize("fps", [0, -30, float("nan"), float("inf"), "30", None, True])
def test_motion_refuses_bad_fps(fps):
    with pytest.raises(ValueError, match="fps must be a positive finite number"):
        Motion(torch.zeros(2, 3), torch.eye(3).expand(2, 22, 3, 3), fps)


# --- the compiled forward kinematics (lab.geometry.skeleton_compiled: training's fast joint term) --------
def test_compiled_forward_kinematics_matches_torch_values_and_gradients():
    from lab.geometry.rotations import rot6d_to_matrix
    from lab.geometry.skeleton import SMPL22, forward_kinematics
    from lab.geometry.skeleton_compiled import forward_kinematics_6d

    g = torch.Generator().manual_seed(0)
    r6, trans = torch.randn(4, 7, 22, 6, generator=g), torch.randn(4, 7, 3, generator=g)
    r6[1, 2, 5, :3] = 0.0  # a first column of zeros: rot6d_to_matrix's clamped norm
    r6[2, 3, 7] = torch.tensor([0.0, 1.0, 0.0, 0.0, 2.0, 0.0])  # parallel columns: the second norm clamped
    w = torch.randn(4, 7, 22, 3, generator=g)

    def run(fk, dtype):
        r, t = r6.to(dtype).requires_grad_(), trans.to(dtype).requires_grad_()
        pos = fk(r, t)
        (pos * w.to(dtype)).sum().backward()
        return pos, r.grad, t.grad

    exact = run(lambda r, t: forward_kinematics(SMPL22, rot6d_to_matrix(r), t), torch.float64)
    compiled = run(lambda r, t: forward_kinematics_6d(SMPL22, r, t), torch.float32)
    clamped = [(1, 2, 5), (2, 3, 7)]  # where a norm is clamped the gradient is ~1e8 times larger: apart
    g_exact, g_compiled = exact[1].clone(), compiled[1].clone()
    for i in clamped:
        torch.testing.assert_close(g_compiled[i].double(), g_exact[i], rtol=1e-4,
                                   atol=1e-3 * float(g_exact[i].abs().max()))
        g_exact[i] = g_compiled[i] = 0.0
    for a, b, name in zip((exact[0], g_exact, exact[2]), (compiled[0], g_compiled, compiled[2]),
                          ("positions", "6D gradient", "root gradient")):
        assert b.dtype == torch.float32 and b.shape == a.shape, name
        torch.testing.assert_close(b.detach().double(), a.detach(), rtol=0, atol=1e-5 * float(a.detach().abs().max()),
                                   msg=name)


def test_compiled_forward_kinematics_rejects_what_it_cannot_run():
    from lab.geometry.skeleton import SMPL22
    from lab.geometry.skeleton_compiled import forward_kinematics_6d

    with pytest.raises(ValueError, match="float32"):
        forward_kinematics_6d(SMPL22, torch.zeros(2, 22, 6, dtype=torch.float64), torch.zeros(2, 3))
    with pytest.raises(ValueError, match=r"r6 \(\.\.\., 22, 6\)"):
        forward_kinematics_6d(SMPL22, torch.zeros(2, 21, 6), torch.zeros(2, 3))
    with pytest.raises(ValueError, match="leading shape"):
        forward_kinematics_6d(SMPL22, torch.zeros(2, 22, 6), torch.zeros(3, 3))
