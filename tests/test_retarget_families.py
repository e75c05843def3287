"""Retargeting without a joint_map: each naming family is detected from the joint names.

Each test writes the CMU-like fixture (MotionBuilder names) under another family's names, with
the same roles, and checks that every limb bone then points exactly as in the original: a
family mistaken for another (LeftShoulder = clavicle in MotionBuilder names, = shoulder in
3ds-Max names) or a side swapped would move an arm or a leg.
"""

import re

import numpy as np
import pytest
import torch
from conftest import ROOT

from lab.geometry.skeleton import SMPL22
from lab.io import load_bvh
from lab.io.retarget import JOINT_MAP_FAMILIES, canonical_joint_name, detect_family

CMU = ROOT / "tests" / "data" / "bvh" / "cmu_like.bvh"
LIMBS = [(f"{s}_{a}", f"{s}_{b}") for s in ("left", "right")
         for a, b in [("hip", "knee"), ("knee", "ankle"), ("shoulder", "elbow"), ("elbow", "wrist")]]


def _sides(pairs, fmt):
    return {f"{side}{mb}": fmt.format(side=side, s=side[0], S=side[0].upper(), name=name)
            for side in ("Left", "Right") for mb, name in pairs}


# MotionBuilder name in the fixture -> the same role's name in another family
RENAMES = {
    "3dsmax": {"LowerBack": "Waist", "Spine": "lowerback", "Spine1": "Chest", **_sides(
        [("UpLeg", "Hip"), ("Leg", "Knee"), ("Foot", "Ankle"), ("ToeBase", "Toe"), ("Shoulder", "Collar"),
         ("Arm", "Shoulder"), ("ForeArm", "Elbow"), ("Hand", "Wrist")], "{side}{name}")},
    "daz": {"Hips": "hip", "Spine": "abdomen", "Spine1": "chest", "Neck": "neck", "Head": "head", **_sides(
        [("UpLeg", "Thigh"), ("Leg", "Shin"), ("Foot", "Foot"), ("Shoulder", "Collar"), ("Arm", "Shldr"),
         ("ForeArm", "ForeArm"), ("Hand", "Hand")], "{s}{name}")},
    "mixamo": {},  # the namespace alone, below
    "unity": {"Spine1": "Chest", **_sides(
        [("UpLeg", "UpperLeg"), ("Leg", "LowerLeg"), ("Foot", "Foot"), ("ToeBase", "Toes"), ("Shoulder", "Shoulder"),
         ("Arm", "UpperArm"), ("ForeArm", "LowerArm"), ("Hand", "Hand")], "{name}_{S}")},
    "unreal": {"Hips": "pelvis", "Spine": "spine_01", "Spine1": "spine_02", "Neck": "neck_01", "Head": "head", **_sides(
        [("UpLeg", "thigh"), ("Leg", "calf"), ("Foot", "foot"), ("ToeBase", "ball"), ("Shoulder", "clavicle"),
         ("Arm", "upperarm"), ("ForeArm", "lowerarm"), ("Hand", "hand")], "{name}_{s}")},
}
EXPECTED_FAMILY = {"3dsmax": "3dsmax", "daz": "daz", "mixamo": "motionbuilder", "unity": "unity", "unreal": "unreal"}


def _rename(text: str, mapping: dict[str, str], prefix: str = "") -> str:
    return re.sub(r"(ROOT|JOINT) (\S+)", lambda m: f"{m.group(1)} {prefix}{mapping.get(m.group(2), m.group(2))}", text)


def _add_ground_root(text: str, name: str = "joint_Root") -> str:
    """Put a ground-level root joint (6 channels, all zero) above the hips."""
    head, motion = text.split("MOTION\n")
    body = head.replace("HIERARCHY\n", "", 1)
    body = body.replace("ROOT ", "JOINT ", 1)
    hier = (f"HIERARCHY\nROOT {name}\n{{\n\tOFFSET 0 0 0\n"
            "\tCHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation\n" + body + "}\n")
    lines = motion.strip().splitlines()
    rows = ["0 0 0 0 0 0 " + r for r in lines[2:]]
    return hier + "MOTION\n" + "\n".join(lines[:2] + rows) + "\n"


