import math

import numpy as np
import pytest
import torch

from lab.geometry.rotations import axis_angle_to_matrix, euler_to_matrix, rotation_about_z
from lab.geometry.skeleton import SMPL22
from lab.motion import Motion
from lab.motion.canonical import CanonicalFrame, canonicalize

L_HIP, R_HIP = SMPL22.index("left_hip"), SMPL22.index("right_hip")


def random_motion(T=40, seed=0, yaw=0.7, tilt=0.3) -> Motion:
    """A synthetic clip: an upright-ish body (rest Y-up frame turned Z-up) with random
    local rotations, a random heading ``yaw`` plus up to ``tilt`` rad of random tilt, wandering
    about a random world position."""
    g = torch.Generator().manual_seed(seed)
    up = euler_to_matrix(torch.tensor([math.pi / 2, 0.0, 0.0]))  # rest Y-up -> world Z-up
    heading = rotation_about_z(torch.tensor(yaw))
    tilt_aa = (torch.rand(T, 3, generator=g) - 0.5) * 2 * tilt
    root = heading @ axis_angle_to_matrix(tilt_aa) @ up
    local = axis_angle_to_matrix((torch.rand(T, 21, 3, generator=g) - 0.5) * 1.0)
    rot = torch.cat([root[:, None], local], dim=1)
    trans = torch.tensor([3.0, -2.0, 0.9]) + torch.cumsum(torch.randn(T, 3, generator=g) * 0.02, 0)
    return Motion(trans, rot, fps=30.0, name="synthetic")


def rigid_copy(m: Motion, angle: float, shift) -> Motion:
    """The same motion recorded in a world rotated about Z by ``angle`` and shifted."""
    Rz = rotation_about_z(torch.tensor(angle))
    rot = m.rot.clone()
    rot[:, 0] = Rz @ m.rot[:, 0]
    return Motion(m.trans @ Rz.T + torch.tensor(shift), rot, m.fps, name=m.name)


def test_first_pelvis_at_origin_and_hips_along_x():
    c, frame = canonicalize(random_motion())
    j0 = c.joint_positions()[0]
    assert torch.allclose(c.trans[0], torch.zeros(3), atol=1e-6)
    assert torch.allclose(j0[0], torch.zeros(3), atol=1e-6)
    hips = j0[R_HIP] - j0[L_HIP]
    assert hips[0] > 0.05  # +X, not -X
    assert abs(hips[1]) < 1e-6  # no Y component
    # Z is kept as "up": the canonical rotation is a turn about Z only
    assert torch.allclose(frame.rotation[2], torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64))
    assert torch.allclose(frame.rotation[:, 2], torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64))


def test_hip_vector_has_no_z_component_when_body_is_level():
    # with no tilt the hips are level, so the full hip vector lies along +X
    c, _ = canonicalize(random_motion(tilt=0.0))
    j0 = c.joint_positions()[0]
    hips = j0[R_HIP] - j0[L_HIP]
    assert hips[0] > 0.05 and abs(hips[1]) < 1e-6 and abs(hips[2]) < 1e-6


def test_joint_positions_unchanged_up_to_the_rigid_transform():
    m = random_motion()
    c, frame = canonicalize(m)
    world = m.joint_positions()
    canon = c.joint_positions()
    assert torch.allclose(canon, frame.apply_points(world), atol=1e-5)
    # rigid: pairwise distances between all joints of a frame are preserved
    assert torch.allclose(torch.cdist(canon, canon), torch.cdist(world, world), atol=1e-5)
    # local rotations untouched
    assert torch.equal(c.rot[:, 1:], m.rot[:, 1:])


@pytest.mark.parametrize("angle", [0.0, 0.3, -1.9, math.pi, 2.5 * math.pi])
def test_rotated_and_translated_copy_gives_same_canonical_motion(angle):
    m = random_motion(seed=1)
    m2 = rigid_copy(m, angle, shift=(10.0, -4.0, 0.25))
    c1, _ = canonicalize(m)
    c2, _ = canonicalize(m2)
    assert torch.allclose(c1.trans, c2.trans, atol=1e-5)
    assert torch.allclose(c1.rot, c2.rot, atol=1e-5)
    assert torch.allclose(c1.to_features(), c2.to_features(), atol=1e-5)
    # ... while before canonicalising the features differ
    if abs(math.remainder(angle, 2 * math.pi)) > 0.1:
        assert not torch.allclose(m.to_features(), m2.to_features(), atol=1e-2)


