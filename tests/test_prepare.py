"""``lab.data.prepare``: an AMASS-layout tree (with broken files) -> memory-mapped features + index,
split by subject, resumable, and training on it equal to training on the same clips in memory."""

import json
import os

import numpy as np
import pytest
import torch

from lab.cli import main
from lab.data import list_samples, load_sample
from lab.data.prepare import PreparedClips, find_motion_files, prepare_dataset, read_index, subject_split
from lab.io import load_amass, save_amass, save_bvh
from lab.models import TwoStreamVRNN, VRNNConfig
from lab.train import TrainConfig, prepare_clips, train

TINY = dict(trans_embed=8, pose_embed=16, trans_hidden=16, pose_hidden=32, trans_latent=4, pose_latent=8)
BAD = {"Lab/s1/broken_poses.npz": "not an .npz archive", "Lab/s2/nokey_poses.npz": "missing key 'poses'"}


def write_tree(root, names=None):
    """The shipped samples as an AMASS tree: CMU/16 (a lab test subject), CMU/01, Lab/s0..s3;
    plus two broken files and a shape.npz (not a motion)."""
    names = list_samples() if names is None else names
    for i, n in enumerate(names):
        sub = ("CMU", "16" if i == 0 else "01") if i < 3 else ("Lab", f"s{i % 4}")
        d = root.joinpath(*sub)
        d.mkdir(parents=True, exist_ok=True)
        save_amass(load_sample(n), d / f"{n}_poses.npz")
    for rel in [*BAD, "Lab/s0/shape.npz"]:
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
    (root / "Lab/s1/broken_poses.npz").write_bytes(b"PK\x03\x04 truncated")
    np.savez(root / "Lab/s2/nokey_poses.npz", trans=np.zeros((4, 3)))
    np.savez(root / "Lab/s0/shape.npz", betas=np.zeros(16))
    return root


@pytest.fixture(scope="module")
def prepared(tmp_path_factory):
    torch.set_num_threads(1)
    base = tmp_path_factory.mktemp("prep")
    src, out = write_tree(base / "amass"), base / "out"
    result = prepare_dataset(src, out, workers=2, progress=False, log=lambda line: None)  # spawned workers
    return src, out, result


def test_prepare_keeps_every_good_clip_and_names_each_bad_file(prepared):
    src, out, r = prepared
    files = find_motion_files(src)
    assert len(files) == len(list_samples()) + len(BAD)  # shape.npz is not a motion
    assert r.converted == len(files) and r.reused == 0
    assert {s for s, _ in r.failed} == set(BAD)
    for s, reason in r.failed:
        assert BAD[s] in reason and "\n" not in reason
    idx = r.index
    assert idx == read_index(out) and {f["source"] for f in idx["failed"]} == set(BAD)
    assert len(idx["clips"]) == 2 * len(list_samples())  # each clip and its mirror
    starts = [c["start"] for c in idx["clips"]]
    assert starts == list(np.cumsum([0] + [c["frames"] for c in idx["clips"]])[:-1])
    assert idx["frames"] == sum(c["frames"] for c in idx["clips"])
    feats = np.load(out / idx["features"], mmap_mode="r", allow_pickle=False)
    assert feats.shape == (idx["frames"], 135) and feats.dtype == np.float32
    assert sorted(p.name for p in out.glob("features-*.npy")) == [idx["features"]]


def test_features_are_what_prepare_clips_makes(prepared):
    src, out, r = prepared
    good = [f for f in find_motion_files(src) if f.source not in BAD]
    for fh in (False, True):
        ref = prepare_clips([load_amass(f.path) for f in good], 30.0, mirror=True, floor_height=fh)
        clips = PreparedClips(out, split=None, floor_height=fh)
        assert clips.lengths == [len(c) for c in ref]
        assert all(torch.equal(clips[i], c) for i, c in enumerate(ref))  # bit for bit
        assert torch.equal(clips.window(3, 5, 7), ref[3][5:12])


def test_split_is_by_subject(prepared):
    _, out, r = prepared
    by_subject = {}
    for c in r.index["clips"]:
        by_subject.setdefault((c["subset"], c["subject"]), set()).add(c["split"])
    assert all(len(s) == 1 for s in by_subject.values())  # a subject is in one split only
    assert by_subject[("CMU", "16")] == {"test"} and by_subject[("CMU", "01")] == {"train"}  # the corpus split
    assert "CMU/16" in r.index["splits"]["test"]
    train = PreparedClips(out, "train")
    assert len(train) == sum(c["split"] == "train" for c in r.index["clips"])
    assert {"16"} == {c["subject"] for c in PreparedClips(out, "test").entries if c["subset"] == "CMU"}


def test_subject_split_rule():
    assert subject_split("CMU", "90", cmu=True) == "test" and subject_split("CMU", "15", cmu=True) == "val"
    assert subject_split("CMU", "1", cmu=True) == "train"
    assert subject_split("KIT", "3", test_fraction=0, val_fraction=0) == "train"
    assert subject_split("KIT", "3", test_fraction=1) == "test"
    splits = [subject_split("KIT", str(i), 0.2, 0.2) for i in range(400)]
    assert 40 < splits.count("test") < 120 and 40 < splits.count("val") < 120  # ~80 each
    assert splits == [subject_split("KIT", str(i), 0.2, 0.2) for i in range(400)]  # stable


