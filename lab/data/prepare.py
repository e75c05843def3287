"""Large motion collections (all of AMASS, all of CMU) as a memory-mapped feature array.

    python -m lab prepare ~/data/AMASS --out prepared/amass          # once; re-running resumes
    python -m lab train --data prepared/amass --out runs/amass.pt     # windows read from disk

    clips = PreparedClips("prepared/amass", split="train")            # for lab.train.train
    x = clips.window(i, start, 32)                                    # (32, 135) float32

``prepare_dataset`` walks ``source`` for motion files:

- an AMASS tree, ``<subset>/<subject>/*_poses.npz`` (the layout AMASS ships; ``*_stageii.npz``
  of the SMPL-X releases too; ``shape.npz`` files are not motions and are passed over), read
  with ``lab.io.load_amass``;
- a folder of ``.bvh`` / ``.fbx`` files at any depth, read with ``lab.io.load_bvh`` /
  ``lab.io.load_fbx`` (retargeted onto SMPL22).

The subset is a file's first folder under ``source`` (``source``'s own name for files less than
two folders deep), the subject its parent folder, except for CMU's file names ``NN_MM.bvh`` whose
subject is ``NN``. Each clip is converted in a worker process (spawned, not forked) exactly as
``lab.train.prepare_clips`` converts an in-memory ``Motion`` (both call ``clip_features``): resampled to ``fps``,
canonicalised at its first frame, turned into (T, 135) features, and (``mirror``) its mirror
image as a second variant. A file that cannot be read is skipped with a one-line reason (the
loader's ``MotionFormatError`` names the problem) and listed in the index; nothing else is lost.

Splits are by **subject** (``subject_split``): CMU subjects (the ``CMU`` subset of AMASS, or
CMU-named BVH/FBX files) keep the lab's corpus split (``lab.data.corpus.SPLIT_SUBJECTS``, so the
lab's held-out CMU test subjects stay held out); any other subject goes to test or validation by a
hash of its name (``test_fraction``, ``val_fraction`` of the subjects on average), so adding files
never moves a subject from one split to another.

Layout of ``out`` and why it survives an interruption:

- ``shards/<key>.npz``: one converted clip, ``features`` (V, T, 135) float32 (V = 2 with the
  mirror, 1 without), ``origin_z`` (V,) float64 (the first-frame pelvis height, which
  ``floor_height`` adds back to feature 2) and ``frames`` (T). ``key`` is a hash of the file's path under ``source``,
  its size and modification time, ``fps`` and ``mirror``: a changed file is converted again.
  ``shards/<key>.failed`` holds the one-line reason a file was skipped (not retried while the
  file is unchanged). Every shard is written to a temporary file and renamed: a shard exists
  complete or not at all, so a re-run converts only the files that have none.
- ``features-<digest>.npy``: every clip's variants back to back, (N, 135) float32, opened with
  ``np.load(mmap_mode="r")`` so training reads only the windows it draws. Written last, from
  the shards, under a new name; then
- ``index.json`` (renamed into place) names that feature file and lists every clip variant:
  ``clip``, ``subject``, ``subset``, ``source``, ``split``, ``variant`` (0 as captured, 1 mirrored),
  ``start``, ``frames`` (rows of the feature array), ``origin_z``; the skipped files with their
  reasons; ``fps``, ``mirror``, the subjects of each split. Older feature files are deleted
  after the rename. A reader that opens ``index.json`` always finds the feature file it names,
  complete, whatever moment a run was interrupted at.

Disk: 40 hours at 30 fps are 4.3 M frames, 2.3 GB of float32 features per variant; the shards
hold the same again (delete ``shards/`` once prepared if disk is short; a re-run then converts
everything again).
"""

from __future__ import annotations

import hashlib
import json
import multiprocessing
import os
import re
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm.auto import tqdm

from ..io import MotionFormatError, load_amass, load_bvh, load_fbx
from ..motion import Motion
from ..motion.canonical import canonicalize
from ..motion.features import floor_height_shift
from ..utils import atomic_path, atomic_write
from .corpus import SPLIT_SUBJECTS

