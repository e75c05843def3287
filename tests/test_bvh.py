"""BVH: round trip of real samples, third-party readers, a CMU-like file with known bone
directions, channel orders, units, the leading T-pose, joint maps and every kind of bad input."""

import re
import warnings

import numpy as np
import pytest
import torch
from bvh import Bvh
from conftest import ROOT
from scipy.spatial.transform import Rotation

from lab.data.splits import SAMPLES_DIR
from lab.geometry.rotations import axis_angle_to_matrix, geodesic_angle
from lab.geometry.skeleton import SMPL22, SMPL22_NAMES
from lab.io import MotionFormatError, load_amass, load_bvh, save_bvh
from lab.io.bvh import DEFAULT_JOINT_MAP, detect_scale, read_bvh
from lab.motion import Motion

with warnings.catch_warnings():  # bvhio imports PyGLM the old way
    warnings.simplefilter("ignore", PendingDeprecationWarning)
    import bvhio

CMU = ROOT / "tests" / "data" / "bvh" / "cmu_like.bvh"
CMU_UNIT = 0.0254 / 0.45  # metres per unit of the CMU BVH conversions
# Y-up BVH -> Z-up lab world: (x, y, z) -> (x, -z, y)
A = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])


# hand-written elementary rotations (degrees), independent of lab.geometry.rotations
def Rx(d):
    c, s = np.cos(np.radians(d)), np.sin(np.radians(d))
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def Ry(d):
    c, s = np.cos(np.radians(d)), np.sin(np.radians(d))
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def Rz(d):
    c, s = np.cos(np.radians(d)), np.sin(np.radians(d))
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def unit(v):
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


def angle_deg(a, b):
    return np.degrees(np.arccos(np.clip(np.dot(unit(a), unit(b)), -1, 1)))


def bone(motion, frame, a, b):
    p = motion.joint_positions()[frame].double().numpy()
    return unit(p[SMPL22.index(b)] - p[SMPL22.index(a)])


def split_bvh(text):
    """(hierarchy text incl. 'MOTION', header lines, rows as float arrays)."""
    head, rest = text.split("MOTION\n")
    lines = rest.strip().splitlines()
    return head + "MOTION\n", lines[:2], np.array([[float(v) for v in ln.split()] for ln in lines[2:]])


def join_bvh(hier, header, rows):
    return hier + "\n".join(header) + "\n" + "\n".join(" ".join(f"{v:.9f}" for v in r) for r in rows) + "\n"


# --- the lab's own files --------------------------------------------------------------------


@pytest.mark.parametrize("clip", ["walk", "cartwheel", "backflip"])
def test_round_trip_of_real_samples(tmp_path, clip):
    m = load_amass(SAMPLES_DIR / f"{clip}.npz")
    back = load_bvh(save_bvh(m, tmp_path / f"{clip}.bvh"))
    assert back.name == clip and back.fps == m.fps and len(back) == len(m)
    assert back.skeleton is SMPL22
    err_mm = 1000 * (back.joint_positions() - m.joint_positions()).norm(dim=-1).max()
    assert err_mm < 1.0
    assert geodesic_angle(back.rot.double(), m.rot.double()).max() < 1e-4


def test_round_trip_at_gimbal_lock_and_rest_first_frame(tmp_path):
    # ZXY's middle angle is X: a knee bent exactly 90° about X is the gimbal-lock case. Frame 0 is
    # the rest pose, frame 1 far from it: "auto" must not trim a file the lab wrote.
    g = torch.Generator().manual_seed(0)
    rot = axis_angle_to_matrix(0.6 * torch.randn(3, 22, 3, generator=g))
    rot[0] = torch.eye(3)
    rot[1:, SMPL22.index("left_knee")] = axis_angle_to_matrix(torch.tensor([torch.pi / 2, 0, 0]))
    m = Motion(torch.randn(3, 3, generator=g), rot, 29.97, name="g")
    back = load_bvh(save_bvh(m, tmp_path / "g.bvh"))
    assert len(back) == 3 and back.fps == pytest.approx(29.97, rel=1e-7)
    assert geodesic_angle(back.rot.double(), m.rot.double()).max() < 1e-4
    assert (back.joint_positions() - m.joint_positions()).norm(dim=-1).max() < 1e-3


