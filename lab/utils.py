"""Small helpers shared by the library and the notebooks."""

from __future__ import annotations

import argparse
import hashlib
import math
import os
import platform
import random
import re
import socket
import stat
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import torch

try:
    import resource  # POSIX: the peak memory where there is no /proc (macOS)
except ImportError:  # Windows
    resource = None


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


# A temporary file of the lab is named .<target>.<pid>-<host>.<random>.tmp<ext> (or .probe): the
# writer's pid says whether it is still running, so the next write into the folder removes what
# a killed run (kill -9, a power cut) left behind and never a live writer's file. Files of another
# host (a shared folder) and of the older pattern without a pid are judged by age instead.
_HOST = hashlib.sha256(socket.gethostname().encode()).hexdigest()[:6]
_TEMP_RE = re.compile(r"\.(?P<target>.+)\.(?P<pid>[0-9]{1,10})-(?P<host>[0-9a-f]{6})\.[a-z0-9_]{8}\.(?:tmp.*|probe)")
_LEGACY_TEMP_RE = re.compile(r"\..+\.[a-z0-9_]{8}\.(?:tmp(?:\.[^.]*)?|probe)")
STALE_TEMP_S = 24 * 3600.0  # a temp file of an unknown writer untouched this long is left over


def _temp_prefix(path: Path) -> str:
    return f".{path.name}.{os.getpid()}-{_HOST}."


def _pid_alive(pid: int) -> bool:
    """Whether a process ``pid`` runs on this host (a zombie or another user's counts as running)."""
    if os.name != "posix":  # os.kill(pid, 0) would terminate the process on Windows
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):  # another user's process, or not a pid this system has
        return True
    return True


def stale_temp(entry: os.DirEntry | Path) -> bool:
    """Whether ``entry`` is a temporary file of the lab whose writer is gone: one of this host
    whose pid is not running, or one of another host or of the old pattern (no pid) untouched
    for ``STALE_TEMP_S``."""
    name = entry.name
    m = _TEMP_RE.fullmatch(name)
    if m is None and not _LEGACY_TEMP_RE.fullmatch(name):
        return False
    if m is not None and m["host"] == _HOST:
        return not _pid_alive(int(m["pid"]))
    try:
        age = time.time() - entry.stat().st_mtime
    except OSError:
        return False
    return age > STALE_TEMP_S


def remove_stale_temps(folder: str | os.PathLike) -> list[Path]:
    """Remove the temporary files that killed writers left in ``folder`` (``stale_temp``); returns
    them. ``atomic_path`` calls it before every write, so each killed run's temp file goes with the
    next write into its folder."""
    removed = []
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return removed
    for e in entries:
        if e.name.startswith(".") and e.is_file(follow_symlinks=False) and stale_temp(e):
            try:
                os.unlink(e.path)
                removed.append(Path(e.path))
            except OSError:  # removed by another writer meanwhile, or not ours to remove
                pass
    return removed


@contextmanager
def atomic_path(path: str | os.PathLike, *, fsync: bool = True) -> Iterator[Path]:
    """A temporary path next to ``path`` to write to; moved onto ``path`` only on success.

        with atomic_path("m.npz") as tmp:
            np.savez(tmp, ...)      # any writer that takes a path

    The temporary file is in the same folder (so ``os.replace`` is an atomic rename on one
    file system) and keeps ``path``'s extension (``np.savez`` appends ``.npz`` otherwise, and
    matplotlib picks the format by extension). If the body raises anything, a failing writer, a
    full disk or Ctrl-C (``KeyboardInterrupt``), the temporary file is removed and ``path`` is
    untouched: readers see the old file or the complete new one, never a fragment. A process
    killed outright cannot remove its temporary file: the next ``atomic_path`` into the folder
    does (``remove_stale_temps``). The parent folder must exist.
    """
    path = Path(path)
    remove_stale_temps(path.parent)
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=_temp_prefix(path), suffix=f".tmp{path.suffix}")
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
        fd, probe = tempfile.mkstemp(dir=path.parent, prefix=_temp_prefix(path), suffix=".probe")
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        raise PermissionError(f"{what} {path}: cannot write to the folder {path.parent} "
                              f"({e.strerror or e})") from None
    return path


# ------------------------------------------------------------------------- memory
def _read_int(path: str) -> int | None:
    try:
        text = Path(path).read_text().strip()
    except OSError:
        return None
    return int(text) if text.isdigit() else None  # cgroup v2 writes "max" for no limit


def _cgroup_stat(path: str) -> dict[str, int]:
    try:
        pairs = (line.split() for line in Path(path).read_text().splitlines())
        return {p[0]: int(p[1]) for p in pairs if len(p) == 2 and p[1].isdigit()}
    except OSError:
        return {}


def available_memory() -> int | None:
    """Bytes of memory a new allocation can still get without swapping or the OOM killer: the
    kernel's MemAvailable, lowered to what a container's cgroup limit leaves; None where neither
    can be read."""
    found = []
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                found.append(int(line.split()[1]) * 1024)
    except (OSError, ValueError, IndexError):
        pass
    if not found:
        try:
            found.append(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
        except (ValueError, OSError, AttributeError):
            pass
    for folder, limit, usage, cache in (("/sys/fs/cgroup", "memory.max", "memory.current", "inactive_file"),
                                        ("/sys/fs/cgroup/memory", "memory.limit_in_bytes", "memory.usage_in_bytes",
                                         "total_inactive_file")):
        lim, used = _read_int(f"{folder}/{limit}"), _read_int(f"{folder}/{usage}")
        if lim is None or used is None or lim >= 1 << 60:  # no limit (v1 writes a huge number)
            continue
        # the page cache counts as used, but the kernel drops its inactive part before it kills anything
        stat = _cgroup_stat(f"{folder}/memory.stat")
        found.append(max(0, lim - used + stat.get(cache, 0)))
    return min(found) if found else None


def resident_memory() -> int:
    """Bytes of memory this process holds now (its resident set)."""
    try:
        return int(Path("/proc/self/statm").read_text().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError, AttributeError):  # no /proc: the peak so far, an upper bound
        if resource is None:
            return 0
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        return peak if platform.system() == "Darwin" else peak * 1024  # bytes on macOS, KiB on Linux


def memory_text(n: float) -> str:
    """``n`` bytes as "350 MB", "1.3 GB" or "26.7 TB" (three significant digits)."""
    for unit, size in (("TB", 1e12), ("GB", 1e9)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{n / 1e6:.3g} MB"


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
