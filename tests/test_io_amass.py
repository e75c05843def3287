"""AMASS .npz round trip, both frame-rate keys, SMPL-X width, and bad input."""

import numpy as np
import pytest
import torch

from lab.geometry.rotations import axis_angle_to_matrix
from lab.geometry.skeleton import SMPL22
from lab.io import MotionFormatError, load_amass, save_amass
from lab.motion import Motion


def _motion():
    g = torch.Generator().manual_seed(0)
    trans = torch.randn(12, 3, generator=g)
    return Motion(trans, axis_angle_to_matrix(0.5 * torch.randn(12, 22, 3, generator=g)), 60.0, name="m")


def _write(path, **arrays):
    np.savez(path, **arrays)
    return path


def _good(T=5, width=156, fps_key="mocap_framerate"):
    return {"poses": np.zeros((T, width)), "trans": np.zeros((T, 3)), "betas": np.zeros(16),
            "gender": np.array("female"), fps_key: np.array(120.0)}


def test_round_trip(tmp_path):
    m = _motion()
    p = save_amass(m, tmp_path / "clip.npz")
    back = load_amass(p)
    assert back.fps == 60.0 and back.name == "clip"
    np.testing.assert_allclose(back.rot, m.rot, atol=1e-5)
    np.testing.assert_allclose(back.trans, m.trans, atol=1e-6)
    raw = np.load(p, allow_pickle=False)
    assert raw["poses"].shape == (12, 156)
    # AMASS trans is the model origin: pelvis minus the rest offset
    np.testing.assert_allclose(raw["trans"], (m.trans - SMPL22.root_offset).numpy(), atol=1e-6)


@pytest.mark.parametrize("width", [156, 165])
@pytest.mark.parametrize("fps_key", ["mocap_framerate", "mocap_frame_rate"])
def test_widths_and_frame_rate_keys(tmp_path, width, fps_key):
    m = load_amass(_write(tmp_path / "a.npz", **_good(width=width, fps_key=fps_key)))
    assert m.fps == 120.0 and len(m) == 5
    np.testing.assert_allclose(m.trans[0], SMPL22.root_offset)


def test_missing_file(tmp_path):
    with pytest.raises(MotionFormatError, match="nope.npz: file not found"):
        load_amass(tmp_path / "nope.npz")


def test_not_an_npz_and_truncated(tmp_path):
    (tmp_path / "text.npz").write_text("hello")
    with pytest.raises(MotionFormatError, match="text.npz: not an .npz"):
        load_amass(tmp_path / "text.npz")
    good = _write(tmp_path / "good.npz", **_good())
    data = good.read_bytes()
    (tmp_path / "cut.npz").write_bytes(data[: len(data) // 2])
    with pytest.raises(MotionFormatError, match="cut.npz"):
        load_amass(tmp_path / "cut.npz")


@pytest.mark.parametrize("drop", ["poses", "trans"])
def test_missing_keys(tmp_path, drop):
    d = _good()
    del d[drop]
    with pytest.raises(MotionFormatError, match=f"missing key '{drop}'"):
        load_amass(_write(tmp_path / "k.npz", **d))


def test_missing_frame_rate(tmp_path):
    d = _good()
    del d["mocap_framerate"]
    with pytest.raises(MotionFormatError, match="missing frame rate"):
        load_amass(_write(tmp_path / "f.npz", **d))


def test_wrong_shapes(tmp_path):
    d = _good()
    d["poses"] = np.zeros((5, 7))
    with pytest.raises(MotionFormatError, match=r"'poses' has shape \(5, 7\)"):
        load_amass(_write(tmp_path / "s.npz", **d))
    d = _good()
    d["trans"] = np.zeros((4, 3))
    with pytest.raises(MotionFormatError, match="'trans' has shape"):
        load_amass(_write(tmp_path / "t.npz", **d))


def test_nan_and_inf(tmp_path):
    d = _good()
    d["poses"][2, 4] = np.nan
    with pytest.raises(MotionFormatError, match="NaN or inf"):
        load_amass(_write(tmp_path / "n.npz", **d))
    d = _good()
    d["trans"][1, 0] = np.inf
    with pytest.raises(MotionFormatError, match="'trans' contains NaN or inf"):
        load_amass(_write(tmp_path / "i.npz", **d))


def test_object_array_needs_pickle_is_refused(tmp_path):
    d = _good()
    d["poses"] = np.array([np.zeros(156)] * 5, dtype=object)
    with pytest.raises(MotionFormatError, match="pickle"):
        load_amass(_write(tmp_path / "o.npz", **d))