def test_third_party_bvh_package_reads_saved_file(tmp_path):
    m = load_amass(SAMPLES_DIR / "walk.npz")
    mocap = Bvh(save_bvh(m, tmp_path / "walk.bvh").read_text())
    assert mocap.nframes == len(m) and mocap.frame_time == pytest.approx(1 / m.fps)
    names = mocap.get_joints_names()
    assert sorted(names) == sorted(SMPL22_NAMES) and names[0] == "pelvis"
    for j, n in enumerate(SMPL22_NAMES[1:], 1):
        assert mocap.joint_parent(n).name == SMPL22_NAMES[SMPL22.parents[j]]
        np.testing.assert_allclose(mocap.joint_offset(n), 100 * SMPL22.offsets[j].numpy(), atol=1e-5)
    rot = ["Zrotation", "Xrotation", "Yrotation"]
    assert mocap.joint_channels("pelvis") == ["Xposition", "Yposition", "Zposition"] + rot
    for f in (0, 17, len(m) - 1):
        pos = np.array(mocap.frame_joint_channels(f, "pelvis", ["Xposition", "Yposition", "Zposition"]))
        np.testing.assert_allclose(A @ pos / 100, m.trans[f].numpy(), atol=1e-6)
        for n in SMPL22_NAMES:
            R = Rotation.from_euler("ZXY", mocap.frame_joint_channels(f, n, rot), degrees=True).as_matrix()
            j = SMPL22.index(n)
            want = m.rot[f, j].double().numpy()
            np.testing.assert_allclose(A @ R if j == 0 else R, want, atol=1e-5)


def _bvhio_positions(path, frames):
    root = bvhio.readAsHierarchy(str(path))
    joints = {j.Name: j for j, _, _ in root.layout()}
    out = []
    for f in range(frames):
        root.loadPose(f)
        out.append({n: np.array(list(j.PositionWorld)) for n, j in joints.items()})
    return out


def test_bvhio_world_positions_of_saved_file_match_lab_fk(tmp_path):
    # a second, independent reader (bvhio: its own parser, Euler and FK code)
    m = load_amass(SAMPLES_DIR / "cartwheel.npz")[:40]
    seen = _bvhio_positions(save_bvh(m, tmp_path / "c.bvh"), len(m))
    want = m.joint_positions().double().numpy()
    for f in range(len(m)):
        got = np.stack([A @ seen[f][n] / 100 for n in SMPL22_NAMES])
        np.testing.assert_allclose(got, want[f], atol=1e-4)  # bvhio computes in float32


def test_save_rejects_other_skeletons_and_nan(tmp_path):
    raw = load_bvh(CMU, retarget=False)
    with pytest.raises(ValueError, match="SMPL22"):
        save_bvh(raw, tmp_path / "x.bvh")
    m = load_amass(SAMPLES_DIR / "walk.npz")
    m.trans[3, 1] = float("nan")
    with pytest.raises(ValueError, match="NaN"):
        save_bvh(m, tmp_path / "x.bvh")


# --- foreign files: the CMU-like fixture -----------------------------------------------------


def test_bvhio_agrees_with_our_parser_and_fk_on_cmu_fixture():
    # retarget=False keeps the file's skeleton; up="z", scale=1 keeps its axes and units
    raw = load_bvh(CMU, retarget=False, up="z", scale=1.0, skip_first_frame=False)
    assert raw.skeleton.num_joints == 31 and raw.fps == 120.0
    seen = _bvhio_positions(CMU, 4)
    p = raw.joint_positions().double().numpy()
    for f in range(4):
        got = np.stack([seen[f][n] for n in raw.skeleton.names])
        np.testing.assert_allclose(p[f], got, atol=1e-4)


