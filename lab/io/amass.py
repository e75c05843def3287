"""AMASS ``.npz`` files: SMPL(-H/-X) axis-angle poses, translation, shape and frame rate.

An AMASS file holds ``poses`` (T, 156) for SMPL-H (or (T, 165) for SMPL-X) axis-angle
rotations, of which the first 22 × 3 are the body joints (root first, global); ``trans``
(T, 3) the SMPL model-origin translation in metres (Z up); ``betas``; ``gender``; and the
frame rate under ``mocap_framerate`` (older releases) or ``mocap_frame_rate`` (newer).
AMASS files are licence-gated: the lab never ships them, it loads the ones a user brings.
The lab's own samples are written in the same format (with zero hand poses).
"""

from __future__ import annotations

import math
import os
import zipfile
from pathlib import Path

import numpy as np
import torch

from ..geometry.rotations import axis_angle_to_matrix, matrix_to_axis_angle
from ..geometry.skeleton import SMPL22
from ..motion import Motion
from ..utils import atomic_path
from .errors import FLOAT32_MAX, MotionFormatError, check_fps, check_savable

__all__ = ["load_amass", "save_amass", "read_npz"]

_FPS_KEYS = ("mocap_framerate", "mocap_frame_rate")
_POSE_WIDTHS = (156, 165)


