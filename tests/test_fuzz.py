"""A hostile tester's cases, kept so they stay fixed: numbers that are out of range, not ASCII,
beyond float32 or absurdly large give one clear error naming the file (never an OOM kill, a
RecursionError or silently infinite values); rollout refuses NaN seeds and non-integer counts."""

import re

import numpy as np
import pytest
import torch

from lab.data import load_sample
from lab.generate import rollout
from lab.io import MotionFormatError, load_amass, load_bvh, save_amass, save_bvh
from lab.io.bvh import read_bvh
from lab.models import TwoStreamVRNN, VRNNConfig

TINY = dict(trans_embed=8, pose_embed=16, trans_hidden=16, pose_hidden=32, trans_latent=4, pose_latent=8)


@pytest.fixture(scope="module")
def bvh_text(tmp_path_factory):
    """A 3-frame lab BVH file's text."""
    return save_bvh(load_sample("walk")[:3], tmp_path_factory.mktemp("fuzz") / "w.bvh").read_text()


def _nested(depth: int) -> str:
    """A chain of ``depth`` joints, one inside the other, and a frame for it."""
    opening = "".join(f"JOINT j{k}\n{{\nOFFSET 0 1 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n" for k in range(depth))
    head = ("HIERARCHY\nROOT r\n{\nOFFSET 0 0 0\n"
            "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n")
    values = " ".join(["0"] * (6 + 3 * depth))
    return head + opening + "}\n" * (depth + 1) + f"MOTION\nFrames: 1\nFrame Time: 0.033333\n{values}\n"


BVH_CASES = {
    # name: (edit of the text, expected message)
    "frame time 1e6": (lambda t: re.sub(r"Frame Time: \S+", "Frame Time: 1e6", t), "fps; expected 1-1000 fps"),
    "frame time 1e-9": (lambda t: re.sub(r"Frame Time: \S+", "Frame Time: 1e-9", t), "fps; expected 1-1000 fps"),
    "superscript frame count": (lambda t: t.replace("Frames: 3", "Frames: ²"), "frame count '²' is not a whole number"),
    "arabic-indic frame count": (lambda t: t.replace("Frames: 3", "Frames: ٣"), "is not a whole number"),
    "absurd frame count": (lambda t: t.replace("Frames: 3", "Frames: 999999999"), "more than 2000000 frames"),
    "frame count of 5000 digits": (lambda t: t.replace("Frames: 3", "Frames: " + "9" * 5000), "at most 9 digits"),
    "superscript channel count": (lambda t: t.replace("CHANNELS 3", "CHANNELS ³", 1), "is not an integer 0..6"),
    "value beyond float32": (lambda t: t.rstrip("\n").rsplit(" ", 1)[0] + " 1e39\n",
                             "'1e39' (column 69) is NaN or inf"),
    "offset beyond float32": (lambda t: t.replace("OFFSET 0.000000 0.000000 0.000000", "OFFSET 0 4e38 0", 1),
                              "OFFSET: '4e38' is not finite in float32"),
    "deep nesting": (lambda t: _nested(300), "nested 201 levels deep"),
    "deeper than the recursion limit": (lambda t: _nested(5000), "nested 201 levels deep"),
}


@pytest.mark.parametrize("case", list(BVH_CASES))
def test_hostile_bvh_is_a_motion_format_error(bvh_text, tmp_path, case):
    edit, message = BVH_CASES[case]
    path = tmp_path / "hostile.bvh"
    path.write_text(edit(bvh_text), encoding="utf-8")
    with pytest.raises(MotionFormatError) as e:
        load_bvh(path)
    assert message in str(e.value) and str(path) in str(e.value)


def test_long_but_legal_bvh_header_still_loads(bvh_text, tmp_path):
    path = tmp_path / "ok.bvh"
    path.write_text(re.sub(r"Frame Time: \S+", "Frame Time: 0.008333333", bvh_text))  # 120 fps
    assert read_bvh(path).fps == 120.0
    path.write_text(_nested(150))
    assert len(read_bvh(path).names) == 151


@pytest.mark.parametrize("key, value, message", [
    ("trans", 1e39, "key 'trans' contains NaN or inf in float32"),
    ("poses", -1e300, "key 'poses' contains NaN or inf in float32"),
    ("mocap_framerate", 1e6, "must be one frame rate in (0, 1000] fps"),
])
def test_amass_values_checked_in_float32(tmp_path, key, value, message):
    path = save_amass(load_sample("walk")[:3], tmp_path / "m.npz")
    data = dict(np.load(path))
    data[key] = data[key].copy()
    data[key].flat[0] = value
    if key == "mocap_framerate":
        data.pop("mocap_frame_rate")
    np.savez(path, **data)
    with pytest.raises(MotionFormatError, match=re.escape(message)) as e:
        load_amass(path)
    assert str(path) in str(e.value)


@pytest.fixture(scope="module")
def model():
    torch.manual_seed(0)
    return TwoStreamVRNN(VRNNConfig(**TINY)).eval()


def test_rollout_refuses_a_nan_seed(model):
    seed = load_sample("walk")[:2]
    seed.trans = seed.trans.clone()
    seed.trans[1, 0] = float("nan")
    with pytest.raises(ValueError, match="seed motion 'walk' contains NaN or inf"):
        rollout(model, seed, 5, seed=0)


@pytest.mark.parametrize("kwargs, message", [
    (dict(n_frames=10.5), "n_frames must be an integer >= 1, got 10.5"),
    (dict(n_frames=0), "n_frames must be an integer >= 1, got 0"),
    (dict(n_frames=True), "n_frames must be an integer >= 1, got True"),
    (dict(n_frames=5, n_samples=0), "n_samples must be an integer >= 1, got 0"),
    (dict(n_frames=5, n_samples=2.0), "n_samples must be an integer >= 1, got 2.0"),
    (dict(n_frames=5, seed=-1), "seed must be an integer >= 0, got -1"),
])
def test_rollout_counts_are_integers(model, kwargs, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        rollout(model, load_sample("walk")[:1], **kwargs)
    assert len(rollout(model, load_sample("walk")[:1], np.int64(3), seed=np.int64(1))[0]) == 4  # numpy ints are fine
