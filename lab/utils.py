"""Small helpers shared by the library and the notebooks."""

from __future__ import annotations

import argparse
import math
import os
import platform
import random
import stat
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import torch


def cpu_name() -> str:
    """The processor's model name (Linux's /proc/cpuinfo; else what ``platform`` knows), for
    the machine line of a benchmark or a model card."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def seed_everything(seed: int = 0) -> torch.Generator:
    """Seed Python, NumPy and torch so notebook outputs are reproducible.

    Returns a fresh ``torch.Generator`` seeded with ``seed`` for code that prefers an
    explicit generator over the global one.
    """
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)
    os.environ.setdefault("PYTHONHASHSEED", str(seed))
    return torch.Generator().manual_seed(seed)


# ------------------------------------------------------------------------- atomic outputs
def _new_file_mode(path: Path) -> int:
    """Permission bits for a file that replaces ``path``: the old file's, or what a plain
    ``open(path, "w")`` would give (0o666 minus the umask). mkstemp's own 0o600 would make
    every output private."""
    try:
        return stat.S_IMODE(path.stat().st_mode)
    except FileNotFoundError:
        mask = os.umask(0)
        os.umask(mask)
        return 0o666 & ~mask


@contextmanager
def atomic_path(path: str | os.PathLike, *, fsync: bool = True) -> Iterator[Path]:
    """A temporary path next to ``path`` to write to; moved onto ``path`` only on success.

        with atomic_path("m.npz") as tmp:
            np.savez(tmp, ...)      # any writer that takes a path

    The temporary file is in the same folder (so ``os.replace`` is an atomic rename on one
    file system) and keeps ``path``'s extension (``np.savez`` appends ``.npz`` otherwise, and
    matplotlib picks the format by extension). If the body raises anything, a failing writer, a
    full disk or Ctrl-C (``KeyboardInterrupt``), the temporary file is removed and ``path`` is
    untouched: readers see the old file or the complete new one, never a fragment. The parent
    folder must exist.
    """
    path = Path(path)
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=f".tmp{path.suffix}")
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        if fsync:  # the data on disk before the rename, so a power cut cannot leave an empty file
            with open(tmp, "rb") as f:
                os.fsync(f.fileno())
        os.chmod(tmp, _new_file_mode(path))
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def atomic_write(path: str | os.PathLike, data: str | bytes, *, fsync: bool = True) -> Path:
    """Write ``data`` (text as UTF-8, or bytes) to ``path`` atomically (see ``atomic_path``)."""
    path = Path(path)
    with atomic_path(path, fsync=fsync) as tmp:
        tmp.write_bytes(data.encode("utf-8") if isinstance(data, str) else data)
    return path


def check_writable(path: str | os.PathLike, *, what: str = "output", force: bool = True) -> Path:
    """Fail early, before any expensive work, if ``path`` cannot be written.

    Creates the parent folder if needed and writes (then removes) a probe file in it, which
    catches read-only folders and file systems as well as a parent that is a file. Raises
    ``OSError`` subclasses with a message naming ``what`` and the path: ``IsADirectoryError``
    if ``path`` is a folder, ``FileExistsError`` if it exists and ``force`` is false.
    """
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(f"{what} {path} is a folder, not a file")
    if path.exists() and not force:
        raise FileExistsError(f"{what} {path} exists; pass --force to replace it")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".probe")
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        raise PermissionError(f"{what} {path}: cannot write to the folder {path.parent} "
                              f"({e.strerror or e})") from None
    return path


# ------------------------------------------------------------- command-line values
def number(kind: type = float, lo: float | None = None, hi: float | None = None, *,
           lo_open: bool = False, hi_open: bool = False):
    """An argparse ``type=``: a finite ``kind`` (int or float) in [lo, hi] (``*_open``: excluded).

    ``--fps 0``, ``--minutes nan``, ``--lambda-kl -5`` or ``--steps 2.5`` are then refused by
    argparse with one line naming the option (``argument --fps: '0' must be > 0``).
    """
    def parse(text: str):
        try:
            value = kind(text)  # int("2.5") raises: a count is never rounded silently
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {'an integer' if kind is int else 'a number'}") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
        below = lo is not None and (value < lo or (lo_open and value == lo))
        above = hi is not None and (value > hi or (hi_open and value == hi))
        if below or above:
            raise argparse.ArgumentTypeError(f"{text!r} must be {_range_text(lo, hi, lo_open, hi_open)}")
        return value

    parse.__name__ = kind.__name__  # argparse names the type in some messages
    return parse


def _range_text(lo, hi, lo_open, hi_open) -> str:
    if hi is None:
        return f"{'>' if lo_open else '>='} {lo:g}"
    if lo is None:
        return f"{'<' if hi_open else '<='} {hi:g}"
    return f"in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"


COUNT, POSITIVE, NONNEG = number(int, 1), number(float, 0, lo_open=True), number(float, 0)
FPS = number(float, 0, 1000, lo_open=True)  # mocap is 24-480 fps; 1e6 would only exhaust memory
