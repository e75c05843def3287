"""lab.io.deepmimic: the DeepMimic format, the humanoid3d character and the SMPL22 retargeting.

Real data: the 15 pybullet/DeepMimic clips committed under data_samples/raw/.
"""

import json
import math
import pathlib
import xml.etree.ElementTree as ET

import pytest
import torch

from lab.geometry.rotations import geodesic_angle
from lab.geometry.skeleton import SMPL22, forward_kinematics
from lab.io import MotionFormatError, load_deepmimic
from lab.io.deepmimic import (
    C_BODY,
    FRAME_WIDTH,
    HUMANOID3D,
    SMPL22_FROM_DEEPMIMIC,
    Y_UP_TO_Z_UP,
    global_rotations,
    load_deepmimic_source,
    rest_corrections,
    retarget_to_smpl22,
    source_in_lab_world,
)
from lab.motion import Motion

ROOT = pathlib.Path(__file__).resolve().parents[1]

RAW = ROOT / "data_samples" / "raw"
CLIPS = sorted(p.stem[len("humanoid3d_"):] for p in RAW.glob("humanoid3d_*.txt"))

# (SMPL22 joint, its child) <-> (source joint, its child or site): the bones that must agree.
BONES = {
    "spine": (("pelvis", "spine1"), ("root", "chest")),
    "upper spine": (("spine3", "neck"), ("chest", "neck")),
    "neck": (("neck", "head"), ("neck", "head")),
    **{f"{s} thigh": ((f"{s}_hip", f"{s}_knee"), (f"{s}_hip", f"{s}_knee")) for s in ("left", "right")},
    **{f"{s} shin": ((f"{s}_knee", f"{s}_ankle"), (f"{s}_knee", f"{s}_ankle")) for s in ("left", "right")},
    **{f"{s} upper arm": ((f"{s}_shoulder", f"{s}_elbow"), (f"{s}_shoulder", f"{s}_elbow")) for s in ("left", "right")},
    **{f"{s} forearm": ((f"{s}_elbow", f"{s}_wrist"), (f"{s}_elbow", f"{s}_wrist")) for s in ("left", "right")},
}


def _angle_deg(a, b):
    cos = (a * b).sum(-1) / (a.norm(dim=-1) * b.norm(dim=-1))
    return torch.rad2deg(torch.acos(cos.clamp(-1, 1)))


def _bone(p, skel, a, b):
    return p[..., skel.index(b), :] - p[..., skel.index(a), :]


def _frame(**override):
    """One humanoid3d frame: duration 1/30, root at (0, 0.9, 0), all rotations identity."""
    f = [1 / 30, 0.0, 0.9, 0.0] + [1.0, 0.0, 0.0, 0.0] * 3
    for _side in ("right", "left"):
        f += [1.0, 0.0, 0.0, 0.0] + [0.0] + [1.0, 0.0, 0.0, 0.0] * 2 + [0.0]  # hip knee ankle shoulder elbow
    for col, v in override.items():
        f[int(col[1:])] = v
    assert len(f) == FRAME_WIDTH
    return f


def _write(tmp_path, frames, name="clip.txt", **extra):
    path = tmp_path / name
    path.write_text(json.dumps({"Loop": "none", "Frames": frames, **extra}))
    return path


# --- the character ------------------------------------------------------------------------
def test_humanoid3d_offsets_are_the_urdf_joint_origins_scaled():
    """HUMANOID3D = pybullet_data/humanoid/humanoid.urdf joint origins × globalScaling 0.25."""
    text = (RAW / "humanoid.urdf").read_text()
    root = ET.fromstring(text[: text.index("</robot>") + len("</robot>")])  # the file ends in a NUL
    checked = 0
    for joint in root.iter("joint"):
        name = joint.get("name")
        if name == "root":
            continue
        xyz = torch.tensor([float(v) for v in joint.find("origin").get("xyz").split()])
        j = HUMANOID3D.index(name)
        assert HUMANOID3D.names[HUMANOID3D.parents[j]] == joint.find("parent").get("link")
        assert torch.allclose(HUMANOID3D.offsets[j], 0.25 * xyz, atol=1e-5), name
        if joint.get("type") == "revolute":  # knees and elbows hinge about local Z
            assert joint.find("axis").get("xyz").split() == ["0.000000", "0.000000", "1.000000"]
        checked += 1
    assert checked == 14  # 8 spherical, 4 revolute, 2 fixed wrists