__all__ = ["prepare_dataset", "find_motion_files", "subject_split", "clip_features", "PreparedClips",
           "read_index", "PrepareResult", "FEATURE_DIM", "INDEX_NAME"]

FEATURE_DIM = 135
INDEX_NAME = "index.json"
FORMAT = "lab-prepared-1"
_CMU_NAME = re.compile(r"^(\d+)_\d+")  # CMU clip names: <subject>_<take>


# ----------------------------------------------------------------------------- walking
@dataclass(frozen=True)
class MotionFile:
    path: Path      # absolute
    source: str     # path under the source folder, POSIX separators
    kind: str       # "amass", "bvh" or "fbx"
    subset: str
    subject: str
    clip: str
    cmu: bool       # a CMU subject: keeps the lab's corpus split (``subject_split``)


def _is_motion_file(p: Path) -> str | None:
    name = p.name.lower()
    if name.endswith(("_poses.npz", "_stageii.npz")):
        return "amass"
    if name.endswith(".bvh"):
        return "bvh"
    if name.endswith(".fbx"):
        return "fbx"
    return None


def find_motion_files(source: str | os.PathLike) -> list[MotionFile]:
    """Every motion file under ``source`` (see the module docstring), sorted by path."""
    source = Path(source)
    if not source.is_dir():
        raise FileNotFoundError(f"{source}: not a folder (expected an AMASS tree or a folder of .bvh / .fbx files)")
    out = []
    for root, dirs, files in os.walk(source):
        dirs.sort()
        for f in sorted(files):
            p = Path(root) / f
            kind = _is_motion_file(p)
            if kind is None:
                continue
            rel = p.relative_to(source)
            parts = rel.parts
            subset = parts[0] if len(parts) >= 3 else source.name
            subject = parts[-2] if len(parts) >= 2 else source.name
            clip = re.sub(r"_(poses|stageii)$", "", p.stem)
            m = _CMU_NAME.match(clip)
            cmu = subset.upper() == "CMU" and subject.isdigit()
            if kind != "amass" and m:
                subject, cmu = str(int(m.group(1))), True
            out.append(MotionFile(p, rel.as_posix(), kind, subset, subject, clip, cmu))
    return out


def subject_split(subset: str, subject: str, val_fraction: float = 0.05, test_fraction: float = 0.05,
                  cmu: bool = False) -> str:
    """"train", "val" or "test" for one subject (see the module docstring).

    A CMU subject (``cmu``: AMASS's "CMU" subset, or CMU-named BVH/FBX files; ``subject`` its
    number) follows ``lab.data.corpus.SPLIT_SUBJECTS`` (the others of CMU train); any other
    subject's split is fixed by the first 8 bytes of sha1("subset/subject") read as a number h in
    [0, 1): test if h < test_fraction, val if h < test_fraction + val_fraction, else train.
    """
    if cmu:
        n = int(subject)
        return next((name for name, subs in SPLIT_SUBJECTS.items() if n in subs), "train")
    h = int(hashlib.sha1(f"{subset}/{subject}".encode()).hexdigest()[:16], 16) / 2**64
    if h < test_fraction:
        return "test"
    if h < test_fraction + val_fraction:
        return "val"
    return "train"