def read_npz(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Read every array of an ``.npz`` without pickle; errors name the file and the problem."""
    path = Path(path)
    if not path.exists():
        raise MotionFormatError(path, "file not found")
    if not zipfile.is_zipfile(path):
        raise MotionFormatError(path, "not an .npz archive (not a zip file; truncated or another format?)")
    try:
        _check_claimed_sizes(path)
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except ValueError as e:
        if isinstance(e, MotionFormatError):
            raise
        if "pickle" in str(e).lower():
            raise MotionFormatError(
                path, "contains an object array that would need pickle to load; refusing (unsafe)"
            ) from None
        raise MotionFormatError(path, f"cannot read array: {e}") from None
    except (zipfile.BadZipFile, OSError, EOFError) as e:
        raise MotionFormatError(path, f"corrupt or truncated .npz ({e})") from None
    except MemoryError:
        raise MotionFormatError(path, "an array is larger than the memory of this machine; corrupt?") from None


def _check_claimed_sizes(path: Path) -> None:
    """Refuse an array whose header claims more bytes than the archive holds for it (a header
    saying (1e12, 156) would otherwise be a MemoryError, or a 1 TB allocation, before any read)."""
    with zipfile.ZipFile(path) as zf:
        for info in zf.infolist():
            if not info.filename.endswith(".npy"):
                continue
            with zf.open(info) as f:
                try:
                    major, _ = np.lib.format.read_magic(f)
                    read = np.lib.format.read_array_header_1_0 if major == 1 else np.lib.format.read_array_header_2_0
                    shape, _, dtype = read(f)
                except ValueError:
                    continue  # not a plain .npy header: np.load says what is wrong
            claimed = math.prod(shape) * dtype.itemsize
            if not dtype.hasobject and claimed > info.file_size:
                raise MotionFormatError(path, f"key {info.filename[:-4]!r} claims a {shape} {dtype} array "
                                              f"({claimed / 2**30:.3g} GiB) but the file holds {info.file_size} bytes "
                                              "of it; corrupt or not an AMASS file")


def _require(data: dict, key: str, path) -> np.ndarray:
    if key not in data:
        raise MotionFormatError(path, f"missing key {key!r} (keys present: {', '.join(sorted(data)) or 'none'})")
    return data[key]


def _finite_float(arr: np.ndarray, key: str, path) -> np.ndarray:
    if not (np.issubdtype(arr.dtype, np.integer) or np.issubdtype(arr.dtype, np.floating)):
        # complex poses would lose their imaginary part with only a ComplexWarning
        raise MotionFormatError(path, f"key {key!r} has dtype {arr.dtype}; expected real numbers")
    arr = arr.astype(np.float64)
    # the motion is kept in float32: 1e39 is finite here but inf after the cast, so check that range
    bad = ~np.isfinite(arr) | (np.abs(arr) > FLOAT32_MAX)
    if bad.any():
        raise MotionFormatError(path, f"key {key!r} contains NaN or inf in float32 "
                                      f"(first at index {tuple(int(i) for i in np.argwhere(bad)[0])})")
    return arr


def _frame_rate(data: dict, path) -> float:
    """The one frame rate of the file: either key (older and newer releases), both if they agree."""
    rates = {}
    for key in _FPS_KEYS:
        if key in data:
            arr = _finite_float(data[key], key, path)
            if arr.size != 1:
                raise MotionFormatError(path, f"key {key!r} must be one frame rate, got an array of shape {arr.shape}")
            rates[key] = check_fps(path, arr.item(), f"key {key!r}:")
    if not rates:
        raise MotionFormatError(path, f"missing frame rate (neither {' nor '.join(map(repr, _FPS_KEYS))})")
    if len(rates) == 2 and not math.isclose(*rates.values(), rel_tol=1e-6):
        (a, fa), (b, fb) = rates.items()
        raise MotionFormatError(path, f"key {a!r} says {fa:g} fps but {b!r} says {fb:g} fps; which one is right?")
    return next(iter(rates.values()))


def load_amass(path: str | os.PathLike, name: str | None = None) -> Motion:
    """Load an AMASS ``.npz`` as a ``Motion`` on ``SMPL22`` (float32).

    The 22 body-joint rotations are kept (hands and face are dropped). ``Motion.trans`` is the
    pelvis position: AMASS ``trans`` plus ``SMPL22.root_offset`` (see ``lab.geometry.skeleton``). The
    lab's offsets are an approximate mean body, so for a real AMASS file with its own
    ``betas`` the pelvis is placed to within a few centimetres.
    """
    path = Path(path)
    data = read_npz(path)
    poses = _finite_float(_require(data, "poses", path), "poses", path)
    trans = _finite_float(_require(data, "trans", path), "trans", path)
    if poses.ndim != 2 or poses.shape[1] not in _POSE_WIDTHS:
        raise MotionFormatError(path, f"key 'poses' has shape {poses.shape}; expected (T, 156) or (T, 165)")
    if trans.shape != (poses.shape[0], 3):
        raise MotionFormatError(path, f"key 'trans' has shape {trans.shape}; expected "
                                      f"({poses.shape[0]}, 3) to match 'poses'")
    if poses.shape[0] < 1:
        raise MotionFormatError(path, "no frames")
    fps = _frame_rate(data, path)
    aa = torch.from_numpy(poses[:, : 22 * 3].reshape(-1, 22, 3))
    rot = axis_angle_to_matrix(aa).float()
    pelvis = torch.from_numpy(trans).float() + SMPL22.root_offset
    return Motion(pelvis, rot, fps, SMPL22, name if name is not None else path.stem)


def save_amass(motion: Motion, path: str | os.PathLike, gender: str = "neutral",
               betas: np.ndarray | None = None) -> Path:
    """Write ``motion`` as an AMASS-style ``.npz`` (SMPL-H width 156, zero hand poses).

    Writes ``poses``, ``trans`` (model origin = pelvis − ``root_offset``), ``betas`` (16 zeros
    unless given), ``gender`` and both frame-rate keys, so that either reader finds it.
    """
    path = Path(path)
    check_savable(motion, path, SMPL22.names, "AMASS")
    T = len(motion)
    poses = np.zeros((T, 156), dtype=np.float64)
    poses[:, : 22 * 3] = matrix_to_axis_angle(motion.rot.double()).reshape(T, -1).numpy()
    trans = (motion.trans.double() - motion.skeleton.root_offset.double()).numpy()
    final = path if path.suffix == ".npz" else path.with_suffix(path.suffix + ".npz")  # np.savez's naming
    with atomic_path(final) as tmp:
        _write_npz(tmp, poses, trans, betas, gender, motion.fps)
    return final


def _write_npz(path: Path, poses: np.ndarray, trans: np.ndarray, betas, gender: str, fps: float) -> None:
    """The AMASS keys of ``save_amass`` into ``path`` (a name ending in .npz)."""
    np.savez(
        path,
        poses=poses,
        trans=trans,
        betas=np.zeros(16) if betas is None else np.asarray(betas, dtype=np.float64),
        gender=np.array(gender),
        mocap_framerate=np.array(float(fps)),
        mocap_frame_rate=np.array(float(fps)),
    )