def test_source_rest_pose_has_arms_down_faces_plus_x_right_on_plus_z():
    rest = HUMANOID3D.rest_positions()
    for side, z in (("right", 1), ("left", -1)):
        arm = _bone(rest, HUMANOID3D, f"{side}_shoulder", f"{side}_wrist")
        assert _angle_deg(arm, torch.tensor([0.0, -1.0, 0.0])) < 1e-4  # hanging straight down
        assert z * float(rest[HUMANOID3D.index(f"{side}_hip"), 2]) > 0
    toe = _bone(rest, HUMANOID3D, "left_heel", "left_toe")
    assert _angle_deg(toe, torch.tensor([1.0, 0.0, 0.0])) < 1e-4  # feet point along +X


def test_frame_layout_matches_pybullet_interpolator(tmp_path):
    """Column indices of humanoid_pose_interpolator.py: knee 20/34, elbow 29/43, quats w first."""
    cols = {"right_knee": 20, "right_elbow": 29, "left_knee": 34, "left_elbow": 43}
    for joint, col in cols.items():
        m = load_deepmimic_source(_write(tmp_path, [_frame(**{f"c{col}": 0.5})] * 2, f"{joint}.txt"))
        angles = geodesic_angle(m.rot[0], torch.eye(3, dtype=m.rot.dtype).expand_as(m.rot[0]))
        moved = [HUMANOID3D.names[j] for j in torch.nonzero(angles > 1e-6).flatten().tolist()]
        assert moved == [joint]
        assert torch.allclose(m.rot[0, HUMANOID3D.index(joint), :2, :2],
                              torch.tensor([[math.cos(0.5), -math.sin(0.5)], [math.sin(0.5), math.cos(0.5)]],
                                           dtype=m.rot.dtype), atol=1e-9)  # about local Z
    # a quaternion (w, x, y, z) = (cos, sin, 0, 0) at the right hip (cols 16..19) is about X
    m = load_deepmimic_source(_write(tmp_path, [_frame(c16=math.cos(0.3), c17=math.sin(0.3))] * 2))
    R = m.rot[0, HUMANOID3D.index("right_hip")]
    assert abs(float(R[1, 1]) - math.cos(0.6)) < 1e-9 and abs(float(R[2, 1]) - math.sin(0.6)) < 1e-9


def test_quaternions_are_normalised(tmp_path):
    a = load_deepmimic(_write(tmp_path, [_frame(c4=0.9, c5=0.1, c21=0.8, c22=0.3)] * 2, "a.txt"))
    b = load_deepmimic(_write(tmp_path, [_frame(c4=2.7, c5=0.3, c21=0.4, c22=0.15)] * 2, "b.txt"))
    assert torch.allclose(a.rot, b.rot, atol=1e-6) and torch.allclose(a.trans, b.trans, atol=1e-6)


def test_per_frame_durations_are_resampled_by_time(tmp_path):
    # frames at t = 0, 0.1, 0.3, 0.4 with root x = 10 t: uniform 10 fps must give x = 0, 1, 2, 3, 4
    durs, xs = [0.1, 0.2, 0.1, 0.0], [0.0, 1.0, 3.0, 4.0]
    frames = [_frame(c0=d, c1=x) for d, x in zip(durs, xs)]
    m = load_deepmimic_source(_write(tmp_path, frames), fps=10)
    assert m.fps == 10 and len(m) == 5
    assert torch.allclose(m.trans[:, 0], torch.arange(5.0, dtype=m.trans.dtype), atol=1e-9)
    # default rate: 1 / median duration (0.1 s)
    assert load_deepmimic_source(_write(tmp_path, frames)).fps == 10.0


@pytest.mark.parametrize("clip,fps,frames",
                         [("walk", 30, 39), ("backflip", 16, 29), ("spin", 24, 107), ("roll", 60, 121)])
def test_native_rates_of_real_clips(clip, fps, frames):
    m = load_deepmimic(RAW / f"humanoid3d_{clip}.txt")
    assert m.fps == fps and len(m) == frames and m.name == clip and m.rot.dtype == torch.float32