def test_cmu_fixture_retargets_to_known_bone_directions():
    m = load_bvh(CMU, scale_root=False, floor=None)  # CMU units detected, T-pose frame 0 dropped, raw root
    assert len(m) == 3 and m.fps == 120.0 and m.skeleton is SMPL22
    world = lambda R, offset: A @ R @ unit(offset)  # a source bone in the lab world

    # file frame 1: left knee bent 90° (LeftLeg Xrotation 90), both arms straight up
    np.testing.assert_allclose(m.trans[0].numpy(), A @ np.array([1.0, 16.0, 2.0]) * CMU_UNIT, atol=1e-6)
    assert angle_deg(bone(m, 0, "left_knee", "left_ankle"), world(Rx(90), [2.56220, -7.03959, 0])) < 1.0
    assert angle_deg(bone(m, 0, "left_knee", "left_ankle"), [0, 1, 0]) < 21  # shin points backwards
    assert angle_deg(bone(m, 0, "left_shoulder", "left_elbow"), [0, 0, 1]) < 1.0
    assert angle_deg(bone(m, 0, "right_shoulder", "right_elbow"), [0, 0, 1]) < 1.0
    assert angle_deg(bone(m, 0, "right_knee", "right_ankle"), world(np.eye(3), [-2.56826, -7.05623, 0])) < 1.0

    # file frame 2: turned 90° left (Hips Yrotation 90), right knee 45°, left elbow bent forward
    root = Ry(90)
    assert angle_deg(bone(m, 1, "left_shoulder", "left_elbow"), [0, 1, 0]) < 1.0
    assert angle_deg(bone(m, 1, "left_elbow", "left_wrist"), [1, 0, 0]) < 1.0
    assert angle_deg(bone(m, 1, "right_knee", "right_ankle"), world(root @ Rx(45), [-2.56826, -7.05623, 0])) < 1.0
    facing = m.rot[1, 0].double().numpy() @ [0, 0, 1]  # SMPL faces +Z in its rest frame
    assert angle_deg(facing, A @ root @ [0, 0, 1]) < 8  # up to the spines' different lean

    # file frame 3: all three Euler angles on the root and a hip, composed Z then Y then X
    root = Rz(5) @ Ry(30) @ Rx(-10)
    thigh = world(root @ Rz(10) @ Ry(20) @ Rx(-60), [2.44811, -6.72613, 0])
    assert angle_deg(bone(m, 2, "left_hip", "left_knee"), thigh) < 1.0
    arm = world(root @ Rx(15) @ Rz(-45) @ Ry(30) @ Rx(10), [-5.24190, 0, 0])  # Spine leans 15°
    assert angle_deg(bone(m, 2, "right_shoulder", "right_elbow"), arm) < 1.0
    # SMPL's neck -> head spans CMU's Neck -> Neck1 -> Head; Neck1 (unmapped) nods 30°
    head = A @ root @ Rx(15) @ (np.array([-0.05417, 1.74624, 0.17202]) + Rx(30) @ [0.10407, 1.76136, -0.12397])
    assert angle_deg(bone(m, 2, "neck", "head"), head) < 1.0


def test_cmu_rest_pose_stands_on_the_ground_facing_minus_y():
    m = load_bvh(CMU, skip_first_frame=False)
    p = m.joint_positions()[0].numpy()
    assert angle_deg(p[SMPL22.index("head")] - p[0], [0, 0, 1]) < 10  # Z up
    assert abs(p[[SMPL22.index("left_foot"), SMPL22.index("right_foot")], 2]).max() < 0.06  # ground z=0
    assert angle_deg(m.rot[0, 0].numpy() @ [0, 0, 1], [0, -1, 0]) < 8  # BVH +Z forward -> -Y
    # the rest pose retargets to (nearly) SMPL's own T-pose: arms level, legs straight
    assert angle_deg(bone(m, 0, "left_shoulder", "left_elbow"), [1, 0, 0]) < 1.0
    assert angle_deg(bone(m, 0, "right_elbow", "right_wrist"), [-1, 0, 0]) < 1.0