def test_invert_apply_roundtrip_and_other_motion():
    m = random_motion(seed=2)
    c, frame = canonicalize(m)
    back = frame.invert(c)
    assert torch.allclose(back.trans, m.trans, atol=1e-5)
    assert torch.allclose(back.rot, m.rot, atol=1e-5)
    # any motion can go into and out of the frame, e.g. one "generated" in it
    other = random_motion(seed=3, yaw=-2.0)
    again = frame.apply(frame.invert(other))
    assert torch.allclose(again.trans, other.trans, atol=1e-5)
    assert torch.allclose(again.rot, other.rot, atol=1e-5)
    assert back.fps == m.fps and back.name == m.name


def test_amass_trans_needs_the_pelvis_offset():
    m = random_motion(seed=4, yaw=2.2)
    c, frame = canonicalize(m)
    r = SMPL22.root_offset
    amass_trans = m.trans - r  # model origin, as AMASS stores it
    trans_c, root_c = frame.apply_amass(amass_trans, m.rot[:, 0])
    # correct: the canonical AMASS trans is the canonical pelvis minus the offset
    assert torch.allclose(trans_c, c.trans - r, atol=1e-5)
    assert torch.allclose(root_c, c.rot[:, 0], atol=1e-6)
    # naive: treating AMASS trans as a point shifts the body by R r - r
    naive = frame.apply_points(amass_trans)
    R = frame.rotation.float()
    jump = (naive - trans_c)
    assert torch.allclose(jump, (r - R @ r).expand_as(jump), atol=1e-5)
    assert jump.norm(dim=-1).min() > 0.05  # centimetres, visible
    # and back
    t_back, r_back = frame.invert_amass(trans_c, root_c)
    assert torch.allclose(t_back, amass_trans, atol=1e-5)
    assert torch.allclose(r_back, m.rot[:, 0], atol=1e-6)


def test_frame_is_plain_data(tmp_path):
    _, frame = canonicalize(random_motion(seed=5))
    np.savez(tmp_path / "frame.npz", **frame.to_dict())
    with np.load(tmp_path / "frame.npz", allow_pickle=False) as z:
        loaded = CanonicalFrame.from_dict(z)
    assert torch.equal(loaded.rotation, frame.rotation) and torch.equal(loaded.origin, frame.origin)
    assert "CanonicalFrame(rotation=" in repr(frame)


def test_bad_input_gives_clear_errors():
    with pytest.raises(ValueError, match=r"must be \(3, 3\)"):
        CanonicalFrame(torch.eye(4), torch.zeros(3))
    with pytest.raises(ValueError, match="not a rotation"):
        CanonicalFrame(torch.eye(3) * 2, torch.zeros(3))
    with pytest.raises(ValueError, match="not a rotation"):
        CanonicalFrame(torch.diag(torch.tensor([-1.0, 1.0, 1.0])), torch.zeros(3))
    with pytest.raises(ValueError, match=r"origin must be \(3,\)"):
        CanonicalFrame(torch.eye(3), torch.zeros(2))
    with pytest.raises(ValueError, match=r"joints must be"):
        CanonicalFrame.from_joints(torch.zeros(5, 3))
    with pytest.raises(KeyError, match="missing key"):
        CanonicalFrame.from_dict({"rotation": np.eye(3)})
    # hips stacked vertically: no horizontal hip direction
    joints = SMPL22.rest_positions().clone()
    joints[L_HIP] = torch.tensor([0.0, 0.0, 1.0])
    joints[R_HIP] = torch.tensor([0.0, 0.0, 0.8])
    with pytest.raises(ValueError, match="no horizontal component"):
        CanonicalFrame.from_joints(joints)
    with pytest.raises(ValueError, match="no frames"):
        canonicalize(random_motion()[0:0])