# --- retargeting --------------------------------------------------------------------------
def test_rest_pose_retargets_to_an_upright_body_facing_plus_x_arms_down():
    standing = 0.421546 + 0.40987 + 0.05  # hip-knee-ankle plus the 5 cm sole of the foot box
    src = Motion(torch.tensor([[0.0, standing, 0.0]]), torch.eye(3).repeat(1, HUMANOID3D.num_joints, 1, 1), 30.0,
                 HUMANOID3D)
    p = retarget_to_smpl22(src).joint_positions()[0]
    down, up = torch.tensor([0.0, 0.0, -1.0]), torch.tensor([0.0, 0.0, 1.0])
    for side, y in (("left", 1), ("right", -1)):
        assert _angle_deg(_bone(p, SMPL22, f"{side}_shoulder", f"{side}_elbow"), down) < 1e-3
        assert _angle_deg(_bone(p, SMPL22, f"{side}_knee", f"{side}_ankle"), down) < 1e-3
        assert y * float(p[SMPL22.index(f"{side}_hip"), 1]) > 0.04  # body's left is +Y
        assert float(_bone(p, SMPL22, f"{side}_ankle", f"{side}_foot")[0]) > 0.1  # toes along +X
    assert _angle_deg(_bone(p, SMPL22, "pelvis", "spine1"), up) < 1e-3
    assert abs(float(p[[SMPL22.index("left_foot"), SMPL22.index("right_foot")], 2].min())) < 1e-5
    assert 0.9 < float(p[0, 2]) < 0.96


def test_rest_corrections_lower_the_t_pose_arms_by_90_degrees():
    C = rest_corrections()
    for name in ("left_shoulder", "right_elbow"):
        assert abs(float(torch.rad2deg(geodesic_angle(C[name], C_BODY))) - 90) < 2
    for name in ("left_hip", "pelvis", "neck"):
        assert float(torch.rad2deg(geodesic_angle(C[name], C_BODY))) < 35
    assert torch.equal(C["left_ankle"], C_BODY)


@pytest.mark.parametrize("clip", CLIPS)
def test_mapped_bones_point_like_the_source_on_every_frame(clip):
    src = load_deepmimic_source(RAW / f"humanoid3d_{clip}.txt")
    m = retarget_to_smpl22(src)
    p_s = forward_kinematics(HUMANOID3D, src.rot, src.trans) @ Y_UP_TO_Z_UP.T
    p_t = m.joint_positions().double()
    for bone, ((a, b), (sa, sb)) in BONES.items():
        err = _angle_deg(_bone(p_t, SMPL22, a, b), _bone(p_s, HUMANOID3D, sa, sb))
        assert float(err.max()) < 5.0, f"{clip}: {bone} off by {float(err.max()):.2f}°"
    # the foot (no source ball-of-foot site) follows the source ankle frame exactly
    G_s = global_rotations(HUMANOID3D, src.rot)
    G_t = global_rotations(SMPL22, m.rot.double())
    for side in ("left", "right"):
        want = Y_UP_TO_Z_UP @ G_s[:, HUMANOID3D.index(f"{side}_ankle")] @ C_BODY
        assert float(geodesic_angle(G_t[:, SMPL22.index(f"{side}_ankle")], want).max()) < 1e-3


def _upright_support(src):
    """Frames where the source root is upright and a sole touches its ground; plus 'standing'."""
    p = source_in_lab_world(src)
    G = global_rotations(HUMANOID3D, src.rot)
    upright = G[:, 0, 1, 1] > 0.94  # root's Y axis within ~20° of vertical
    soles = torch.stack([p[:, [16, 17], 2].min(1).values, p[:, [18, 19], 2].min(1).values], 1)
    knee = torch.stack([src.rot[:, HUMANOID3D.index(k)] for k in ("left_knee", "right_knee")], 1)
    knee_angle = geodesic_angle(knee, torch.eye(3, dtype=knee.dtype).expand_as(knee))
    support = upright & (soles.min(1).values < 0.02)
    standing = upright & (soles.max(1).values < 0.03) & (knee_angle.max(1).values < 0.35)
    return support, standing


def test_walk_feet_touch_the_ground():
    m = load_deepmimic(RAW / "humanoid3d_walk.txt")
    p = m.joint_positions()
    foot = p[:, [SMPL22.index(n) for n in ("left_ankle", "right_ankle", "left_foot", "right_foot")], 2].min(1).values
    assert float((foot.abs() < 0.03).float().mean()) > 0.9, foot
    assert float(foot.min()) > -0.02


