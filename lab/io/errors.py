"""The one error type that every motion loader raises for bad input, and the bounds they check."""

from __future__ import annotations

import numbers
import os

import numpy as np

# What the loaders read and the writers write: mocap runs at 24-480 fps, and a file of 1e6 fps
# resampled to 30 would ask for all memory; 2 M frames or 4 h of motion is more than any take.
FPS_RANGE = (1.0, 1000.0)
MAX_FRAMES = 2_000_000
MAX_SECONDS = 4 * 3600.0
FLOAT32_MAX = float(np.finfo(np.float32).max)  # motions are float32: beyond this a value becomes inf


class MotionFormatError(ValueError):
    """A motion file is missing, unreadable or malformed.

    The message always names the file and the problem, e.g.
    ``walk.npz: key 'poses' has shape (10, 7); expected (T, 156) or (T, 165)``.
    """

    def __init__(self, path: str | os.PathLike, problem: str):
        self.path = str(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


def short(value, width: int = 24) -> str:
    """``repr(value)``, cut to ``width`` characters (a 5,000-digit number in a message is noise)."""
    text = repr(value)
    if len(text) <= width:
        return text
    if isinstance(value, str):
        return f"{value[:width - 10]!r}... ({len(value)} characters)"
    return f"{text[:width - 8]}... ({len(text)} characters)"


def check_fps(path: str | os.PathLike, fps, what: str = "frame rate") -> float:
    """``fps`` as a float in ``FPS_RANGE``; otherwise a MotionFormatError naming ``path``."""
    lo, hi = FPS_RANGE
    if isinstance(fps, bool) or not isinstance(fps, numbers.Real) or not lo <= fps <= hi:  # NaN compares False
        raise MotionFormatError(path, f"{what} {short(fps)} is not a frame rate of {lo:g}-{hi:g} fps")
    return float(fps)


def check_savable(motion, path: str | os.PathLike, skeleton_names: tuple[str, ...], fmt: str) -> None:
    """What a writer refuses before it writes, so that it never writes a file its loader refuses:
    another skeleton, no frames, NaN/inf, a frame rate outside ``FPS_RANGE``. ValueError naming
    ``path``."""
    if motion.skeleton.names != skeleton_names:
        raise ValueError(f"{path}: {fmt} needs a motion on the SMPL22 skeleton")
    if len(motion) < 1:
        raise ValueError(f"{path}: motion {motion.name!r} has no frames; {fmt} files hold at least one")
    if not FPS_RANGE[0] <= float(motion.fps) <= FPS_RANGE[1]:
        raise ValueError(f"{path}: motion {motion.name!r} is at {float(motion.fps):.3g} fps; {fmt} files of the lab "
                         f"are {FPS_RANGE[0]:g}-{FPS_RANGE[1]:g} fps (resample it first: motion.resample(30))")
    if not (motion.rot.isfinite().all() and motion.trans.isfinite().all()):
        raise ValueError(f"{path}: motion {motion.name!r} contains NaN or inf")