@pytest.mark.parametrize("clip", ["walk", "cartwheel"])
def test_real_clip_under_mixamo_names_retargets_back_to_itself(tmp_path, clip):
    # Renamed to SFU/Mixamo names, a real clip takes the retargeting path (FK of the source,
    # rest correction, bone-direction matching). Its skeleton *is* SMPL22, so every correction
    # is the identity and the original motion must come back.
    m = load_amass(SAMPLES_DIR / f"{clip}.npz")
    text = save_bvh(m, tmp_path / "smpl.bvh").read_text()
    names = {"pelvis": "Hips", "spine1": "Spine", "spine2": "Spine1", "spine3": "Spine2", "neck": "Neck",
             "head": "Head"}
    for side in ("Left", "Right"):
        for smpl, src in [("hip", "UpLeg"), ("knee", "Leg"), ("ankle", "Foot"), ("foot", "ToeBase"),
                          ("collar", "Shoulder"), ("shoulder", "Arm"), ("elbow", "ForeArm"), ("wrist", "Hand")]:
            names[f"{side.lower()}_{smpl}"] = side + src
    for smpl, src in names.items():
        text = re.sub(rf"(ROOT|JOINT) {smpl}\n", rf"\1 mixamorig:{src}\n", text)
    assert "LeftUpLeg" in text and "left_" not in text and "spine" not in text
    (tmp_path / "mixamo.bvh").write_text(text)
    back = load_bvh(tmp_path / "mixamo.bvh", floor=None)  # same legs: scale_root is the identity
    assert len(back) == len(m)
    assert 1000 * (back.joint_positions() - m.joint_positions()).norm(dim=-1).max() < 1.0
    assert geodesic_angle(back.rot.double(), m.rot.double()).max() < 1e-4


def _rechannel(text, orders, root_positions_last=False):
    """Rewrite the CMU-like file with other rotation orders, same pose (via scipy's Euler)."""
    hier, header, rows = split_bvh(text)
    lines, j, out = hier.splitlines(), 0, []
    new_rows = rows.copy()
    for ln in lines:
        if "CHANNELS" in ln:
            order = orders[j % len(orders)]
            rot_names = " ".join(f"{a}rotation" for a in order)
            start = 3 if j == 0 else 6 + 3 * (j - 1)
            angles = Rotation.from_euler("ZYX", rows[:, start:start + 3], degrees=True).as_euler(order, degrees=True)
            if j == 0 and root_positions_last:
                ln = ln.split("CHANNELS")[0] + f"CHANNELS 6 {rot_names} Xposition Yposition Zposition"
                new_rows[:, 0:3], new_rows[:, 3:6] = angles, rows[:, 0:3]
            else:
                names = ("Xposition Yposition Zposition " if j == 0 else "") + rot_names
                ln = ln.split("CHANNELS")[0] + f"CHANNELS {6 if j == 0 else 3} {names}"
                new_rows[:, start:start + 3] = angles
            j += 1
        out.append(ln)
    return join_bvh("\n".join(out) + "\n", header, new_rows)


@pytest.mark.filterwarnings("ignore:Gimbal lock detected")  # scipy; the angles still compose to R
@pytest.mark.parametrize("orders,positions_last", [(["XYZ"], False), (["YZX", "XZY", "ZXY", "YXZ", "XYZ"], True)])
def test_same_pose_in_other_channel_orders_loads_identically(tmp_path, orders, positions_last):
    (tmp_path / "other.bvh").write_text(_rechannel(CMU.read_text(), orders, positions_last))
    assert "Zrotation Yrotation Xrotation" not in (tmp_path / "other.bvh").read_text()
    a, b = load_bvh(CMU, skip_first_frame=False), load_bvh(tmp_path / "other.bvh", skip_first_frame=False)
    np.testing.assert_allclose(b.joint_positions(), a.joint_positions(), atol=1e-5)
    assert geodesic_angle(b.rot.double(), a.rot.double()).max() < 1e-4


