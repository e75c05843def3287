"""``python -m lab``: help texts, a tiny train -> generate round trip through the files, resume, bad input."""

import subprocess
import sys

import numpy as np
import pytest
import torch
from PIL import Image

from lab.cli import main, output_paths
from lab.data import load_sample
from lab.io import load_amass, load_bvh
from lab.models import load_checkpoint

TINY_TRAIN = ["--config", "tiny", "--steps", "3", "--batch-size", "2", "--seq-len", "16", "--lambda-vp", "0",
              "--threads", "1", "--no-progress"]


@pytest.fixture(scope="module")
def ckpt(tmp_path_factory):
    torch.set_num_threads(1)
    path = tmp_path_factory.mktemp("cli") / "tiny.pt"
    assert main(["train", *TINY_TRAIN, "--out", str(path)]) == 0
    return path


@pytest.mark.parametrize("cmd", [[], ["train"], ["generate"]])
def test_help(cmd, capsys):
    assert main([*cmd, "--help"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: python -m lab")
    if cmd == []:
        assert all(c in out for c in ("train", "generate", "experiments", "ablations"))
    else:
        assert "examples:" in out and "--out" in out and "--seed" in out
    if cmd == ["generate"]:
        assert all(o in out for o in ("--seed-clip", "--minutes", "--frames", "--bvh", "--gif", "--checkpoint"))


def test_entry_point_subprocess():
    r = subprocess.run([sys.executable, "-m", "lab", "generate", "--help"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and "--seed-clip" in r.stdout


def test_delegates(capsys):
    assert main(["experiments", "--help"]) == 0
    assert "usage: python -m lab experiments" in capsys.readouterr().out
    assert main(["ablations", "--help"]) == 0
    assert "usage: python -m lab ablations" in capsys.readouterr().out


def test_train_writes_a_loadable_checkpoint(ckpt, capsys):
    model = load_checkpoint(ckpt)
    assert type(model).__name__ == "TwoStreamVRNN" and model.config.pose_hidden == 32  # the tiny preset
    info = model.checkpoint_info
    assert info["step"] == 3 and len(info["history"]["loss"]) == 3
    assert info["train_config"]["batch_size"] == 2 and info["train_config"]["seq_len"] == 16
    assert all(np.isfinite(info["history"]["loss"]))


def test_resume_continues_and_refuses_a_mismatch(ckpt, tmp_path, capsys):
    out = tmp_path / "more.pt"
    assert main(["train", "--resume", str(ckpt), "--steps", "5", "--no-progress", "--out", str(out)]) == 0
    info = load_checkpoint(out).checkpoint_info
    assert info["step"] == 5 and len(info["history"]["loss"]) == 5
    assert info["train_config"]["batch_size"] == 2  # taken from the checkpoint, not the defaults
    assert "step 5" in capsys.readouterr().out
    rc = main(["train", "--resume", str(ckpt), "--rnn", "lstm", "--steps", "5", "--out", str(tmp_path / "x.pt")])
    assert rc == 2 and "does not match" in capsys.readouterr().err


def test_resume_a_checkpoint_written_before_options_were_removed(ckpt, tmp_path, capsys):
    """The shipped checkpoint and older runs record options the lab has since removed: at the
    value the lab kept, `train --resume` continues; at any other, it stops with one line naming
    the file and the option."""
    from lab.models.validate import state_sha256
    from lab.models.vrnn import REMOVED_OPTIONS as MODEL_REMOVED
    from lab.train import REMOVED_OPTIONS as TRAIN_REMOVED

    ck = torch.load(ckpt, weights_only=True)
    ck["model_config"].update(MODEL_REMOVED)
    ck["train_config"].update(TRAIN_REMOVED)
    old = tmp_path / "old.pt"
    torch.save(ck, old)
    assert main(["train", "--resume", str(old), "--steps", "4", "--no-progress", "--out", str(tmp_path / "o.pt")]) == 0
    assert load_checkpoint(tmp_path / "o.pt").checkpoint_info["step"] == 4
    capsys.readouterr()
    ck["train_config"]["lambda_floor"] = 5.0
    ck["state_sha256"] = state_sha256(ck["state_dict"])
    torch.save(ck, old)
    assert main(["train", "--resume", str(old), "--steps", "4", "--out", str(tmp_path / "x.pt")]) == 2
    err = capsys.readouterr().err
    assert "old.pt" in err and "lambda_floor" in err and "removed" in err and "Traceback" not in err


def test_generate_writes_npz_bvh_gif_that_load_back(ckpt, tmp_path, capsys):
    out, bvh, gif = tmp_path / "g.npz", tmp_path / "g.bvh", tmp_path / "g.gif"
    args = ["generate", "--checkpoint", str(ckpt), "--seed-clip", "walk", "--seed-frame", "5", "--prefix-frames", "2",
            "--frames", "60", "--samples", "2", "--seed", "1", "--threads", "1", "--no-progress"]
    assert main([*args, "--out", str(out), "--bvh", str(bvh), "--gif", str(gif), "--gif-seconds", "0.5"]) == 0
    printed = capsys.readouterr().out
    npz, bvhs, gifs = output_paths(out, 2), output_paths(bvh, 2), output_paths(gif, 2)
    assert [p.name for p in npz] == ["g_sample0.npz", "g_sample1.npz"]
    walk = load_sample("walk").resample(30.0)
    motions = [load_amass(p) for p in npz]
    for m, b, g in zip(motions, bvhs, gifs):
        assert f"wrote {b}" in printed and f"wrote {g}" in printed
        assert len(m) == 62 and m.fps == 30.0 and torch.isfinite(m.rot).all()
        # the two seed frames come first, unchanged, in the clip's world frame
        assert torch.allclose(m.trans[:2], walk.trans[5:7], atol=1e-5)
        assert torch.allclose(m.rot[:2], walk.rot[5:7], atol=1e-5)
        back = load_bvh(b)
        assert len(back) == 62 and torch.allclose(back.trans, m.trans, atol=1e-4)
        assert torch.allclose(back.rot, m.rot, atol=1e-4)
        with Image.open(g) as im:  # 2 seed + 15 generated frames, every 2nd drawn at 15 fps
            assert im.n_frames == 9
    assert not torch.allclose(motions[0].trans[2:], motions[1].trans[2:])  # two different samples
    # same seed -> the same motion
    again = tmp_path / "again.npz"
    assert main([*args, "--out", str(again)]) == 0
    assert torch.equal(load_amass(output_paths(again, 2)[1]).rot, motions[1].rot)
    assert "loop, with gravity)" in printed  # says how it generated
    raw = tmp_path / "raw.npz"
    assert main([*args, "--out", str(raw), "--no-gravity"]) == 0 and "loop, no gravity)" in capsys.readouterr().out


def test_generate_minutes_single_sample(ckpt, tmp_path):
    out = tmp_path / "one.npz"
    assert main(["generate", "--checkpoint", str(ckpt), "--minutes", "0.05", "--no-progress", "--out", str(out)]) == 0
    assert len(load_amass(out)) == 1 + 90  # 0.05 min at 30 fps after the one seed frame


@pytest.mark.parametrize("extra, message", [
    (["--seed-clip", "moonwalk"], "unknown seed clip 'moonwalk'; available: walk, run"),
    (["--seed-frame", "100000"], "--seed-frame 100000 out of range"),
    (["--seed-frame", "-1"], "argument --seed-frame: '-1' must be >= 0"),
    (["--prefix-frames", "100000"], "needs frames"),
    (["--checkpoint", "/nonexistent/model.pt"], "/nonexistent/model.pt not found"),
    (["--seed-clip", "/nonexistent/clip.bvh"], "seed clip file /nonexistent/clip.bvh not found"),
    (["--out", "motion.txt"], "must end in .npz"),
])
def test_generate_bad_input(ckpt, tmp_path, capsys, extra, message):
    args = ["generate", "--checkpoint", str(ckpt), "--frames", "5", "--no-progress", "--out", str(tmp_path / "m.npz")]
    assert main(args + extra) == 2
    err = capsys.readouterr().err
    assert message in err and err.startswith("python -m lab generate: error:") and err.count("\n") == 1
    assert not (tmp_path / "m.npz").exists()


def test_bad_input_exits_2_without_traceback(tmp_path):
    r = subprocess.run([sys.executable, "-m", "lab", "generate", "--checkpoint", str(tmp_path / "missing.pt"),
                        "--frames", "5", "--out", str(tmp_path / "m.npz")], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "Traceback" not in r.stderr and "missing.pt not found" in r.stderr
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    r = subprocess.run([sys.executable, "-m", "lab", "train", "--resume", str(bad), "--out", str(tmp_path / "o.pt")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "Traceback" not in r.stderr and str(bad) in r.stderr


def test_train_bad_options(capsys, tmp_path):
    assert main(["train", "--alpha", "1.5", "--out", str(tmp_path / "m.pt")]) == 2
    assert "argument --alpha: '1.5' must be in [0, 1)" in capsys.readouterr().err
    assert main(["train", "--steps", "0", "--lambda-vp", "0", "--out", str(tmp_path / "m.pt")]) == 2
    assert "argument --steps: '0' must be in [1, 1e+08]" in capsys.readouterr().err
    assert main(["train", "--rnn", "transformer", "--out", str(tmp_path / "m.pt")]) == 2  # argparse choices
    assert "invalid choice" in capsys.readouterr().err


def test_shipped_preset_is_the_pretrained_recipe():
    import dataclasses

    from lab.cli import _model_and_train_configs, build_parser
    from lab.pretrained import train_shipped

    args = build_parser().parse_args(["train", "--config", "shipped", "--steps", "7", "--out", "x.pt"])
    mcfg, tcfg = _model_and_train_configs(args)
    assert mcfg == train_shipped.MODEL_CONFIG
    assert tcfg == dataclasses.replace(train_shipped.TRAIN_CONFIG, steps=7)  # explicit options still win
    args = build_parser().parse_args(["train", "--config", "shipped", "--no-floor-height", "--out", "x.pt"])
    mcfg, tcfg = _model_and_train_configs(args)
    assert mcfg == dataclasses.replace(train_shipped.MODEL_CONFIG, floor_height=False)  # a model setting now
    assert tcfg == train_shipped.TRAIN_CONFIG


@pytest.mark.parametrize("argv, message", [
    (["train", "--fps", "0"], "argument --fps: '0' must be in (0, 1000]"),
    (["train", "--fps", "1e6"], "argument --fps: '1e6' must be in (0, 1000]"),
    (["train", "--lambda-kl", "-5"], "argument --lambda-kl: '-5' must be >= 0"),
    (["train", "--lambda-vp", "inf"], "argument --lambda-vp: 'inf' is not a finite number"),
    (["train", "--lr", "nan"], "argument --lr: 'nan' is not a finite number"),
    (["train", "--seq-len", "1"], "argument --seq-len: '1' must be >= 2"),
    (["train", "--batch-size", "2.5"], "argument --batch-size: '2.5' is not an integer"),
    (["train", "--threads", "0"], "argument --threads: '0' must be >= 1"),
    (["generate", "--minutes", "nan"], "argument --minutes: 'nan' is not a finite number"),
    (["generate", "--minutes", "-1"], "argument --minutes: '-1' must be > 0"),
    (["generate", "--frames", "0"], "argument --frames: '0' must be in [1, 2e+06]"),
    (["generate", "--frames", "10.5"], "argument --frames: '10.5' is not an integer"),
    (["generate", "--frames", "5", "--samples", "0"], "argument --samples: '0' must be in [1, 1000]"),
    (["generate", "--frames", "5", "--gif-fps", "0"], "argument --gif-fps: '0' must be in (0, 1000]"),
    (["generate", "--frames", "5", "--gif-seconds=-inf"], "argument --gif-seconds: '-inf' is not a finite number"),
    (["ablations", "--alphas", "0.5", "1.5"], "argument --alphas: '1.5' must be in [0, 1)"),
    (["ablations", "--lambdas", "-5"], "argument --lambdas: '-5' must be > 0"),
    (["experiments", "--long-s", "0"], "argument --long-s: '0' must be > 0"),
])
def test_numeric_options_are_checked_by_argparse(argv, message, tmp_path, capsys):
    needs_out = argv[0] in ("train", "generate")
    out = ["--out", str(tmp_path / ("m.pt" if argv[0] == "train" else "m.npz"))] if needs_out else []
    assert main(argv + out) == 2
    err = capsys.readouterr().err
    assert message in err
    if argv[0] in ("train", "generate"):
        assert err.count("\n") == 1 and "Traceback" not in err


def test_huge_minutes_are_refused_before_any_work(ckpt, tmp_path, capsys):
    assert main(["generate", "--checkpoint", str(ckpt), "--minutes", "1e9", "--out", str(tmp_path / "m.npz")]) == 2
    assert "more than this command generates at once" in capsys.readouterr().err
