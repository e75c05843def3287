"""ASCII FBX 6.1: a file the test writes from the CMU-like BVH fixture must load exactly like the
BVH (an independent parser and transform chain), with any rotation order and pre-rotations;
bad files raise MotionFormatError naming the file."""

import numpy as np
import pytest
import torch
from conftest import ROOT
from scipy.spatial.transform import Rotation

from lab.geometry.rotations import geodesic_angle
from lab.io import MotionFormatError, load_bvh
from lab.io.bvh import detect_scale, read_bvh
from lab.io.fbx import FBX_TICKS_PER_SECOND, load_fbx, read_fbx

# scipy's as_euler warns at the fixture's exact 90° angles; the angles still compose to R
pytestmark = pytest.mark.filterwarnings("ignore:Gimbal lock detected")

CMU = ROOT / "tests" / "data" / "bvh" / "cmu_like.bvh"
ORDERS = {0: "XYZ", 1: "XZY", 2: "YZX", 3: "YXZ", 4: "ZXY", 5: "ZYX"}  # FBX enum -> extrinsic order


def _vec(v):
    return ",".join(f"{x:.12f}" for x in v)


def bvh_to_fbx(bvh_path, orders=None, pre_rotations=None, fps=24.0, drop=()) -> str:
    """The BVH fixture as an ASCII FBX 6.1 text, in centimetres.

    ``orders[j]``: the FBX RotationOrder of joint j (default 0 = XYZ); ``pre_rotations[j]``: a
    PreRotation (degrees, XYZ) of joint j, compensated in its animated rotation so that the pose
    is unchanged. Angles are converted with scipy (an independent implementation).
    """
    data = read_bvh(bvh_path)
    unit_cm = detect_scale(data)[0] * 100.0
    T = len(data.frames)
    orders = orders or {}
    pre_rotations = pre_rotations or {}
    models, conns, takes = [], ['\tConnect: "OO", "Model::%s", "Model::Scene"' % data.names[0]], []
    dt = FBX_TICKS_PER_SECOND // int(fps)
    for j, (name, parent, chans, start) in enumerate(zip(data.names, data.parents, data.channels, data.channel_starts)):
        rot_cols = [start + k for k, c in enumerate(chans) if c.endswith("rotation")]
        bvh_order = "".join(c[0] for c in chans if c.endswith("rotation"))
        R = Rotation.from_euler(bvh_order, data.frames[:, rot_cols], degrees=True)  # intrinsic, upper case
        order = orders.get(j, 0)
        ext = ORDERS[order].lower()  # FBX order "XYZ": X applied first = extrinsic "xyz"

        def fbx_angles(rot, ext=ext):  # (T, 3) X, Y, Z angles of the FBX Euler order
            a = np.atleast_2d(rot.as_euler(ext, degrees=True))
            out = np.zeros_like(a)
            for k, ax in enumerate(ext):
                out[:, "xyz".index(ax)] = a[:, k]
            return out

        # rest: Lcl Rotation = PreRotation⁻¹, so that the rest pose is the BVH's (all identity)
        P = Rotation.from_euler("xyz", pre_rotations[j], degrees=True) if j in pre_rotations else Rotation.identity()
        props = [f'\t\t\tProperty: "Lcl Translation", "Lcl Translation", "A+",{_vec(data.offsets[j] * unit_cm)}',
                 f'\t\t\tProperty: "Lcl Rotation", "Lcl Rotation", "A+",{_vec(fbx_angles(P.inv())[0])}',
                 '\t\t\tProperty: "Lcl Scaling", "Lcl Scaling", "A+",1,1,1',
                 f'\t\t\tProperty: "RotationOrder", "enum", "",{order}']
        if j in pre_rotations:  # FBX pre-rotations are always XYZ (= extrinsic xyz)
            R = P.inv() * R
            props.append(f'\t\t\tProperty: "PreRotation", "Vector3D", "",{_vec(pre_rotations[j])}')
        xyz = fbx_angles(R)
        models.append(f'\tModel: "Model::{name}", "Limb" {{\n\t\tVersion: 232\n\t\tProperties60:  {{\n'
                      + "\n".join(props) + "\n\t\t}\n\t}")
        if parent >= 0:
            conns.append(f'\tConnect: "OO", "Model::{name}", "Model::{data.names[parent]}"')
        if j in drop:
            continue
        chan = []
        kinds = [("R", xyz)]
        if j == 0:
            pos = data.frames[:, [start + k for k, c in enumerate(chans) if c.endswith("position")]] * unit_cm
            kinds.insert(0, ("T", pos))
        for kind, vals in kinds:
            axes = []
            for k, a in enumerate("XYZ"):
                keys = ",".join(f"{f * dt},{vals[f, k]:.12f},L" for f in range(T))
                axes.append(f'\t\t\t\t\tChannel: "{a}" {{\n\t\t\t\t\t\tDefault: {vals[0, k]:.6f}\n'
                            f'\t\t\t\t\t\tKeyVer: 4005\n\t\t\t\t\t\tKeyCount: {T}\n'
                            f'\t\t\t\t\t\tKey: {keys}\n\t\t\t\t\t}}')
            chan.append(f'\t\t\t\tChannel: "{kind}" {{\n' + "\n".join(axes) + "\n\t\t\t\t}")
        takes.append(f'\t\tModel: "Model::{name}" {{\n\t\t\tVersion: 1.1\n\t\t\tChannel: "Transform" {{\n'
                     + "\n".join(chan) + "\n\t\t\t}\n\t\t}")
    return ("; FBX 6.1.0 project file\n; written by the lab's tests\n\n"
            "FBXHeaderExtension:  {\n\tFBXHeaderVersion: 1003\n"
            "\tFBXVersion: 6100\n}\n\nObjects:  {\n" + "\n".join(models) + "\n\tGlobalSettings:  {\n\t\tVersion: 1000\n"
            '\t\tProperties60:  {\n\t\t\tProperty: "UpAxis", "int", "",1\n'
            '\t\t\tProperty: "UnitScaleFactor", "double", "",1\n'
            "\t\t}\n\t}\n}\n\nConnections:  {\n" + "\n".join(conns) + "\n}\n\nTakes:  {\n\tCurrent: \"clip\"\n"
            f'\tTake: "clip" {{\n\t\tFileName: "clip.tak"\n\t\tLocalTime: 0,{(T - 1) * dt}\n' + "\n".join(takes)
            + "\n\t}\n}\n")