# -------------------------------------------------------------------------- converting
def clip_features(motion: Motion, fps: float = 30.0, mirror: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """One motion -> (features (V, T, 135) float32, origin_z (V,) float64), V = 2 with ``mirror``.

    The one conversion of the lab (``lab.train.prepare_clips`` calls it too): float32, resampled to
    ``fps``, canonicalised at the first frame; variant 1 is the mirror image. ``origin_z`` is the
    first-frame pelvis height that ``floor_height`` adds to feature 2 (metres).
    """
    m = motion.to(torch.float32)
    if m.fps != fps:
        m = m.resample(fps)
    feats, oz = [], []
    for v in ([m, m.mirror()] if mirror else [m]):
        c, frame = canonicalize(v)
        feats.append(c.to_features().float().numpy())
        oz.append(float(frame.origin[2]))
    return np.stack(feats), np.asarray(oz, dtype=np.float64)


def _load(f: MotionFile) -> Motion:
    if f.kind == "amass":
        return load_amass(f.path, name=f.clip)
    return (load_bvh if f.kind == "bvh" else load_fbx)(f.path)


def _convert(task: tuple[MotionFile, Path, float, bool]) -> tuple[str, str | None]:
    """Worker: convert one file into its shard (or its ``.failed`` note); (source, reason or None)."""
    f, shard, fps, mirror = task
    try:
        feats, oz = clip_features(_load(f), fps, mirror)
        if feats.shape[1] < 2:
            raise MotionFormatError(f.path, f"only {feats.shape[1]} frame(s) at {fps:g} fps; a clip needs 2")
        if not np.isfinite(feats).all():
            raise MotionFormatError(f.path, "the converted features contain NaN or inf")
    except MotionFormatError as e:
        reason = e.problem
    except Exception as e:  # a loader's bug on odd input must not lose the other files
        reason = f"unexpected {type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}".rstrip(": ")
    else:
        with atomic_path(shard) as tmp:
            np.savez(tmp, features=feats, origin_z=oz, frames=np.int64(feats.shape[1]))
        return f.source, None
    atomic_write(shard.with_suffix(".failed"), reason + "\n")
    return f.source, reason


def _shard_key(f: MotionFile, fps: float, mirror: bool) -> str:
    st = f.path.stat()
    text = f"{FORMAT}\0{f.source}\0{st.st_size}\0{st.st_mtime_ns}\0{fps!r}\0{mirror}"
    return hashlib.sha1(text.encode()).hexdigest()[:24]


# ---------------------------------------------------------------------------- preparing
@dataclass
class PrepareResult:
    index: dict
    converted: int      # files converted by this run
    reused: int         # files whose shard (or failure note) an earlier run left
    failed: list[tuple[str, str]]  # (source path, reason), this run's and earlier ones'


def read_index(path: str | os.PathLike) -> dict:
    """The parsed ``index.json`` of a prepared folder; errors name the file."""
    f = Path(path) / INDEX_NAME
    if not f.is_file():
        raise FileNotFoundError(f"{f}: missing; prepare the folder with `python -m lab prepare SOURCE --out {path}`")
    try:
        index = json.loads(f.read_text())
    except (OSError, ValueError) as e:
        raise MotionFormatError(f, f"not a readable index ({e})") from None
    if not isinstance(index, dict) or index.get("format") != FORMAT:
        raise MotionFormatError(f, "not a prepared-data index "
                                   f"(format {index.get('format') if isinstance(index, dict) else None!r}, "
                                   f"expected {FORMAT!r})")
    return index


def prepare_dataset(source: str | os.PathLike, out: str | os.PathLike, *, fps: float = 30.0, mirror: bool = True,
                    workers: int = 2, val_fraction: float = 0.05, test_fraction: float = 0.05,
                    progress: bool = True, log=print) -> PrepareResult:
    """Convert every motion file under ``source`` into the prepared folder ``out`` (module docstring).

    ``workers`` > 1 converts in that many spawned processes (1: in this process). ``log`` gets
    one line per skipped file (``"skipped <path>: <reason>"``). Re-running with the same settings
    converts only new or changed files and rewrites the feature array only if the set of clips
    changed. Raises FileNotFoundError if ``source`` holds no motion files, ValueError if none converts.
    """
    source, out = Path(source), Path(out)
    files = find_motion_files(source)
    if not files:
        raise FileNotFoundError(f"{source}: no motion files "
                                "(*_poses.npz, *_stageii.npz, .bvh or .fbx) in it or below it")
    shards = out / "shards"
    shards.mkdir(parents=True, exist_ok=True)
    keys = [_shard_key(f, fps, mirror) for f in files]
    todo = [(f, shards / f"{k}.npz", fps, mirror) for f, k in zip(files, keys)
            if not (shards / f"{k}.npz").is_file() and not (shards / f"{k}.failed").is_file()]
    reasons: dict[str, str] = {}
    bar = tqdm(total=len(todo), desc="prepare", unit="file", disable=not progress or not todo)
    if workers > 1 and len(todo) > 1:
        # "spawn", not fork: forking a process whose torch threads are running can deadlock
        with ProcessPoolExecutor(min(workers, len(todo)), mp_context=multiprocessing.get_context("spawn"),
                                 initializer=torch.set_num_threads, initargs=(1,)) as pool:
            for job in as_completed([pool.submit(_convert, t) for t in todo]):
                src, reason = job.result()
                if reason is not None:
                    reasons[src] = reason
                bar.update()
    else:
        for t in todo:
            src, reason = _convert(t)
            if reason is not None:
                reasons[src] = reason
            bar.update()
    bar.close()

    clips, failed = [], []
    start = 0
    for f, k in zip(files, keys):
        note = shards / f"{k}.failed"
        if note.is_file():
            failed.append((f.source, reasons.get(f.source) or note.read_text().strip()))
            continue
        with np.load(shards / f"{k}.npz", allow_pickle=False) as z:  # reads only the small members
            oz, T = z["origin_z"], int(z["frames"])
        n_var = len(oz)
        split = subject_split(f.subset, f.subject, val_fraction, test_fraction, f.cmu)
        for v in range(n_var):
            clips.append({"clip": f.clip, "subject": f.subject, "subset": f.subset, "source": f.source, "split": split,
                          "variant": v, "start": start, "frames": int(T), "origin_z": float(oz[v]), "shard": k})
            start += int(T)
    for src, reason in failed:
        log(f"skipped {src}: {reason}")
    if not clips:
        raise ValueError(f"{source}: none of the {len(files)} motion files could be converted")

    # the feature file's name is a digest of its contents' recipe (which shards, in which order)
    digest = hashlib.sha1("\n".join(f"{c['shard']}/{c['variant']}" for c in clips).encode()).hexdigest()[:16]
    feat_name = f"features-{digest}.npy"
    old = _existing_index(out)
    if old is None or old.get("features") != feat_name or not (out / feat_name).is_file():
        with atomic_path(out / feat_name) as tmp:
            arr = np.lib.format.open_memmap(tmp, mode="w+", dtype=np.float32, shape=(start, FEATURE_DIM))
            for c in clips:
                if c["variant"] == 0:
                    with np.load(shards / f"{c['shard']}.npz", allow_pickle=False) as z:
                        feats = z["features"]
                    arr[c["start"] : c["start"] + feats.shape[0] * feats.shape[1]] = feats.reshape(-1, FEATURE_DIM)
            arr.flush()
            del arr
    index = {
        "format": FORMAT, "features": feat_name, "frames": start, "feature_dim": FEATURE_DIM, "fps": fps,
        "mirror": mirror, "source": str(source), "files": len(files),
        "splits": {s: sorted({f"{c['subset']}/{c['subject']}" for c in clips if c["split"] == s})
                   for s in ("train", "val", "test")},
        "clips": clips, "failed": [{"source": s, "reason": r} for s, r in failed],
    }
    atomic_write(out / INDEX_NAME, json.dumps(index, indent=0) + "\n")
    for p in out.glob("features-*.npy"):  # older feature files, no longer named by the index
        if p.name != feat_name:
            p.unlink(missing_ok=True)
    return PrepareResult(index, len(todo), len(files) - len(todo), failed)


def _existing_index(out: Path) -> dict | None:
    try:
        return read_index(out)
    except (FileNotFoundError, MotionFormatError):
        return None


# ------------------------------------------------------------------------------ reading
class PreparedClips:
    """The clips of one split of a prepared folder, read from the memory-mapped feature array.

    ``lab.train.train`` and ``lab.train.sample_batch`` take it where they take a list of (T, 135)
    tensors: ``len(clips)`` clips, ``clips.lengths[i]`` frames each (``window_counts``: the
    windows of a length each holds, kept per length), ``clips.window(i, start, n)``
    a (n, 135) float32 copy of frames start..start+n-1 of clip i (the only rows read from disk),
    ``clips[i]`` a whole clip. Clip order is the index's (by source path, each file's variant 0
    then its mirror), so a run is reproducible from the folder alone.

    split: "train", "val", "test" or None (every clip). mirror: include the mirror images (the
    folder must hold them). floor_height: feature 2 is the pelvis height above the floor
    instead of relative to the first frame (``lab.motion.features``; pass the config's
    ``floor_height`` of the model that trains on it).
    """

    def __init__(self, path: str | os.PathLike, split: str | None = "train", mirror: bool = True,
                 floor_height: bool = False):
        if split not in ("train", "val", "test", None):
            raise ValueError(f"split must be 'train', 'val', 'test' or None, got {split!r}")
        self.path = Path(path)
        index = read_index(self.path)
        if mirror and not index["mirror"]:
            raise ValueError(f"{self.path}: prepared without mirror images; train without them (mirror=False, "
                             f"`train --no-mirror`) or prepare again without --no-mirror")
        f = self.path / index["features"]
        try:
            self.features = np.load(f, mmap_mode="r", allow_pickle=False)
        except (OSError, ValueError) as e:
            raise MotionFormatError(f, f"not a readable feature array ({e})") from None
        if self.features.shape != (index["frames"], FEATURE_DIM) or self.features.dtype != np.float32:
            raise MotionFormatError(f, f"holds {self.features.dtype} {self.features.shape}; the index expects "
                                       f"float32 ({index['frames']}, {FEATURE_DIM})")
        self.entries = [c for c in index["clips"] if (split is None or c["split"] == split)
                        and (mirror or c["variant"] == 0)]
        if not self.entries:
            raise ValueError(f"{self.path}: no clips in split {split!r} (subjects per split: "
                             f"{ {s: len(v) for s, v in index['splits'].items()} })")
        self.fps, self.split, self.mirror, self.floor_height = float(index["fps"]), split, mirror, floor_height
        self.starts = [c["start"] for c in self.entries]
        self.lengths = [c["frames"] for c in self.entries]
        self.origin_z = [c["origin_z"] for c in self.entries]
        self._counts: dict[int, torch.Tensor] = {}

    def window_counts(self, seq_len: int) -> torch.Tensor:
        """(len(self),) float64: how many windows of ``seq_len`` frames each clip holds (frames -
        seq_len + 1, <= 0 for a shorter clip), as ``lab.train.sample_batch`` weighs the clips."""
        if seq_len not in self._counts:
            self._counts[seq_len] = torch.tensor([n - seq_len + 1 for n in self.lengths], dtype=torch.float64)
        return self._counts[seq_len]

    def __len__(self) -> int:
        return len(self.entries)

    @property
    def frames(self) -> int:
        return sum(self.lengths)

    def window(self, i: int, start: int, n: int) -> torch.Tensor:
        """Frames start..start+n-1 of clip i, (n, 135) float32 (a copy)."""
        if not (0 <= start and start + n <= self.lengths[i]):
            raise IndexError(f"window {start}..{start + n - 1} outside clip {i} ({self.lengths[i]} frames)")
        a = self.starts[i] + start
        x = torch.from_numpy(np.array(self.features[a : a + n]))
        floor_height_shift(x, self.origin_z[i], self.floor_height)
        return x

    def __getitem__(self, i: int) -> torch.Tensor:
        if not -len(self) <= i < len(self):
            raise IndexError(f"clip {i} of {len(self)}")
        i = i % len(self)
        return self.window(i, 0, self.lengths[i])

    def __repr__(self) -> str:
        return (f"PreparedClips({str(self.path)!r}, split={self.split!r}: {len(self)} clips, {self.frames} frames "
                f"at {self.fps:g} fps)")