def _rescale(text, factor):
    """Multiply every length (OFFSETs, root positions) of the CMU-like file by ``factor``."""
    text = re.sub(r"OFFSET (\S+) (\S+) (\S+)",
                  lambda mt: "OFFSET " + " ".join(f"{float(v) * factor:.9f}" for v in mt.groups()), text)
    hier, header, rows = split_bvh(text)
    rows[:, :3] *= factor
    return join_bvh(hier, header, rows)


@pytest.mark.parametrize("unit,metres", [("m", 1.0), ("cm", 0.01), ("mm", 0.001), ("inch", 0.0254), ("cmu", CMU_UNIT)])
def test_unit_detection_gives_the_same_body(tmp_path, unit, metres):
    path = tmp_path / f"{unit}.bvh"
    path.write_text(_rescale(CMU.read_text(), CMU_UNIT / metres))
    assert detect_scale(read_bvh(path)) == (pytest.approx(metres), unit)
    ref, m = load_bvh(CMU), load_bvh(path)
    raw = load_bvh(path, scale_root=False, floor=None)
    assert float(raw.trans[0, 2]) == pytest.approx(16.0 * CMU_UNIT, abs=1e-6)  # pelvis height ~0.9 m
    np.testing.assert_allclose(m.joint_positions(), ref.joint_positions(), atol=1e-5)
    explicit = load_bvh(path, scale=metres)
    np.testing.assert_allclose(explicit.trans, m.trans, atol=1e-6)


@pytest.mark.filterwarnings("ignore:Gimbal lock detected")
def test_z_up_file_loads_like_the_y_up_one(tmp_path):
    # the CMU-like file in Z-up axes: offsets and root position turn by A, every rotation R by
    # A R Aᵀ, so that each world point p becomes A p
    text = re.sub(r"OFFSET (\S+) (\S+) (\S+)", lambda mt: "OFFSET " + " ".join(
        f"{v:.9f}" for v in A @ np.array([float(x) for x in mt.groups()])), CMU.read_text())
    hier, header, rows = split_bvh(text)
    rows[:, :3] = rows[:, :3] @ A.T
    for c in range(3, rows.shape[1], 3):
        R = A @ Rotation.from_euler("ZYX", rows[:, c:c + 3], degrees=True).as_matrix() @ A.T
        rows[:, c:c + 3] = Rotation.from_matrix(R).as_euler("ZYX", degrees=True)
    (tmp_path / "zup.bvh").write_text(join_bvh(hier, header, rows))
    assert detect_scale(read_bvh(tmp_path / "zup.bvh"), up="z")[1] == "cmu"
    a, b = load_bvh(CMU), load_bvh(tmp_path / "zup.bvh", up="z")
    np.testing.assert_allclose(b.joint_positions(), a.joint_positions(), atol=1e-5)
    assert geodesic_angle(b.rot.double(), a.rot.double()).max() < 1e-4


def test_leading_tpose_frame(tmp_path):
    assert len(load_bvh(CMU)) == 3
    assert len(load_bvh(CMU, skip_first_frame=True)) == 3
    full = load_bvh(CMU, skip_first_frame=False)
    assert len(full) == 4
    np.testing.assert_allclose(load_bvh(CMU).rot, full.rot[1:], atol=1e-7)
    # without its T-pose the clip starts mid-motion: "auto" keeps every frame, True drops one
    hier, header, rows = split_bvh(CMU.read_text())
    (tmp_path / "no_tpose.bvh").write_text(join_bvh(hier, ["Frames: 3", header[1]], rows[1:]))
    assert len(load_bvh(tmp_path / "no_tpose.bvh")) == 3
    assert len(load_bvh(tmp_path / "no_tpose.bvh", skip_first_frame=True)) == 2
    # a clip that really starts at rest and moves smoothly keeps its first frame
    slow = rows[:2].copy()
    slow[1, 3:] = 0.5 * np.sign(rows[1, 3:])
    (tmp_path / "slow.bvh").write_text(join_bvh(hier, ["Frames: 2", header[1]], slow))
    assert len(load_bvh(tmp_path / "slow.bvh")) == 2


