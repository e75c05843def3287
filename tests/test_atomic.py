"""Nothing the lab writes is ever half-written: every writer goes through lab.utils.atomic_path,
and a writer that fails midway (a full disk, Ctrl-C) leaves the previous file and no temp file.

The failures are simulated by making the real serialiser write a fragment into the file it was
given and then raise, which is what a full disk or an interrupt does to it.
"""

import errno
import os

import numpy as np
import pytest
import torch

from lab.cli import main
from lab.data import load_sample
from lab.io import load_amass, load_bvh, save_amass, save_bvh
from lab.models import TwoStreamVRNN, VRNNConfig, load_checkpoint, save_checkpoint
from lab.utils import atomic_path, atomic_write, check_writable

TINY = dict(trans_embed=8, pose_embed=16, trans_hidden=16, pose_hidden=32, trans_latent=4, pose_latent=8)
TINY_TRAIN = ["--config", "tiny", "--steps", "2", "--batch-size", "2", "--seq-len", "16", "--lambda-vp", "0",
              "--threads", "1", "--no-progress"]


def leftovers(folder, name):
    """Temporary files of ``name`` left in ``folder`` (atomic_path names them .NAME.*)."""
    return [p.name for p in folder.iterdir() if p.name.startswith(f".{name}.")]


def fragment_then(exc):
    """A stand-in serialiser (np.savez(path, ...), torch.save(obj, path)): writes 64 bytes of junk
    to the path it was given, then raises ``exc``."""
    def write(*args, **kwargs):
        target = next(a for a in args if isinstance(a, (str, os.PathLike)))
        with open(target, "wb") as f:
            f.write(b"\0" * 64)
        raise exc
    return write


@pytest.fixture(scope="module")
def clip():
    return load_sample("walk")[:20]


# --------------------------------------------------------------------------- the helper
def test_atomic_path_replaces_on_success_and_keeps_the_old_file_on_failure(tmp_path):
    target = tmp_path / "a.txt"
    atomic_write(target, "old\n")
    with atomic_path(target) as tmp:
        assert tmp.parent == tmp_path and tmp.suffix == ".txt" and tmp != target
        tmp.write_text("new\n")
        assert target.read_text() == "old\n"  # not visible before the body finishes
    assert target.read_text() == "new\n"
    for exc in (OSError(errno.ENOSPC, "No space left on device"), KeyboardInterrupt()):
        with pytest.raises(type(exc)):
            with atomic_path(target) as tmp:
                tmp.write_text("half")
                raise exc
        assert target.read_text() == "new\n"
        assert leftovers(tmp_path, "a.txt") == []


def test_atomic_write_keeps_permissions(tmp_path):
    target = tmp_path / "r.csv"
    atomic_write(target, "x")
    mask = os.umask(0)
    os.umask(mask)
    assert target.stat().st_mode & 0o777 == 0o666 & ~mask  # not mkstemp's private 0o600
    os.chmod(target, 0o640)
    atomic_write(target, b"y")
    assert target.stat().st_mode & 0o777 == 0o640 and target.read_bytes() == b"y"


