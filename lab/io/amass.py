"""AMASS ``.npz`` files: SMPL(-H/-X) axis-angle poses, translation, shape and frame rate.

An AMASS file holds ``poses`` (T, 156) for SMPL-H (or (T, 165) for SMPL-X) axis-angle
rotations, of which the first 22 × 3 are the body joints (root first, global); ``trans``
(T, 3) the SMPL model-origin translation in metres (Z up); ``betas``; ``gender``; and the
frame rate under ``mocap_framerate`` (older releases) or ``mocap_frame_rate`` (newer).
AMASS files are licence-gated: the lab never ships them, it loads the ones a user brings.
The lab's own samples are written in the same format (with zero hand poses).
"""

from __future__ import annotations

import os
import zipfile
from pathlib import Path

import numpy as np
import torch

from ..geometry.rotations import axis_angle_to_matrix, matrix_to_axis_angle
from ..geometry.skeleton import SMPL22
from ..motion import Motion
from ..utils import atomic_path
from .errors import MotionFormatError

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
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except ValueError as e:
        if "pickle" in str(e).lower():
            raise MotionFormatError(
                path, "contains an object array that would need pickle to load; refusing (unsafe)"
            ) from None
        raise MotionFormatError(path, f"cannot read array: {e}") from None
    except (zipfile.BadZipFile, OSError, EOFError) as e:
        raise MotionFormatError(path, f"corrupt or truncated .npz ({e})") from None


def _require(data: dict, key: str, path) -> np.ndarray:
    if key not in data:
        raise MotionFormatError(path, f"missing key {key!r} (keys present: {', '.join(sorted(data)) or 'none'})")
    return data[key]


def _finite_float(arr: np.ndarray, key: str, path) -> np.ndarray:
    if not np.issubdtype(arr.dtype, np.number):
        raise MotionFormatError(path, f"key {key!r} has dtype {arr.dtype}; expected numbers")
    arr = arr.astype(np.float64)
    # the motion is kept in float32: 1e39 is finite here but inf after the cast, so check that range
    bad = ~np.isfinite(arr) | (np.abs(arr) > np.finfo(np.float32).max)
    if bad.any():
        raise MotionFormatError(path, f"key {key!r} contains NaN or inf in float32 "
                                      f"(first at index {tuple(int(i) for i in np.argwhere(bad)[0])})")
    return arr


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
    fps_key = next((k for k in _FPS_KEYS if k in data), None)
    if fps_key is None:
        raise MotionFormatError(path, f"missing frame rate (neither {' nor '.join(map(repr, _FPS_KEYS))})")
    fps_arr = _finite_float(data[fps_key], fps_key, path)
    if fps_arr.size != 1 or not 0 < fps_arr.item() <= 1000:  # 1e6 fps resampled to 30 would be all memory
        raise MotionFormatError(path, f"key {fps_key!r} must be one frame rate in (0, 1000] fps, got {fps_arr!r}")
    aa = torch.from_numpy(poses[:, : 22 * 3].reshape(-1, 22, 3))
    rot = axis_angle_to_matrix(aa).float()
    pelvis = torch.from_numpy(trans).float() + SMPL22.root_offset
    return Motion(pelvis, rot, float(fps_arr.item()), SMPL22, name if name is not None else path.stem)


def save_amass(motion: Motion, path: str | os.PathLike, gender: str = "neutral",
               betas: np.ndarray | None = None) -> Path:
    """Write ``motion`` as an AMASS-style ``.npz`` (SMPL-H width 156, zero hand poses).

    Writes ``poses``, ``trans`` (model origin = pelvis − ``root_offset``), ``betas`` (16 zeros
    unless given), ``gender`` and both frame-rate keys, so that either reader finds it.
    """
    if motion.skeleton.names != SMPL22.names:
        raise ValueError("save_amass needs a motion on the SMPL22 skeleton")
    path = Path(path)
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