def _same(a, b, tol_m=1e-5, tol_rad=1e-5):
    assert len(a) == len(b)
    np.testing.assert_allclose(a.joint_positions(), b.joint_positions(), atol=tol_m)
    assert geodesic_angle(a.rot.double(), b.rot.double()).max() < tol_rad


@pytest.mark.parametrize("variant", ["plain", "orders", "pre_rotations"])
def test_fbx_written_from_bvh_loads_like_the_bvh(tmp_path, variant):
    J = len(read_bvh(CMU).names)
    kw = {}
    if variant == "orders":
        kw["orders"] = {j: j % 6 for j in range(J)}
    if variant == "pre_rotations":
        g = np.random.default_rng(0)
        kw["pre_rotations"] = {j: g.uniform(-60, 60, 3) for j in range(1, J, 2)}
        kw["orders"] = {j: (j * 5) % 6 for j in range(J)}
    path = tmp_path / "clip.fbx"
    path.write_text(bvh_to_fbx(CMU, **kw))
    skel = read_fbx(path)
    assert skel.fps == 24.0 and skel.up == "y" and skel.unit == 0.01 and len(skel.local) == 4
    ref = load_bvh(CMU, skip_first_frame=False)
    got = load_fbx(path, skip_first_frame=False)
    assert got.fps == 24.0
    _same(got, ref)