def _limb_directions(m):
    p = m.joint_positions().double()
    d = torch.stack([p[:, SMPL22.index(b)] - p[:, SMPL22.index(a)] for a, b in LIMBS], 1)
    return d / d.norm(dim=-1, keepdim=True)


def _angle_deg(a, b):
    return torch.rad2deg(torch.arccos((a * b).sum(-1).clamp(-1, 1)))


@pytest.mark.parametrize("family", list(RENAMES))
def test_each_family_loads_with_no_joint_map(tmp_path, family):
    text = _rename(CMU.read_text(), RENAMES[family], prefix="mixamorig:" if family == "mixamo" else "")
    if family in ("unity", "unreal"):
        text = _add_ground_root(text)
    path = tmp_path / f"{family}.bvh"
    path.write_text(text)
    names = re.findall(r"(?:ROOT|JOINT) (\S+)", text)
    assert detect_family(names)[0] == EXPECTED_FAMILY[family]
    ref, m = load_bvh(CMU), load_bvh(path)
    assert len(m) == len(ref) == 3  # the leading T-pose is still dropped
    err = _angle_deg(_limb_directions(m), _limb_directions(ref))
    assert err.max() < 0.01, f"{family}: limb directions differ by up to {err.max():.3f}°"
    # left is left: the left hip sits at +X of SMPL's pelvis frame (SMPL: left = +X)
    p = m.joint_positions().double()
    local = (m.rot[:, 0].double().transpose(-1, -2) @ (p[:, SMPL22.index("left_hip")] - p[:, 0])[..., None])[..., 0]
    assert (local[:, 0] > 0.03).all()
    # the motion stands on the floor: its lowest joint's 5th percentile is at z = 0
    assert abs(float(torch.quantile(p[..., 2].amin(-1), 0.05))) < 1e-5


def test_families_are_told_apart_where_names_clash():
    # LeftShoulder is the clavicle to MotionBuilder and the shoulder joint to 3ds Max
    mb = ["Hips", "LeftUpLeg", "LeftLeg", "LeftShoulder", "LeftArm", "LeftForeArm", "LeftHand", "Spine"]
    mx = ["Hips", "LeftHip", "LeftKnee", "LeftCollar", "LeftShoulder", "LeftElbow", "LeftWrist", "lowerback"]
    assert detect_family(mb)[0] == "motionbuilder" and detect_family(mx)[0] == "3dsmax"
    assert JOINT_MAP_FAMILIES["motionbuilder"]["leftshoulder"] == "left_collar"
    assert JOINT_MAP_FAMILIES["3dsmax"]["leftshoulder"] == "left_shoulder"


@pytest.mark.parametrize("name,canon", [
    ("mixamorig:LeftUpLeg", "leftupleg"), ("lThigh", "leftthigh"), ("rCollar", "rightcollar"),
    ("LHipJoint", "lefthipjoint"), ("UpperLeg_L", "leftupperleg"), ("thigh_r", "rightthigh"),
    ("Left Arm", "leftarm"), ("LowerBack", "lowerback"), ("lowerback", "lowerback"), ("Root", "root"),
    ("spine_01", "spine01"), ("RightHand", "righthand"), ("Hips", "hips"),
])
def test_canonical_joint_names(name, canon):
    assert canonical_joint_name(name) == canon


def test_floor_and_root_scale_can_be_turned_off():
    raw = load_bvh(CMU, scale_root=False, floor=None)
    sized = load_bvh(CMU, floor=None)
    floored = load_bvh(CMU)
    # same pose; the trajectory is scaled by a leg-length ratio, then shifted vertically
    np.testing.assert_allclose(floored.rot, raw.rot, atol=1e-6)
    ratio = float(sized.trans[0].norm() / raw.trans[0].norm())
    np.testing.assert_allclose(sized.trans, raw.trans * ratio, atol=1e-5)
    assert 0.5 < ratio < 2.0
    np.testing.assert_allclose(floored.trans[:, :2], sized.trans[:, :2], atol=1e-6)
    with pytest.raises(ValueError, match="floor"):
        load_bvh(CMU, floor="lowest")
