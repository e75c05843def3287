"""A hostile tester's cases, kept so they stay fixed: numbers that are out of range, not ASCII,
beyond float32 or absurdly large give one clear error naming the file (never an OOM kill, a
RecursionError or silently infinite values); rollout refuses NaN seeds and non-integer counts.

Issue 45's cases follow, each test named after the case: a killed or interrupted command leaves no
temporary file and ends with one line; `generate` and `train` refuse what exceeds the machine's
memory, with an estimate checked against measured runs; every bad input of the command line is an
``error:`` line, of a loader a MotionFormatError / StudyFormatError naming the file; the writers
refuse what their loaders would; the widgets behave under a double click and a typed seed."""

import errno
import json
import math
import os
import re
import signal
import subprocess
import sys
import time
import warnings
import zipfile
from dataclasses import asdict, replace
from pathlib import Path

import nbformat
import numpy as np
import pytest
import torch

import lab.cli
from lab.cli import main
from lab.data import load_sample
from lab.eval import study as S
from lab.generate import rollout
from lab.io import MotionFormatError, load_amass, load_bvh, load_deepmimic, save_amass, save_bvh
from lab.io.bvh import read_bvh
from lab.models import TwoStreamVRNN, VRNNConfig, save_checkpoint
from lab.runs import ablation as A
from lab.utils import atomic_path, atomic_write

ROOT = Path(__file__).resolve().parents[1]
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
    "rotation of 1e20 degrees": (lambda t: t.rstrip("\n").rsplit(" ", 1)[0] + " 1e20\n",
                                 "rotation 1e+20 degrees (column 69) is beyond ±1e+07 degrees"),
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
    ("mocap_framerate", 1e6, "key 'mocap_framerate': 1000000.0 is not a frame rate of 1-1000 fps"),
    ("mocap_framerate", 1e-300, "key 'mocap_framerate': 1e-300 is not a frame rate of 1-1000 fps"),  # issue 45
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


# ============================================================================ issue 45
ENV = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}


@pytest.fixture(scope="module")
def ckpt(tmp_path_factory):
    """A tiny, untrained checkpoint (its rollouts run the reference loop: slow enough to interrupt)."""
    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("ckpt") / "tiny.pt"
    save_checkpoint(path, TwoStreamVRNN(VRNNConfig(**TINY)), step=0)
    return path


def temps(folder):
    """The temporary files of the lab's writers in ``folder`` (.NAME.<...>.tmp.EXT)."""
    return sorted(p.name for p in folder.iterdir() if p.name.startswith(".") and ".tmp" in p.name)


def no_work(*args, **kwargs):
    raise AssertionError("the expensive part started before the input was refused")


def main_rc(argv):
    """``main(argv)``, with a KeyboardInterrupt that escapes it turned into a failure (pytest would
    take it for the user's Ctrl-C and stop the whole run)."""
    try:
        return main(argv)
    except KeyboardInterrupt:
        pytest.fail("KeyboardInterrupt escaped main()")


def last_error_line(capsys) -> str:
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    return err.strip()


# --------------------------------------------------------------------------- interruptions
KILLED_WRITER = """
import os, signal, sys
from lab.utils import atomic_path
with atomic_path(sys.argv[1]) as tmp:
    tmp.write_bytes(b"half of it")
    os.kill(os.getpid(), signal.SIGKILL)  # kill -9 in the middle of the write
"""
LIVE_WRITER = """
import sys
from lab.utils import atomic_path
with atomic_path(sys.argv[1]) as tmp:
    tmp.write_bytes(b"being written")
    print("writing", flush=True)
    sys.stdin.readline()
"""