def test_rerun_resumes_and_stays_consistent(tmp_path):
    src = write_tree(tmp_path / "src", names=["walk", "jump", "kick", "punch"])
    out = tmp_path / "out"
    first = prepare_dataset(src, out, workers=1, progress=False, log=lambda line: None)
    again = prepare_dataset(src, out, workers=1, progress=False, log=lambda line: None)
    assert again.converted == 0 and again.reused == first.converted and again.index == first.index
    # an interruption after some shards: the index and one shard are gone, a temporary file is left
    shards = sorted((out / "shards").glob("*.npz"))
    shards[1].unlink()
    (out / "index.json").unlink()
    (out / "shards" / ".x.npz.tmp.npz").write_bytes(b"half")
    resumed = prepare_dataset(src, out, workers=1, progress=False, log=lambda line: None)
    assert resumed.converted == 1 and resumed.index == first.index
    # a new file and a changed one are converted; the old feature file goes
    save_amass(load_sample("roll"), src / "Lab" / "s3" / "roll_poses.npz")
    changed = src / "CMU" / "16" / "walk_poses.npz"
    os.utime(changed, ns=(changed.stat().st_atime_ns, changed.stat().st_mtime_ns + 10**9))
    grown = prepare_dataset(src, out, workers=1, progress=False, log=lambda line: None)
    assert grown.converted == 2 and len(grown.index["clips"]) == len(first.index["clips"]) + 2
    assert [p.name for p in out.glob("features-*.npy")] == [grown.index["features"]] != [first.index["features"]]


def test_bvh_folder_with_cmu_names(tmp_path):
    src = tmp_path / "cmu_bvh"
    src.mkdir()
    save_bvh(load_sample("walk"), src / "16_01.bvh")
    save_bvh(load_sample("jump"), src / "07_02.bvh")
    r = prepare_dataset(src, tmp_path / "out", workers=1, progress=False)
    assert {(c["clip"], c["subject"], c["split"]) for c in r.index["clips"]} == {("16_01", "16", "test"),
                                                                                 ("07_02", "7", "train")}


def test_training_on_prepared_data_equals_training_in_memory(prepared):
    src, out, _ = prepared
    good = [f for f in find_motion_files(src) if f.source not in BAD]
    cfg = TrainConfig(steps=3, batch_size=4, seq_len=16, lambda_vp=0.0, seed=2, own_rollout=0.5)
    mcfg = VRNNConfig(**TINY, posterior_sees_next=True, decoder_sees_frame=True, prior_process="fitted",
                      floor_height=True)
    results = []
    for clips in ([load_amass(f.path) for f in good], PreparedClips(out, None, floor_height=True)):
        torch.manual_seed(0)
        model = TwoStreamVRNN(mcfg)
        results.append((train(model, clips, cfg, progress=False).history, model.state_dict()))
    (h1, s1), (h2, s2) = results
    assert h1 == h2 and all(torch.equal(s1[k], s2[k]) for k in s1)


def test_prepared_clips_refuse_what_does_not_fit(prepared, tmp_path):
    _, out, _ = prepared
    with pytest.raises(FileNotFoundError, match="index.json"):
        PreparedClips(tmp_path)
    clips = PreparedClips(out, "train")
    with pytest.raises(IndexError, match="outside clip"):
        clips.window(0, clips.lengths[0] - 2, 5)
    with pytest.raises(ValueError, match="fps"):
        train(TwoStreamVRNN(VRNNConfig(**TINY)), clips, TrainConfig(steps=1, fps=60.0, lambda_vp=0), progress=False)
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "index.json").write_text(json.dumps({"format": "something else"}))
    with pytest.raises(ValueError, match="not a prepared-data index"):
        PreparedClips(bad)


def test_cli_prepare(prepared, tmp_path, capsys):
    src, _, _ = prepared
    assert main(["prepare", str(src), "--out", str(tmp_path / "p"), "--workers", "1", "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert all(f"skipped {s}: " in out for s in BAD) and "wrote " in out
    assert f"{len(list_samples())} of {len(list_samples()) + len(BAD)} files kept" in out
    assert main(["prepare", str(tmp_path / "nothing"), "--out", str(tmp_path / "q")]) == 2
    err = capsys.readouterr().err
    assert "not a folder" in err and "Traceback" not in err


def test_no_mirror_folder_trains_only_without_mirrors(tmp_path, capsys):
    src = tmp_path / "src"
    src.mkdir()
    save_amass(load_sample("walk"), src / "walk_poses.npz")
    r = prepare_dataset(src, tmp_path / "out", mirror=False, workers=1, val_fraction=0, test_fraction=0, progress=False)
    assert [c["variant"] for c in r.index["clips"]] == [0]
    with pytest.raises(ValueError, match="prepared without mirror images"):
        PreparedClips(tmp_path / "out", None)
    assert len(PreparedClips(tmp_path / "out", None, mirror=False)) == 1
    args = ["train", "--data", str(tmp_path / "out"), "--config", "tiny", "--steps", "1", "--batch-size", "2",
            "--seq-len", "16", "--lambda-vp", "0", "--no-progress", "--out", str(tmp_path / "m.pt")]
    assert main(args) == 2 and "train --no-mirror" in capsys.readouterr().err
    assert main([*args, "--no-mirror"]) == 0