def test_mixamo_prefix_and_custom_joint_map(tmp_path):
    ref = load_bvh(CMU)
    text = CMU.read_text()
    (tmp_path / "mixamo.bvh").write_text(re.sub(r"(ROOT|JOINT) (\S+)", r"\1 mixamorig:\2", text))
    np.testing.assert_allclose(load_bvh(tmp_path / "mixamo.bvh").rot, ref.rot, atol=1e-6)

    renamed = tmp_path / "renamed.bvh"
    renamed.write_text(text.replace("JOINT LeftUpLeg", "JOINT L_Thigh").replace("ROOT Hips", "ROOT Root"))
    with pytest.raises(MotionFormatError, match=r"renamed\.bvh: cannot retarget.*pelvis, left_hip"):
        load_bvh(renamed)
    m = load_bvh(renamed, joint_map={**DEFAULT_JOINT_MAP, "L_Thigh": "left_hip", "Root": "pelvis"})
    np.testing.assert_allclose(m.rot, ref.rot, atol=1e-6)
    with pytest.raises(ValueError, match="SMPL22 joint names"):
        load_bvh(CMU, joint_map={"Hips": "hips"})


def test_a_pose_rest_retargets_like_the_t_pose(tmp_path):
    # The same motion on a skeleton whose rest pose has the arms 40° down (an A-pose):
    # descendants' offsets turn by Q, so R'_arm = R_arm Qᵀ and R'_k = Q R_k Qᵀ below it give
    # identical world joints; the rest correction must absorb the difference.
    hier, header, rows = split_bvh(CMU.read_text())
    data = read_bvh(CMU)
    arms = {"LeftArm": Rz(-40), "RightArm": Rz(40)}
    lines, new_rows = hier.splitlines(), rows.copy()
    for arm, Q in arms.items():
        a = data.names.index(arm)
        below = [k for k in range(a + 1, len(data.names)) if _is_below(data.parents, k, a)]
        for k in [a] + below:
            c = 6 + 3 * (k - 1)
            R = Rotation.from_euler("ZYX", rows[:, c:c + 3], degrees=True).as_matrix()
            R = R @ Q.T if k == a else Q @ R @ Q.T
            new_rows[:, c:c + 3] = Rotation.from_matrix(R).as_euler("ZYX", degrees=True)
        for k in below:  # rotate the OFFSET line of each descendant (and its end site)
            i = next(i for i, ln in enumerate(lines) if ln.strip() == f"JOINT {data.names[k]}")
            lines[i + 2] = _rotated_offset(lines[i + 2], Q)
            if lines[i + 4].strip() == "End Site":  # a leaf: its end site turns too
                lines[i + 6] = _rotated_offset(lines[i + 6], Q)
    (tmp_path / "apose.bvh").write_text(join_bvh("\n".join(lines) + "\n", header, new_rows))
    assert detect_scale(read_bvh(tmp_path / "apose.bvh"))[1] == "cmu"
    t, a = load_bvh(CMU, skip_first_frame=False), load_bvh(tmp_path / "apose.bvh", skip_first_frame=False)
    np.testing.assert_allclose(a.joint_positions(), t.joint_positions(), atol=1e-5)
    # bone directions fix the positions; twists and the leaf (wrist) rotations need the rest correction
    arm_joints = [SMPL22.index(f"{s}_{n}") for s in ("left", "right") for n in ("shoulder", "elbow", "wrist")]
    assert torch.rad2deg(geodesic_angle(a.rot[:, arm_joints].double(), t.rot[:, arm_joints].double())).max() < 2.0