def test_check_writable(tmp_path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(OSError, match="cannot write to the folder"):
        check_writable(tmp_path / "file" / "out.npz")  # the parent is a file
    with pytest.raises(IsADirectoryError, match="is a folder"):
        check_writable(tmp_path)
    with pytest.raises(FileExistsError, match="--force"):
        check_writable(tmp_path / "file", force=False)
    assert check_writable(tmp_path / "new" / "dir" / "m.npz") == tmp_path / "new" / "dir" / "m.npz"
    assert leftovers(tmp_path / "new" / "dir", "m.npz") == []


# --------------------------------------------------------------------------- the writers
@pytest.mark.parametrize("exc", [OSError(errno.ENOSPC, "No space left on device"), KeyboardInterrupt()])
def test_save_amass_failing_midway_keeps_the_old_file(tmp_path, clip, monkeypatch, exc):
    out = tmp_path / "m.npz"
    save_amass(clip, out)
    before = out.read_bytes()
    monkeypatch.setattr(np, "savez", fragment_then(exc))
    with pytest.raises(type(exc)):
        save_amass(clip[:5], out)
    assert out.read_bytes() == before and len(load_amass(out)) == 20
    assert leftovers(tmp_path, "m.npz") == []


def test_save_bvh_failing_midway_keeps_the_old_file(tmp_path, clip, monkeypatch):
    out = tmp_path / "m.bvh"
    save_bvh(clip, out)
    before = out.read_text()

    def disk_full(self, data):
        with open(self, "wb") as f:
            f.write(data[: len(data) // 2])
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr("pathlib.Path.write_bytes", disk_full)
    with pytest.raises(OSError, match="No space"):
        save_bvh(clip[:5], out)
    monkeypatch.undo()
    assert out.read_text() == before and len(load_bvh(out)) == 20
    assert leftovers(tmp_path, "m.bvh") == []


def test_save_gif_interrupted_keeps_the_old_file(tmp_path, clip, monkeypatch):
    from matplotlib.animation import PillowWriter

    from lab.viz import save_gif

    out = tmp_path / "m.gif"
    out.write_bytes(b"GIF89a-the-old-one")

    def interrupted(self):
        with open(self.outfile, "wb") as f:
            f.write(b"GIF89a")
        raise KeyboardInterrupt

    monkeypatch.setattr(PillowWriter, "finish", interrupted)
    with pytest.raises(KeyboardInterrupt):
        save_gif(clip[:3], out)
    assert out.read_bytes() == b"GIF89a-the-old-one"
    assert leftovers(tmp_path, "m.gif") == []


def test_save_checkpoint_failing_midway_keeps_the_old_checkpoint(tmp_path, monkeypatch):
    torch.manual_seed(0)
    model = TwoStreamVRNN(VRNNConfig(**TINY))
    out = tmp_path / "a.pt"
    save_checkpoint(out, model, step=1)
    monkeypatch.setattr(torch, "save", fragment_then(OSError(errno.ENOSPC, "No space left on device")))
    with pytest.raises(OSError):
        save_checkpoint(out, model, step=2)
    monkeypatch.undo()
    assert load_checkpoint(out).checkpoint_info["step"] == 1
    assert leftovers(tmp_path, "a.pt") == []


# --------------------------------------------------------------------------- the CLI
@pytest.fixture(scope="module")
def ckpt(tmp_path_factory):
    torch.set_num_threads(1)
    path = tmp_path_factory.mktemp("atomic") / "tiny.pt"
    assert main(["train", *TINY_TRAIN, "--out", str(path)]) == 0
    return path


def test_train_resume_onto_itself_survives_a_failing_write(ckpt, tmp_path, monkeypatch, capsys):
    a = tmp_path / "a.pt"
    a.write_bytes(ckpt.read_bytes())
    args = ["train", "--resume", str(a), "--steps", "3", "--no-progress", "--out", str(a)]
    assert main(args) == 2  # a.pt exists: replacing it needs --force
    assert "exists; pass --force" in capsys.readouterr().err
    monkeypatch.setattr(torch, "save", fragment_then(KeyboardInterrupt()))
    assert main([*args, "--force"]) == 130  # Ctrl-C during the write: one line, the old a.pt kept
    assert capsys.readouterr().err == f"python -m lab train: interrupted: nothing written; {a} kept as it was\n"
    monkeypatch.undo()
    assert a.read_bytes() == ckpt.read_bytes() and leftovers(tmp_path, "a.pt") == []
    assert main([*args, "--force"]) == 0
    assert load_checkpoint(a).checkpoint_info["step"] == 3


def test_unwritable_outputs_are_refused_before_any_work(ckpt, tmp_path, monkeypatch, capsys):
    import lab.generate
    import lab.train

    def no_work(*a, **k):
        raise AssertionError("the expensive part ran before the output paths were checked")

    monkeypatch.setattr(lab.train, "train", no_work)
    monkeypatch.setattr(lab.generate, "rollout", no_work)
    (tmp_path / "file").write_text("x")
    blocked = tmp_path / "file"  # a path below a file cannot be created
    assert main(["train", *TINY_TRAIN, "--out", str(blocked / "m.pt")]) == 2
    assert "cannot write to the folder" in capsys.readouterr().err
    gen = ["generate", "--checkpoint", str(ckpt), "--frames", "5", "--no-progress", "--out", str(tmp_path / "g.npz")]
    for extra in (["--bvh", str(blocked / "g.bvh")], ["--gif", str(blocked / "g.gif")]):
        assert main(gen + extra) == 2
        err = capsys.readouterr().err
        assert "cannot write to the folder" in err and err.count("\n") == 1
    assert main(gen + ["--bvh", str(tmp_path)]) == 2  # a folder is not a file name ending in .bvh
    capsys.readouterr()
    assert not (tmp_path / "g.npz").exists()


def test_generate_refuses_to_overwrite_without_force_and_never_its_input(ckpt, tmp_path, capsys):
    out = tmp_path / "g.npz"
    out.write_bytes(b"precious")
    gen = ["generate", "--checkpoint", str(ckpt), "--frames", "3", "--no-progress", "--threads", "1", "--out", str(out)]
    assert main(gen) == 2
    assert "exists; pass --force" in capsys.readouterr().err and out.read_bytes() == b"precious"
    assert main([*gen, "--force"]) == 0 and len(load_amass(out)) == 4
    assert main([*gen, "--seed-clip", str(out), "--force"]) == 2  # would replace its own seed clip
    assert "is also an input" in capsys.readouterr().err and len(load_amass(out)) == 4