@pytest.mark.parametrize("clip", ["walk", "jump", "spin", "dance_a", "kick", "backflip", "getup_facedown"])
def test_feet_on_the_ground_and_pelvis_height_human_when_standing(clip):
    src = load_deepmimic_source(RAW / f"humanoid3d_{clip}.txt")
    m = retarget_to_smpl22(src)
    p = m.joint_positions()
    support, standing = _upright_support(src)
    assert support.sum() >= 5
    feet = [SMPL22.index(n) for n in ("left_ankle", "right_ankle", "left_foot", "right_foot")]
    foot = p[support][:, feet, 2].min(1).values
    # SMPL22's lowest foot joint is the ball of the foot; the source's is its toe tip or
    # heel, so at toe-off / heel-strike the two differ by a few cm
    assert float(foot.abs().median()) < 0.02 and float(foot.abs().max()) < 0.06, f"{clip}: {foot}"
    if standing.any():
        z = m.trans[standing, 2]
        assert 0.85 < float(z.min()) and float(z.max()) < 1.0, f"{clip}: standing pelvis heights {z}"


def test_joint_map_can_be_overridden():
    src = load_deepmimic_source(RAW / "humanoid3d_walk.txt")
    jm = {k: v for k, v in SMPL22_FROM_DEEPMIMIC.items() if k != "neck"}  # neck rides on spine3
    m = retarget_to_smpl22(src, joint_map=jm)
    assert torch.allclose(m.rot[:, SMPL22.index("neck")], torch.eye(3).expand(len(m), 3, 3), atol=1e-6)
    with pytest.raises(KeyError, match="no joint named 'spine9'"):
        retarget_to_smpl22(src, joint_map={**SMPL22_FROM_DEEPMIMIC, "spine9": "chest"})
    with pytest.raises(ValueError, match="pelvis"):
        retarget_to_smpl22(src, joint_map={"neck": "neck"})


# --- bad input ----------------------------------------------------------------------------
def _bad(tmp_path, text, name="bad.txt"):
    path = tmp_path / name
    path.write_text(text) if isinstance(text, str) else path.write_bytes(text)
    return path


@pytest.mark.parametrize(
    "content,problem",
    [
        (b"\x89PNG\r\n\x1a\n\x00\x00\xff\xfe", "not a text file"),
        ("Frames: 1 2 3", "not valid JSON"),
        ("[1, 2, 3]", "expected a JSON object"),
        ('{"Loop": "wrap"}', "missing key 'Frames'"),
        ('{"Frames": []}', "non-empty list"),
        ('{"Frames": [1, 2]}', "frame 0 is a int"),
        ('{"Frames": [[0.1, 0.0, 0.9]]}', "frame 0 has 3 numbers; expected 44"),
    ],
)
def test_malformed_files_raise_motion_format_error(tmp_path, content, problem):
    path = _bad(tmp_path, content)
    with pytest.raises(MotionFormatError, match=problem) as e:
        load_deepmimic(path)
    assert str(path) in str(e.value)


def test_missing_file(tmp_path):
    with pytest.raises(MotionFormatError, match="file not found") as e:
        load_deepmimic(tmp_path / "nope.txt")
    assert "nope.txt" in str(e.value)


def test_truncated_real_file(tmp_path):
    text = (RAW / "humanoid3d_walk.txt").read_text()
    path = _bad(tmp_path, text[: len(text) // 2], "walk_cut.txt")
    with pytest.raises(MotionFormatError, match=r"walk_cut.txt: not valid JSON .*truncated"):
        load_deepmimic(path)


def test_wrong_width_names_the_frame(tmp_path):
    frames = [_frame()] * 5
    frames[3] = frames[3][:-1]
    with pytest.raises(MotionFormatError, match="frame 3 has 43 numbers; expected 44"):
        load_deepmimic(_write(tmp_path, frames))


@pytest.mark.parametrize("token", ["NaN", "Infinity", "-Infinity"])
def test_nan_and_inf_are_rejected(tmp_path, token):
    text = json.dumps({"Frames": [_frame()] * 3}).replace("0.9", token, 1)  # root height of frame 0
    with pytest.raises(MotionFormatError, match="frame 0, column 2 is NaN or inf"):
        load_deepmimic(_bad(tmp_path, text))


def test_non_numbers_zero_quaternions_and_bad_durations(tmp_path):
    with pytest.raises(MotionFormatError, match="non-number"):
        load_deepmimic(_write(tmp_path, [_frame(c5="0.1")] * 2))
    with pytest.raises(MotionFormatError, match="quaternion at column 8 is zero"):
        load_deepmimic(_write(tmp_path, [_frame(c8=0.0)] * 2))
    with pytest.raises(MotionFormatError, match="frame 0 has non-positive duration"):
        load_deepmimic(_write(tmp_path, [_frame(c0=-0.1)] * 2))