def _is_below(parents, k, a):
    while k >= 0:
        k = parents[k]
        if k == a:
            return True
    return False


def _rotated_offset(line, Q):
    head, vals = line.split("OFFSET")
    v = Q @ np.array([float(x) for x in vals.split()])
    return f"{head}OFFSET {v[0]:.9f} {v[1]:.9f} {v[2]:.9f}"


# --- bad input ---------------------------------------------------------------------------------

MINI = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Spine
  {
    OFFSET 0 10 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 10 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.033333
0 90 0 0 0 0 0 0 0
0 90 0 0 0 0 1 2 3
"""

BAD = {  # name: (old, new, expected problem as a regex)
    "no_hierarchy": ("HIERARCHY\n", "HIERARCH\n", r"line 1: expected 'HIERARCHY'"),
    "zero_joints": (MINI[10:MINI.index("MOTION")], "", r"HIERARCHY has no ROOT joint \(zero joints\)"),
    "unclosed_brace": ("    }\n  }\n}\n", "    }\n  }\n", r"'\{' of joint 'Hips' \(line 3\) is never closed"),
    "extra_brace": ("  }\n}\n", "  }\n}\n}\n", r"line 16: unexpected '\}' after the ROOT"),
    "unknown_keyword": ("    OFFSET 0 10 0", "    OFSET 0 10 0", r"line 8: unknown keyword 'OFSET' in joint 'Spine'"),
    "offset_short": ("    OFFSET 0 10 0", "    OFFSET 0 10", r"line 8: OFFSET needs 3 numbers"),
    "offset_long": ("    OFFSET 0 10 0", "    OFFSET 0 10 0 4", r"line 8: OFFSET needs exactly 3 numbers"),
    "offset_text": ("    OFFSET 0 10 0", "    OFFSET 0 ten 0", r"line 8: OFFSET: 'ten' is not a number"),
    "offset_nan": ("    OFFSET 0 10 0", "    OFFSET 0 nan 0", r"line 8: OFFSET: 'nan' is not finite"),
    "no_offset": ("    OFFSET 0 10 0\n", "", r"joint 'Spine' has no OFFSET"),
    "bad_channel": ("3 Zrotation Xrotation Yrotation", "3 Zrotation Xrotation Wrotation",
                    r"line 9: CHANNELS of 'Spine'.*'Wrotation'"),
    "channel_count": ("3 Zrotation Xrotation Yrotation", "3 Zrotation Xrotation",
                      r"line 9: CHANNELS of 'Spine': expected 3 channel names.*'End'"),
    "channel_twice": ("3 Zrotation Xrotation Yrotation", "3 Zrotation Xrotation Zrotation", r"line 9: .*channel twice"),
    "duplicate_name": ("JOINT Spine", "JOINT Hips", r"line 6: duplicate joint name 'Hips'"),
    "second_root": ("}\nMOTION", "}\nROOT B\n{\n OFFSET 0 0 0\n}\nMOTION", r"line 16: a second ROOT"),
    "end_site_empty": ("      OFFSET 0 10 0\n", "", r"End Site must hold exactly one OFFSET"),
    "no_motion": ("MOTION\n", "", r"no MOTION section"),
    "no_frames_line": ("Frames: 2\n", "", r"line 17: expected 'Frames: <count>'"),
    "no_frame_time": ("Frame Time: 0.033333\n", "", r"line 18: expected 'Frame Time: <seconds>'"),
    "frame_time_zero": ("Frame Time: 0.033333", "Frame Time: 0", r"line 18: Frame Time must be a positive"),
    "frame_time_negative": ("Frame Time: 0.033333", "Frame Time: -0.01", r"Frame Time must be a positive"),
    "too_few_rows": ("Frames: 2", "Frames: 3", r"header says Frames: 3 but 2 frame rows follow"),
    "too_many_rows": ("Frames: 2", "Frames: 1", r"header says Frames: 1 but 2 frame rows follow"),
    "zero_frames": ("Frames: 2\nFrame Time: 0.033333\n0 90 0 0 0 0 0 0 0\n0 90 0 0 0 0 1 2 3\n",
                    "Frames: 0\nFrame Time: 0.033333\n", r"no frames \(Frames: 0\)"),
    "short_row": ("0 90 0 0 0 0 1 2 3", "0 90 0 0 0 0 1 2", r"line 20: frame has 8 values; the hierarchy declares 9"),
    "text_value": ("0 90 0 0 0 0 1 2 3", "0 90 0 0 0 0 1 two 3", r"line 20: 'two' is not a number"),
    "nan_value": ("0 90 0 0 0 0 1 2 3", "0 90 0 0 0 0 1 nan 3", r"line 20: value 'nan' \(column 8\) is NaN or inf"),
    "inf_value": ("0 90 0 0 0 0 1 2 3", "0 90 0 0 0 0 1 2 -inf", r"line 20: value '-inf' .*NaN or inf"),
    "empty": (MINI, "\n  \n", r"empty file"),
}


@pytest.fixture
def mini(tmp_path):
    """MINI on disk; it parses, so each mutation below is the only thing wrong."""
    path = tmp_path / "mini.bvh"
    path.write_text(MINI)
    data = read_bvh(path)
    assert data.names == ["Hips", "Spine"] and data.frames.shape == (2, 9) and data.fps == pytest.approx(30.0, rel=1e-4)
    return path


@pytest.mark.parametrize("case", list(BAD))
def test_bad_input_raises_motion_format_error(mini, case):
    old, new, problem = BAD[case]
    text = MINI
    assert old in text
    bad = mini.with_name(f"bad_{case}.bvh")
    bad.write_text(text.replace(old, new, 1))
    with pytest.raises(MotionFormatError) as e:
        load_bvh(bad)
    msg = str(e.value)
    assert msg.startswith(str(bad)) and e.value.path == str(bad)
    assert re.search(problem, msg), msg


def test_missing_binary_and_unmappable_files(tmp_path, mini):
    with pytest.raises(MotionFormatError, match=r"nope\.bvh: file not found"):
        load_bvh(tmp_path / "nope.bvh")
    (tmp_path / "folder.bvh").mkdir()
    with pytest.raises(MotionFormatError, match=r"folder\.bvh: not a file"):
        load_bvh(tmp_path / "folder.bvh")
    (tmp_path / "binary.bvh").write_bytes(b"\x89PNG\r\n\x1a\n\x00\xff\xfe")
    with pytest.raises(MotionFormatError, match=r"binary\.bvh: not a text BVH file"):
        load_bvh(tmp_path / "binary.bvh")
    # MINI parses, but has no legs to retarget from
    with pytest.raises(MotionFormatError, match=r"mini\.bvh: cannot retarget onto SMPL22: "
                                                r"no source joint for left_hip, right_hip"):
        load_bvh(mini)
    assert load_bvh(mini, retarget=False).skeleton.names == ("Hips", "Spine")
    (tmp_path / "one.bvh").write_text(MINI.replace("Frames: 2", "Frames: 1").replace("0 90 0 0 0 0 1 2 3\n", ""))
    with pytest.raises(MotionFormatError, match=r"one\.bvh: only one frame"):
        load_bvh(tmp_path / "one.bvh", skip_first_frame=True, retarget=False)


def test_bad_arguments_raise_value_error(mini):
    with pytest.raises(ValueError, match="up must be"):
        load_bvh(mini, up="x")
    with pytest.raises(ValueError, match="skip_first_frame"):
        load_bvh(mini, skip_first_frame="yes")
    with pytest.raises(ValueError, match="scale"):
        load_bvh(mini, scale=-1.0)