def test_unanimated_joints_keep_their_rest_pose(tmp_path):
    data = read_bvh(CMU)
    hand = data.names.index("LeftHand")
    path = tmp_path / "clip.fbx"
    path.write_text(bvh_to_fbx(CMU, drop=(hand,)))
    skel = read_fbx(path)
    np.testing.assert_allclose(skel.local[:, hand], np.broadcast_to(skel.rest[hand], skel.local[:, hand].shape),
                               atol=1e-12)


@pytest.mark.parametrize("case,match", [
    ("missing", "file not found"),
    ("binary", "binary FBX is not supported"),
    ("fbx7", "FBXVersion 7400 is not supported"),
    ("truncated", "never closed"),
    ("extra_brace", "closes nothing"),
    ("no_take", "no animation"),
    ("cubic", "interpolation 'U' is not supported"),
    ("nan", "NaN or inf"),
    ("no_skeleton", "no skeleton"),
    ("backwards", "key times do not increase"),
    ("not_utf8", "not a text FBX"),
])
def test_bad_fbx_raises_motion_format_error(tmp_path, case, match):
    text = bvh_to_fbx(CMU)
    path = tmp_path / f"{case}.fbx"
    if case == "binary":
        path.write_bytes(b"Kaydara FBX Binary  \x00\x1a\x00" + bytes(64))
    elif case == "not_utf8":
        path.write_bytes(b"; FBX 6.1.0 project file\n\xff\xfe")
    elif case != "missing":
        text = {
            "fbx7": lambda t: t.replace("FBXVersion: 6100", "FBXVersion: 7400"),
            "truncated": lambda t: t[: len(t) // 2],
            "extra_brace": lambda t: t + "}\n",
            "no_take": lambda t: t[: t.index("Takes:")],
            "cubic": lambda t: t.replace(",L,", ",U,", 1),
            "nan": lambda t: t.replace(",L,", ",L,", 1).replace("Key: 0,", "Key: 0,nan,L,1,", 1),
            "no_skeleton": lambda t: t.replace('"Limb"', '"Mesh"'),
            "backwards": lambda t: t.replace("Key: 0,", "Key: 99999999999999,", 1),
        }[case](text)
        path.write_text(text)
    with pytest.raises(MotionFormatError, match=match) as e:
        load_fbx(path)
    assert str(path) in str(e.value)


def test_the_root_position_and_frame_rate_come_from_the_keys(tmp_path):
    path = tmp_path / "clip.fbx"
    path.write_text(bvh_to_fbx(CMU, fps=30.0))
    assert read_fbx(path).fps == 30.0
    raw = load_fbx(path, skip_first_frame=False, scale_root=False, floor=None)
    ref = load_bvh(CMU, skip_first_frame=False, scale_root=False, floor=None)
    np.testing.assert_allclose(raw.trans, ref.trans, atol=1e-6)
    assert torch.isfinite(raw.rot).all()


def test_sparse_linear_and_constant_keys_are_sampled_between_keys(tmp_path):
    # keep every key of the root's X translation at frames 0 and 3 only: linear keys interpolate,
    # constant keys hold the earlier value (frame times are set by the other channels' keys)
    text = bvh_to_fbx(CMU)
    start = text.index('Channel: "T"')
    seg_start = text.index("Key: ", start)
    seg_end = text.index("\n", seg_start)
    keys = text[seg_start + 5:seg_end].split(",")
    rows = [keys[i:i + 3] for i in range(0, len(keys), 3)]
    x0, x3 = float(rows[0][1]), float(rows[3][1])
    for interp, want in (("L", [x0, x0 + (x3 - x0) / 3, x0 + 2 * (x3 - x0) / 3, x3]), ("C", [x0, x0, x0, x3])):
        extra = ",n" if interp == "C" else ""
        sparse = f"{rows[0][0]},{x0:.12f},{interp}{extra},{rows[3][0]},{x3:.12f},{interp}{extra}"
        path = tmp_path / f"{interp}.fbx"
        path.write_text(text[:seg_start + 5] + sparse + text[seg_end:])
        skel = read_fbx(path)
        got = skel.local[:, 0, 0, 3]  # the root's local X translation, cm
        np.testing.assert_allclose(got, want, atol=1e-9)