def test_kill_9_during_a_write_leaves_a_temp_that_the_next_write_removes(tmp_path):
    atomic_write(tmp_path / "big.npz", b"old")
    for name in ("big.npz", "big.npz", "t_prev.pt"):  # what `generate --out` and `train --out` write
        r = subprocess.run([sys.executable, "-c", KILLED_WRITER, str(tmp_path / name)], env=ENV, cwd=ROOT)
        assert r.returncode == -signal.SIGKILL
        left = temps(tmp_path)  # each killed run's write removed the one before it: one is left, not one a run
        assert len(left) == 1 and left[0].startswith(f".{name}."), left
    assert (tmp_path / "big.npz").read_bytes() == b"old"
    old_pattern = tmp_path / ".big.npz.vwkiqkea.tmp.npz"  # written before the temps carried a pid: judged by age
    old_pattern.write_bytes(b"x")
    os.utime(old_pattern, (time.time() - 3 * 86400,) * 2)
    recent_old_pattern = tmp_path / ".m.npz.abcdefgh.tmp.npz"
    recent_old_pattern.write_bytes(b"x")
    live = subprocess.Popen([sys.executable, "-c", LIVE_WRITER, str(tmp_path / "live.npz")], env=ENV, cwd=ROOT,
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert live.stdout.readline() == "writing\n"
        with atomic_path(tmp_path / "mine.npz") as mine:  # this process's own write, in progress
            mine.write_bytes(b"x")
            atomic_write(tmp_path / "other.txt", "the next write into the folder")
            assert mine.exists()
        left = temps(tmp_path)
        assert len(left) == 2 and recent_old_pattern.name in left and any(n.startswith(".live.npz.") for n in left)
    finally:
        live.communicate("\n", timeout=60)
    assert live.returncode == 0 and (tmp_path / "live.npz").read_bytes() == b"being written"
    assert temps(tmp_path) == [recent_old_pattern.name]


def _interrupt(argv, wait_for: str, tmp_path, after_s: float = 1.5):
    """Run ``python -m lab ARGV``, send it SIGINT (Ctrl-C) ``after_s`` after ``wait_for`` shows on its
    stdout; (exit status, stderr)."""
    log = tmp_path / "stdout.txt"
    with open(log, "w") as out:
        proc = subprocess.Popen([sys.executable, "-m", "lab", *argv], stdout=out, stderr=subprocess.PIPE, text=True,
                                env=ENV, cwd=ROOT)
        deadline = time.time() + 240
        while wait_for not in log.read_text():
            assert proc.poll() is None and time.time() < deadline, (log.read_text(), proc.stderr.read())
            time.sleep(0.2)
        time.sleep(after_s)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    return proc.returncode, err


@pytest.mark.slow
def test_ctrl_c_during_a_rollout_is_one_line_and_rc_130(ckpt, tmp_path):
    out = tmp_path / "big.npz"
    out.write_bytes(b"the old file")
    rc, err = _interrupt(["generate", "--checkpoint", str(ckpt), "--frames", "200000", "--no-progress", "--threads",
                          "1", "--force", "--out", str(out)], "generating", tmp_path)
    assert rc == 130 and "Traceback" not in err, err
    assert err.strip().splitlines()[-1] == f"python -m lab generate: interrupted: nothing written; {out} kept as it was"
    assert out.read_bytes() == b"the old file" and temps(tmp_path) == []


@pytest.mark.slow
def test_ctrl_c_during_a_training_is_one_line_and_rc_130(tmp_path):
    out = tmp_path / "t.pt"
    rc, err = _interrupt(["train", "--config", "tiny", "--steps", "1000000", "--batch-size", "2", "--seq-len", "16",
                          "--lambda-vp", "0", "--threads", "1", "--no-progress", "--out", str(out)],
                         "training TwoStreamVRNN", tmp_path)
    assert rc == 130 and "Traceback" not in err, err
    line = err.strip().splitlines()[-1]
    assert re.fullmatch(r"python -m lab train: interrupted at step \d+ of 1000000: nothing written", line), line
    assert not out.exists() and temps(tmp_path) == []


def test_ctrl_c_during_a_write_is_one_line_and_rc_130(ckpt, tmp_path, monkeypatch, capsys):
    npz, bvh = tmp_path / "g.npz", tmp_path / "g.bvh"
    bvh.write_text("the old BVH")

    def interrupted(self, data):  # save_bvh's writer, stopped by Ctrl-C halfway
        with open(self, "wb") as f:
            f.write(data[: len(data) // 2])
        raise KeyboardInterrupt

    monkeypatch.setattr("pathlib.Path.write_bytes", interrupted)
    rc = main_rc(["generate", "--checkpoint", str(ckpt), "--frames", "3", "--no-progress", "--threads", "1",
                  "--out", str(npz), "--bvh", str(bvh), "--force"])
    assert rc == 130
    assert last_error_line(capsys) == f"python -m lab generate: interrupted: wrote {npz}; {bvh} kept as it was"
    assert len(load_amass(npz)) == 4 and bvh.read_text() == "the old BVH" and temps(tmp_path) == []


# --------------------------------------------------------------------------- memory
TINY_TRAIN = ["--config", "tiny", "--steps", "2", "--batch-size", "2", "--seq-len", "16", "--lambda-vp", "0",
              "--threads", "1", "--no-progress"]


def test_train_batch_size_beyond_memory_is_refused_before_training(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(lab.cli, "train", no_work)
    rc = main_rc(["train", *TINY_TRAIN, "--batch-size", "100000000", "--out", str(tmp_path / "m.pt")])
    assert rc == 2
    line = last_error_line(capsys)
    assert re.search(r"100000000 x 16 frames a step need about [0-9.e+]+ TB of memory \(estimated\) and this "
                     r"machine has [0-9.]+ GB available; ask for a smaller --batch-size", line), line


def test_train_steps_beyond_any_run_are_refused(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(lab.cli, "train", no_work)
    for steps, problem in (("1000000000000", "'1000000000000' must be in [1, 1e+08]"),
                           ("1e12", "'1e12' is not an integer")):
        assert main_rc(["train", *TINY_TRAIN, "--steps", steps, "--out", str(tmp_path / "m.pt")]) == 2
        assert f"argument --steps: {problem}" in last_error_line(capsys)


def test_generate_beyond_memory_is_refused_with_the_estimate(ckpt, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(lab.cli, "rollout", no_work)
    monkeypatch.setattr(lab.cli, "available_memory", lambda: 4e9, raising=False)  # a student laptop
    rc = main_rc(["generate", "--checkpoint", str(ckpt), "--frames", "2000000", "--no-progress",
                  "--out", str(tmp_path / "g.npz")])
    assert rc == 2
    line = last_error_line(capsys)
    assert re.search(r"1 x 2000000 frames need about 1[0-9.]+ GB of memory \(estimated\) and this machine has 4 GB "
                     r"available; ask for fewer --frames or --samples", line), line
    assert lab.cli.generate_memory(100_001, 1) < 4e9 < lab.cli.generate_memory(100_001, 1, bvh=True) * 4


def test_train_out_of_gpu_memory_is_an_error_line(tmp_path, monkeypatch, capsys):
    """A GPU's memory is not estimated beforehand (the host's is): torch's OutOfMemoryError, which a
    CUDA training raises where the batch does not fit, ends the command with one line."""
    def out_of_memory(*args, **kwargs):
        raise torch.cuda.OutOfMemoryError("CUDA out of memory. Tried to allocate 20.00 GiB\nmore detail")

    monkeypatch.setattr(lab.cli, "train", out_of_memory)
    assert main_rc(["train", *TINY_TRAIN, "--out", str(tmp_path / "t.pt")]) == 2
    assert last_error_line(capsys) == ("python -m lab train: error: out of GPU memory (CUDA out of memory. Tried to "
                                       "allocate 20.00 GiB); ask for a smaller --batch-size or --seq-len (train), "
                                       "fewer --samples (generate)")


# The child reports its own high-water mark (VmHWM) as it exits. The resource usage wait4 returns
# would not do: a child forked from a large pytest process keeps that process's peak across exec,
# so in the full suite it reads the test runner's memory, not the command's.
_HWM_CHILD = """import atexit, re, runpy, sys
report = sys.argv.pop(1)
def write_peak():
    status = open("/proc/self/status").read()
    open(report, "w").write(re.search(r"VmHWM:\\s+(\\d+) kB", status).group(1))
atexit.register(write_peak)
sys.argv[0] = "lab"
runpy.run_module("lab", run_name="__main__", alter_sys=True)
"""


def _peak_of(argv, tmp_path) -> tuple[float, float, str]:
    """(the peak memory the command printed, its measured peak resident set, its stdout), in bytes."""
    log, report = tmp_path / "stdout.txt", tmp_path / "peak_kb.txt"
    with open(log, "w") as out:
        proc = subprocess.run([sys.executable, "-c", _HWM_CHILD, str(report), *argv], stdout=out,
                              stderr=subprocess.DEVNULL, env=ENV, cwd=ROOT)
    text = log.read_text()
    assert proc.returncode == 0, text
    number, unit = re.search(r"peak memory about ([0-9.]+) (MB|GB)", text).groups()
    estimate = float(number) * {"MB": 1e6, "GB": 1e9}[unit]
    return estimate, float(report.read_text()) * 1024.0, text


@pytest.mark.slow
def test_generate_memory_estimate_against_a_measured_run(tmp_path):
    """150,000 frames of the shipped model: the plausibility verdict's transient dominates. Within a
    factor 1.5 either way (the estimate's constants are measured on one machine)."""
    estimate, measured, _ = _peak_of(["generate", "--frames", "150000", "--no-progress", "--threads", "1",
                                      "--out", str(tmp_path / "g.npz")], tmp_path)
    assert 1 / 1.5 < measured / estimate < 1.5, (measured / 1e9, estimate / 1e9)


@pytest.mark.slow
def test_train_memory_estimate_against_a_measured_run(tmp_path):
    """Two steps of 1024 windows of the small model: its activations dominate; within a factor 1.5."""
    estimate, measured, _ = _peak_of(["train", "--config", "small", "--steps", "2", "--batch-size", "1024",
                                      "--threads", "1", "--no-progress", "--out", str(tmp_path / "t.pt")], tmp_path)
    assert 1 / 1.5 < measured / estimate < 1.5, (measured / 1e9, estimate / 1e9)


def test_npz_header_claiming_a_1e12_frame_array_is_a_motion_format_error(tmp_path):
    path = save_amass(load_sample("walk")[:3], tmp_path / "m.npz")
    members = {}
    with zipfile.ZipFile(path) as z:
        for name in z.namelist():
            members[name] = z.read(name)
    header = tmp_path / "h.npy"
    with open(header, "wb") as f:
        np.lib.format.write_array_header_1_0(f, {"descr": "<f8", "fortran_order": False, "shape": (10**12, 156)})
        f.write(b"\0" * 64)
    members["poses.npy"] = header.read_bytes()
    with zipfile.ZipFile(path, "w") as z:
        for name, data in members.items():
            z.writestr(name, data)
    with pytest.raises(MotionFormatError, match=re.escape("key 'poses' claims a (1000000000000, 156) float64 array")):
        load_amass(path)


# --------------------------------------------------------------------------- the command line
@pytest.mark.parametrize("command", ["generate", "train"])
@pytest.mark.parametrize("dev, problem", [
    ("cuda", "'cuda': this PyTorch has no cuda device (torch.cuda.is_available() is False); use cpu"),
    ("banana", "'banana' is not a device (cpu, or cuda / cuda:N for a GPU)"),
])
def test_cli_device_that_does_not_exist_is_an_error_line(ckpt, tmp_path, monkeypatch, capsys, command, dev, problem):
    if dev == "cuda" and torch.cuda.is_available():
        pytest.skip("this machine has CUDA")
    monkeypatch.setattr(lab.cli, "train", no_work)
    monkeypatch.setattr(lab.cli, "rollout", no_work)
    argv = (["generate", "--checkpoint", str(ckpt), "--frames", "3", "--no-progress"] if command == "generate"
            else ["train", *TINY_TRAIN])
    out = tmp_path / ("g.npz" if command == "generate" else "t.pt")
    assert main_rc([*argv, "--device", dev, "--out", str(out)]) == 2
    assert f"argument --device: {problem}" in last_error_line(capsys)


@pytest.mark.parametrize("command", ["generate", "train"])
def test_cli_disk_full_is_an_error_line_and_keeps_the_old_file(ckpt, tmp_path, monkeypatch, capsys, command):
    import lab.models

    out = tmp_path / ("g.npz" if command == "generate" else "t.pt")
    out.write_bytes(b"the old file")

    def file_too_large(*args, **kwargs):  # what a full disk or `ulimit -f` does to the serialiser
        target = next(a for a in args if isinstance(a, (str, os.PathLike)))
        with open(target, "wb") as f:
            f.write(b"\0" * 64)
        raise OSError(errno.EFBIG, "File too large")

    monkeypatch.setattr(np, "savez", file_too_large)
    monkeypatch.setattr(lab.models.torch, "save", file_too_large)
    argv = (["generate", "--checkpoint", str(ckpt), "--frames", "3", "--no-progress", "--threads", "1"]
            if command == "generate" else ["train", *TINY_TRAIN])
    assert main_rc([*argv, "--force", "--out", str(out)]) == 2
    assert last_error_line(capsys) == (f"python -m lab {command}: error: --out {out}: cannot write it (File too "
                                       f"large); nothing written; {out} kept as it was")
    assert out.read_bytes() == b"the old file" and temps(tmp_path) == []


def test_cli_seq_len_longer_than_every_clip_is_an_error_line(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(lab.cli, "train", no_work)
    assert main_rc(["train", *TINY_TRAIN, "--seq-len", "100000", "--out", str(tmp_path / "t.pt")]) == 2
    assert re.search(r"error: --seq-len 100000: no training clip has 100000 frames \(the longest has \d+ at 30 fps\)",
                     last_error_line(capsys))


def test_cli_ablations_lambda_kl_0_is_an_error_line(monkeypatch, capsys):
    monkeypatch.setattr(A, "run_seeds", no_work)
    assert main_rc(["ablations", "--lambdas", "0", "--steps", "1", "--no-progress"]) == 2
    assert "argument --lambdas: '0' must be > 0" in capsys.readouterr().err


def test_cli_seed_clip_at_1e_300_fps_is_an_error_line(ckpt, tmp_path, monkeypatch, capsys):
    seed = save_amass(load_sample("walk")[:3], tmp_path / "seed.npz")
    data = dict(np.load(seed))
    data["mocap_framerate"] = data["mocap_frame_rate"] = np.array(1e-300)
    np.savez(seed, **data)
    monkeypatch.setattr(lab.cli, "rollout", no_work)
    assert main_rc(["generate", "--checkpoint", str(ckpt), "--seed-clip", str(seed), "--frames", "3",
                    "--no-progress", "--out", str(tmp_path / "g.npz")]) == 2
    assert f"error: {seed}: key 'mocap_framerate': 1e-300 is not a frame rate of 1-1000 fps" in last_error_line(capsys)


# --------------------------------------------------------------------------- loaders
def _frame(duration=1 / 30, height=0.9):
    """One humanoid3d frame: root at (0, height, 0), every rotation identity."""
    f = [duration, 0.0, height, 0.0] + [1.0, 0.0, 0.0, 0.0] * 3
    for _side in ("right", "left"):
        f += [1.0, 0.0, 0.0, 0.0, 0.0] + [1.0, 0.0, 0.0, 0.0] * 2 + [0.0]
    return f


def _deepmimic(frames) -> str:
    return json.dumps({"Loop": "none", "Frames": frames})


DEEPMIMIC_CASES = {
    # name: (file text, load_deepmimic's keyword arguments, expected message)
    "a number 10**400": (_deepmimic([_frame()] * 3).replace("0.9", "1" + "0" * 400, 1), {},
                         "frame 0, column 2 is NaN or inf in float32 (1000000000000000... (401 characters))"),
    "an integer of 5000 digits": (_deepmimic([_frame()] * 3).replace("0.9", "9" * 5000, 1), {},
                                  "a number of more than 4300 digits"),
    "deep nesting": ('{"Frames": ' + "[" * 100_000 + "]" * 100_000 + "}", {}, "JSON nested too deeply"),
    "a 1e7-s gap": (_deepmimic([_frame(), _frame(1e7), _frame()]), {},
                    "frame 1 lasts 1e+07 s; a frame lasts at most 1 s (1-1000 fps): a gap in the recording?"),
    "a 1000-s gap": (_deepmimic([_frame()] * 5 + [_frame(1000.0)] + [_frame()] * 5), {},
                     "frame 5 lasts 1000 s; a frame lasts at most 1 s"),
    "fps=-30": (_deepmimic([_frame()] * 3), {"fps": -30}, "the fps argument -30 is not a frame rate of 1-1000 fps"),
    "fps=inf": (_deepmimic([_frame()] * 3), {"fps": math.inf},
                "the fps argument inf is not a frame rate of 1-1000 fps"),
    "a position of 1e39": (_deepmimic([_frame(height=1e39)] * 3), {},
                           "frame 0, column 2 is NaN or inf in float32 (1e+39)"),
}


@pytest.mark.parametrize("case", list(DEEPMIMIC_CASES))
def test_hostile_deepmimic_is_a_motion_format_error(tmp_path, case):
    text, kwargs, message = DEEPMIMIC_CASES[case]
    path = tmp_path / "hostile.txt"
    path.write_text(text)
    with pytest.raises(MotionFormatError) as e:
        load_deepmimic(path, **kwargs)
    assert str(e.value).startswith(f"{path}: ") and message in str(e.value), str(e.value)[:300]


@pytest.fixture
def study_folder(tmp_path):
    """A saved two-clip study (no model: both clips are ground truth)."""
    walk = load_sample("walk")
    clips = [S.StudyClip("c1", 10, 1), S.StudyClip("c2", 10, 5)]
    key = {c.id: S.KeyEntry(S.GROUND_TRUTH, "walk", "1-frame", c.given_frames, 0) for c in clips}
    motions = {"c1": walk[:10], "c2": walk[10:20]}
    S.Study("study-fuzz", 0, float(walk.fps), clips, [], key, None, motions).save(tmp_path / "study")
    return tmp_path / "study"


@pytest.mark.parametrize("field, value, problem", [
    ("fps", "nan", "fps is 'nan'; expected a frame rate of 1-1000"),
    ("n_frames", -5, "clip 0: n_frames is -5; expected a whole number >= 1"),
    ("given_frames", 11, "clip 0: given_frames is 11; expected a whole number 1..10"),
])
def test_hostile_study_json_is_a_study_format_error(study_folder, field, value, problem):
    path = study_folder / "study.json"
    public = json.loads(path.read_text())
    (public if field == "fps" else public["clips"][0])[field] = value
    path.write_text(json.dumps(public))
    with pytest.raises(S.StudyFormatError) as e:
        S.Study.load(study_folder)
    assert str(e.value) == f"{path}: {problem}"


def test_ratings_csv_with_a_5000_digit_score_is_a_study_format_error(study_folder):
    study = S.Study.load(study_folder)
    path = study_folder / "ana.csv"
    path.write_text(f"# perpetual-motion-lab ratings v1; study={study.study_id}\nrater_id,clip_id,score,timestamp\n"
                    f"ana,c1,{'9' * 5000},2024-05-01T14:03:00+00:00\n")
    with pytest.raises(S.StudyFormatError) as e:
        S.read_ratings(path, study)
    assert str(e.value) == f"{path}, line 3: score '99999999999999'... (5000 characters) is not an integer 0..5"


@pytest.fixture
def cache(tmp_path):
    """An ablation cache folder holding one good entry of ``AblationConfig()``: (folder, row, json, npz)."""
    cfg = A.AblationConfig()
    key = A.config_key(cfg)
    row = {"key": key, "config": json.loads(json.dumps(asdict(cfg))), "configuration": "x", "label": cfg.label,
           "code": A._code_fingerprint(), "seed": 0, "long_clips": ["walk"], **{k: 0.5 for k in A.ROW_FIGURES}}
    js, nz = tmp_path / f"{key}.json", tmp_path / f"{key}.npz"
    js.write_text(json.dumps(row))
    np.savez_compressed(nz, features=load_sample("walk")[:5].to_features()[None].numpy(), clips=np.array(["walk"]),
                        fps=np.float32(30))
    assert A.load_cached(cfg, tmp_path)["cached"] and len(A.cached_rows(tmp_path)) == 1
    return tmp_path, row, js, nz


def _unusable(cache_dir) -> str:
    with pytest.warns(UserWarning, match="ablation cache entry .* is unusable") as w:
        assert A.load_cached(A.AblationConfig(), cache_dir) is None
    return str(w[0].message)


def test_ablation_cache_json_holding_a_list_is_recomputed_not_an_attribute_error(cache):
    folder, _, js, _ = cache
    js.write_text("[1, 2, 3]")
    assert "holds a JSON list, not an object" in _unusable(folder)
    assert A.cached_rows(folder) == []


def test_ablation_cache_truncated_rollout_is_recomputed_and_named(cache):
    folder, row, _, nz = cache
    nz.write_bytes(nz.read_bytes()[:100])
    assert "corrupt or truncated" in _unusable(folder) or "not an .npz" in _unusable(folder)
    with pytest.raises(MotionFormatError, match=re.escape(str(nz))):
        A.load_rollout(row, folder)


def test_ablation_cache_e_rec_of_nan_is_not_served_as_a_result(cache):
    folder, row, js, _ = cache
    js.write_text(json.dumps({**row, "e_rec": math.nan}))
    assert "its e_rec is nan, not a finite number" in _unusable(folder)
    assert A.cached_rows(folder) == []


# --------------------------------------------------------------------------- accepted silently before
def _amass_with(tmp_path, **changes):
    path = save_amass(load_sample("walk")[:3], tmp_path / "m.npz")
    data = dict(np.load(path))
    data.update(changes)
    np.savez(path, **data)
    return path


def test_amass_complex_poses_are_refused(tmp_path):
    path = save_amass(load_sample("walk")[:3], tmp_path / "m.npz")
    path = _amass_with(tmp_path, poses=np.load(path)["poses"].astype(np.complex128))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # not a ComplexWarning: an error
        with pytest.raises(MotionFormatError, match=re.escape(f"{path}: key 'poses' has dtype complex128; expected "
                                                              "real numbers")):
            load_amass(path)


def test_amass_frame_rate_keys_that_disagree_are_refused(tmp_path):
    path = _amass_with(tmp_path, mocap_framerate=np.array(30.0), mocap_frame_rate=np.array(120.0))
    with pytest.raises(MotionFormatError, match=re.escape(f"{path}: key 'mocap_framerate' says 30 fps but "
                                                          "'mocap_frame_rate' says 120 fps")):
        load_amass(path)


def test_rollout_refuses_a_seed_whose_rot_is_not_a_rotation(model):
    seed = load_sample("walk")[:2]
    seed = replace(seed, rot=2 * seed.rot)
    with pytest.raises(ValueError, match=r"rollout: seed motion 'walk', frame 0, joint pelvis: rot is not a rotation "
                                         r"matrix \(\|R\^T R - I\| = 3, det 8\)"):
        rollout(model, seed, 5, seed=0)


def test_save_bvh_refuses_a_frame_rate_that_load_bvh_refuses(tmp_path):
    m = replace(load_sample("walk")[:3], fps=1 / 3)
    with pytest.raises(ValueError, match=re.escape(f"{tmp_path / 'slow.bvh'}: motion 'walk' is at 0.333 fps; BVH "
                                                   "files of the lab are 1-1000 fps")):
        save_bvh(m, tmp_path / "slow.bvh")
    assert not (tmp_path / "slow.bvh").exists()
    assert load_bvh(save_bvh(replace(m, fps=1.0), tmp_path / "one.bvh")).fps == 1.0  # the bound itself round-trips


def test_save_amass_of_no_frames_is_a_clear_error(tmp_path):
    with pytest.raises(ValueError, match=re.escape(f"{tmp_path / 'none.npz'}: motion 'walk' has no frames; AMASS files "
                                                   "hold at least one")):
        save_amass(load_sample("walk")[:0], tmp_path / "none.npz")
    assert not (tmp_path / "none.npz").exists()


# --------------------------------------------------------------------------- widgets
def test_rating_widget_double_click_on_next_rates_once_and_raises_nothing(study_folder, caplog):
    pytest.importorskip("pythreejs")
    from lab.apps.study_app import RatingWidget

    study = S.Study.load(study_folder)
    w = RatingWidget(study, study_folder / "ana.csv", "ana")
    w.buttons.value = 3
    with caplog.at_level("WARNING"):
        w.next_button.click()
        w.next_button.click()  # the second click of a double click: no score chosen for the next clip yet
    assert not [r for r in caplog.records if "Exception in callback" in r.getMessage()], caplog.text
    rated = [(r.clip_id, r.score) for r in S.read_ratings(study_folder / "ana.csv", study)]
    assert rated == [(study.order_for("ana")[0], 3)]
    assert w.current == study.order_for("ana")[1] and w.buttons.value is None


def test_rollout_app_seed_box_holds_whole_numbers_only(model, capsys):
    pytest.importorskip("pythreejs")
    from lab.apps.rollout_app import RolloutApp, RolloutRequest

    app = RolloutApp(model, RolloutRequest("walk", samples=1, seconds=1.0, seed=4))
    for typed in ("1.5", "99999999999999999999", "-1", "1e3", "seven"):
        app.seed.value = typed
        assert app.seed.value == "4" and app.request().seed == 4, typed  # the box shows the seed a rollout uses
        assert f"random seed {typed!r} is not a whole number 0-4294967295; it stays 4" in capsys.readouterr().out
    app.seed.value = " 007"
    assert app.seed.value == "7" and app.request().seed == 7


def test_notebook_08_says_what_a_kernel_restart_during_train_does():
    nb = nbformat.read(ROOT / "notebooks" / "08_ablations.ipynb", as_version=4)
    cell = next(c for c in nb.cells if c.cell_type == "code" and "app = AblationApp(" in c.source)
    shown = "".join(o.get("text", "") for o in cell.outputs if o.get("output_type") == "stream")
    for text in (cell.source, shown):
        assert "kernel" in text and "restart" in text and "Run All" in text, text
