"""lab.data: the shipped samples, their manifest and the fixed train/test split."""

import hashlib
import pathlib
import shutil
import zipfile

import numpy as np
import pytest
import torch

import lab.data
from lab.data.build_samples import build, extract_from_wheel
from lab.io import load_amass

ROOT = pathlib.Path(__file__).resolve().parents[1]
ALL = ["walk", "run", "jump", "kick", "punch", "spin", "spinkick", "backflip", "cartwheel", "crawl",
       "dance_a", "dance_b", "getup_facedown", "getup_faceup", "roll"]


def test_list_samples_and_files():
    assert sorted(lab.data.list_samples()) == sorted(ALL)
    assert lab.data.SAMPLES_DIR == ROOT / "data_samples"
    for name in ALL:
        assert (lab.data.SAMPLES_DIR / f"{name}.npz").is_file()
        assert (lab.data.SAMPLES_DIR / "raw" / f"humanoid3d_{name}.txt").is_file()


def test_split_is_fixed_disjoint_and_complete():
    assert tuple(lab.data.TEST) == ("run", "dance_b", "spinkick")
    assert not set(lab.data.TRAIN) & set(lab.data.TEST)
    assert sorted(lab.data.TRAIN + lab.data.TEST) == sorted(ALL)
    man = lab.data.manifest()
    assert man["train"] == list(lab.data.TRAIN) and man["test"] == list(lab.data.TEST)
    assert {c["name"]: c["split"] for c in man["clips"]} == {n: "test" if n in lab.data.TEST else "train" for n in ALL}


def test_manifest_sha256_fps_and_frames_match_the_files():
    man = lab.data.manifest()
    assert [c["name"] for c in man["clips"]] == lab.data.list_samples()
    for c in man["clips"]:
        raw = lab.data.SAMPLES_DIR / c["raw_file"]
        assert hashlib.sha256(raw.read_bytes()).hexdigest() == c["sha256"], c["name"]
        assert c["source_file"] == f"pybullet_data/data/motions/humanoid3d_{c['name']}.txt"
        m = load_amass(lab.data.SAMPLES_DIR / c["file"])
        assert (len(m), m.fps) == (c["frames"], c["fps"]), c["name"]
        assert c["fps"] in (16.0, 24.0, 30.0, 60.0) and c["label"]
    urdf = lab.data.SAMPLES_DIR / man["character"]["raw_file"]
    assert hashlib.sha256(urdf.read_bytes()).hexdigest() == man["character"]["sha256"]


def test_notice_carries_the_licences_and_the_cmu_acknowledgment():
    text = (lab.data.SAMPLES_DIR / "NOTICE").read_text()
    for phrase in ("zlib", "This software is provided 'as-is'", "MIT License",
                   "Permission is hereby granted, free of charge", "mocap.cs.cmu.edu", "NSF EIA-0196217"):
        assert phrase in text


def test_samples_stay_small():
    # the DeepMimic samples; the CMU corpus in data_samples/cmu/ has its own budget (test_corpus)
    files = [p for p in lab.data.SAMPLES_DIR.rglob("*") if p.is_file() and lab.data.CORPUS_DIR not in p.parents]
    total = sum(p.stat().st_size for p in files)
    assert total < 5e6, f"data_samples/ (without cmu/) is {total / 1e6:.1f} MB"


def test_load_sample():
    m = lab.data.load_sample("walk")
    assert m.name == "walk" and m.fps == 30.0 and len(m) == 39 and m.rot.dtype == torch.float32
    assert float(m.trans[-1, 0] - m.trans[0, 0]) > 1.0  # walks about 1.2 m along +x in 1.27 s
    with pytest.raises(KeyError, match="no sample named 'walking'; available: walk, run"):
        lab.data.load_sample("walking")


def test_load_split_resamples_by_time():
    native = {n: lab.data.load_sample(n) for n in lab.data.TEST}
    test = lab.data.load_split("test", fps=30.0)
    assert [m.name for m in test] == list(lab.data.TEST)
    for m in test:
        src = native[m.name]
        assert m.fps == 30.0 and len(m) == int(src.duration * 30 + 1e-6) + 1
        assert abs(m.duration - src.duration) < 1 / 30
    spinkick = next(m for m in test if m.name == "spinkick")  # 60 fps -> 30: every second frame
    assert torch.allclose(spinkick.rot, native["spinkick"].rot[::2], atol=1e-5)
    assert torch.allclose(spinkick.trans, native["spinkick"].trans[::2], atol=1e-6)
    backflip = next(m for m in lab.data.load_split("train", fps=32.0) if m.name == "backflip")
    assert torch.allclose(backflip.rot[::2], lab.data.load_sample("backflip").rot, atol=1e-5)  # 16 -> 32 fps
    assert [m.fps for m in lab.data.load_split("train", fps=None)][:3] == [30.0, 60.0, 30.0]
    with pytest.raises(ValueError, match="'train' or 'test'"):
        lab.data.load_split("validation")


def test_rebuild_from_raw_reproduces_the_shipped_npz(tmp_path):
    shutil.copytree(lab.data.SAMPLES_DIR / "raw", tmp_path / "raw")
    shutil.copy(lab.data.SAMPLES_DIR / "manifest.json", tmp_path / "manifest.json")
    man = build(tmp_path)
    assert man == lab.data.manifest()
    for name in ALL:
        with np.load(tmp_path / f"{name}.npz", allow_pickle=False) as new, \
             np.load(lab.data.SAMPLES_DIR / f"{name}.npz", allow_pickle=False) as old:
            assert sorted(new.files) == sorted(old.files)
            for k in ("poses", "trans", "mocap_framerate"):
                np.testing.assert_allclose(new[k], old[k], atol=1e-6, err_msg=f"{name}:{k}")


def _fake_wheel(path, tamper=None):
    """A zip laid out like the pybullet wheel, from the committed raw clips."""
    raw = lab.data.SAMPLES_DIR / "raw"
    with zipfile.ZipFile(path, "w") as z:
        for f in raw.glob("humanoid3d_*.txt"):
            data = f.read_bytes()
            z.writestr(f"pybullet_data/data/motions/{f.name}", data + b" " if f.name == tamper else data)
        z.write(raw / "humanoid.urdf", "pybullet_data/humanoid/humanoid.urdf")
    return path


def test_from_wheel_checks_sha256_against_the_manifest(tmp_path):
    man = lab.data.manifest()
    expected = {c["raw_file"].split("/")[-1]: c["sha256"] for c in man["clips"]}
    extract_from_wheel(_fake_wheel(tmp_path / "ok.whl"), tmp_path / "raw", expected)
    assert (tmp_path / "raw" / "humanoid3d_walk.txt").read_bytes() == (
        lab.data.SAMPLES_DIR / "raw" / "humanoid3d_walk.txt").read_bytes()
    bad = _fake_wheel(tmp_path / "bad.whl", tamper="humanoid3d_kick.txt")
    with pytest.raises(ValueError, match="humanoid3d_kick.txt differs from data_samples/manifest.json"):
        extract_from_wheel(bad, tmp_path / "raw2", expected)
    assert not (tmp_path / "raw2").exists()  # nothing written on a mismatch
