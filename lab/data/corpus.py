"""The CMU corpus: about four hours of CMU motion capture on SMPL22, split by subject.

    >>> import lab.data
    >>> train = lab.data.load_corpus("train")            # list[Motion] at 30 fps, world frame
    >>> lab.data.corpus_manifest()["clips"][0]["description"]

Source: 70 subjects of the CMU Graphics Lab Motion Capture Database as ASCII FBX (the "Huge FBX
Mocap Library", ``../shared/mocap/cmu_fbx/`` and ``cmu_fbx_more/``, one ``subject_NN.tar.xz``
each; their descriptions in ``cmu_index.csv``, from B. Hahne's index, ``write_index``). ``build_corpus``
reads every clip with ``lab.io.load_fbx`` (retargeted onto SMPL22, pelvis path scaled to
SMPL22's legs, floor at z = 0), resamples it to ``CORPUS_FPS`` (the rate the models train at),
checks it (``check_clip``), labels it from CMU's description (``categorize``), and writes the
kept clips to ``data_samples/cmu/``:

- ``motion.npz``: all frames of all kept clips, back to back. ``quat`` (N, 22, 4) int16 and
  ``trans`` (N, 3) int32 are integers, stored as second differences along each clip's time
  (``_diff`` applied twice; smooth motion makes them small, and deflate then packs a frame in
  ~90 bytes instead of ~540 for float32 6D); ``offsets`` (C + 1,) int64 are the clips' first
  frames. Quaternions are w, x, y, z in units of 1/8192, each frame in the hemisphere of the
  previous one; ``trans`` is the pelvis in units of 0.1 mm. The rounding costs at most 0.02°
  per joint and 0.05 mm.
- ``manifest.json``: per clip: clip, subject, description, category, frames, fps, seconds,
  split; the excluded clips with their reasons; the subjects of each split; the build's settings.

Splits are by **subject**, never by clip: the train, validation and test subjects are disjoint
and the test subjects cover every category (``SPLIT_SUBJECTS``). ``load_corpus`` decodes the
whole corpus in about a second.
"""

from __future__ import annotations

import contextlib
import csv
import functools
import hashlib
import io
import json
import math
import multiprocessing
import os
import re
import tarfile
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm.auto import tqdm

from ..geometry.rotations import matrix_to_quat, quat_to_matrix
from ..geometry.skeleton import SMPL22
from ..io import MotionFormatError
from ..io.fbx import read_fbx, retarget_fbx
from ..motion import Motion
from ..utils import atomic_write
from .splits import SAMPLES_DIR

__all__ = [
    "CORPUS_DIR", "CORPUS_FPS", "SOURCE_DIR", "SOURCE_DIRS", "CATEGORIES", "read_index_text", "write_index",
    "SPLIT_SUBJECTS", "EXCLUDE_WORDS",
    "categorize", "exclusion_reason", "check_clip", "ClipCheck", "cross_split_copies",
    "build_corpus", "load_corpus", "corpus_manifest", "minutes_by", "encode_motions", "decode_motions",
]

REPO = SAMPLES_DIR.parent
CORPUS_DIR = SAMPLES_DIR / "cmu"
INDEX_CSV = CORPUS_DIR / "cmu_index.csv"  # CMU's descriptions of the clips (committed)
SOURCE_DIR = REPO.parent / "shared" / "mocap" / "cmu_fbx"
# every folder of subject archives the corpus is built from (the second: 29 more subjects, mostly
# motion that is not plain walking; ../shared/mocap/README.md)
SOURCE_DIRS = (SOURCE_DIR, REPO.parent / "shared" / "mocap" / "cmu_fbx_more")
CORPUS_FPS = 30.0  # lab.train.TrainConfig.fps
QUAT_UNIT = 8192  # stored quaternion components are integers in units of 1/QUAT_UNIT
TRANS_UNIT = 1e-4  # metres per stored unit of the pelvis position

# Category -> words of CMU's descriptions (first match in this order wins).
CATEGORIES: dict[str, tuple[str, ...]] = {
    "acrobatics": ("cartwheel", "flip", "handstand", "somersault", "roll", "acrobat", "backflip", "break dance",
                   "breakdance", "flip"),
    "dance": ("dance", "salsa", "charleston", "waltz", "lambada", "indian", "bollywood", "swing dancing",
              "twist", "hip hop", "ballet", "tango", "jive", "mambo", "lindy*", "pirouette", "jete"),
    "sport": ("basketball", "dribble", "soccer", "football", "golf", "baseball", "tennis", "boxing", "box",
              "punch", "kick", "martial", "karate", "kung fu", "tai chi", "taichi", "sword", "fencing", "bowling",
              "throw", "catch", "frisbee", "volleyball", "hockey", "swordplay", "judo", "wrestl*", "exercise",
              "stretch", "yoga", "jumping jack", "squat", "push up", "pushup", "sit up", "situp", "lunge",
              "skat*", "ski", "bat", "pitch", "shoot", "toss", "motorcycle", "drive"),
    "jump": ("jump", "hop", "leap", "skip"),
    "run": ("run", "jog", "sprint", "dash"),
    "walk": ("walk", "turn", "step", "stride", "march", "start", "stop", "sneak", "stroll", "navigate",
             "pace", "limp", "stagger", "wander", "tiptoe"),
    "everyday": ("sit", "stand", "pick", "lift", "carry", "reach", "wash", "sweep", "drink", "eat", "wave",
                 "point", "look", "bend", "crouch", "kneel", "lie", "lying", "get up", "getup",
                 "mop", "phone", "talk", "gesture", "salute", "bow", "clap", "open", "close", "push", "pull",
                 "put", "place", "hold", "brush", "comb", "dress", "write", "type", "read", "cook", "idle",
                 "crawl", "fall", "rest", "wait"),
}
# Words that exclude a clip, with the reason recorded in the manifest.
EXCLUDE_WORDS: dict[str, tuple[str, ...]] = {
    "a prop carries or supports the body": ("stool", "ladder", "chair", "bench", "table", "box jump", "onto box",
                                            "heavy box", "heavy object", "object", "bed", "couch",
                                            "sofa", "stepstool", "platform", "bar", "pole", "rope",
                                            "swing on", "playground", "monkey", "horse", "bike", "bicycle",
                                            "wheelchair", "crutch", "cane", "hang", "medium sit", "high sit",
                                            "low sit"),
    "uneven terrain or stairs": ("uneven", "terrain", "stair", "slope", "ramp", "rock", "hill", "obstacle",
                                 "climb*", "up steps", "down steps", "step over", "ledge", "obstacle", "and up",
                                 "and down", "varying height"),
    "swimming": ("swim*",),
    "a person imitating an animal or a character": ("human subject", "nursery rhyme", "bear", "bird", "cat", "chicken",
                                                     "chipmunk", "cow", "dog", "elephant", "mouse", "t-rex",
                                                     "tyrannosaurus", "dinosaur", "snake", "penguin", "squirrel",
                                                     "dragon", "pterosaur", "hummingbird", "whale", "insect", "ant",
                                                     "panda", "hippo", "ghost", "genie", "devil"),
    "two-person contact": ("partner", "with subject", "two subjects", "each other", "pair", "hug", "handshake",
                           "shake hands", "help", "lead", "follow", "push the other", "fight", "duel", "pass ball",
                           "subject #"),
}
# Test and validation subjects (all others train), fixed here so the split never drifts: the test
# subjects cover every category; the validation subjects of the second source (88, 111, 141) were
# added so that choices can be made on runs, dances and acrobatics too. (Subject 77's clips are
# copies of subject 139's, a test subject: ``cross_split_copies`` drops them.)
SPLIT_SUBJECTS: dict[str, tuple[int, ...]] = {"test": (16, 90, 103, 120, 133, 139),
                                               "val": (15, 56, 83, 88, 111, 124, 141)}


def _has(text: str, word: str) -> bool:
    """Does ``text`` hold ``word`` as a word (plural, -ing and -ed forms too)? A word written
    with a trailing ``*`` matches as a prefix ("wrestl*": wrestle, wrestling)."""
    if word.endswith("*"):
        pattern = r"(?<![a-z])" + re.escape(word[:-1])
    else:
        pattern = r"(?<![a-z])" + re.escape(word.strip()) + r"(?:s|es|e?d|[a-z]?ing|[a-z]ed)?(?![a-z])"
    return re.search(pattern, text) is not None


def _words(text: str) -> str:
    """Lower-case text with camelCase split ("SlowWalk" -> "slow walk", "JumpTurn" -> "jump turn")."""
    return re.sub(r"([a-z])([A-Z])", r"\1 \2", text).lower()


def _text(description: str, subject_description: str) -> str:
    # the clip's own words; its subject's theme only where CMU gives the clip none (a theme
    # such as "pushing a box; jumping off a ledge; walks" must not exclude the walks).
    # "clean"/"cleaned" are the converter's notes on the data, not what the person does.
    own = re.sub(r"(?i)\bclean(ed)?\s*(grs)?\b", "", description).strip(" ,")
    return _words(own or subject_description)


def _category_of(text: str) -> str:
    return next((cat for cat, words in CATEGORIES.items() if any(_has(text, w) for w in words)), "other")


def categorize(description: str, subject_description: str = "") -> str:
    """The category of a clip from CMU's description, else its subject's theme, else "other"."""
    cat = _category_of(_text(description, subject_description))
    return _category_of(_words(subject_description)) if cat == "other" else cat


def exclusion_reason(description: str, subject_description: str = "") -> str | None:
    """Why a clip's description rules it out (props, terrain, swimming, two people), or None."""
    text = _text(description, subject_description)
    return next((r for r, words in EXCLUDE_WORDS.items() if any(_has(text, w) for w in words)), None)


@dataclass
class ClipCheck:
    """Measured properties of one converted clip (``check_clip``) and the verdict."""

    seconds: float
    max_pelvis_speed: float     # m/s, over 0.1 s
    head_above_pelvis: float    # fraction of frames with the head above the pelvis
    below_floor: float          # m, 1st percentile of the lowest joint's height (negative: sunk)
    off_floor: float            # m, the most the lowest joint stays above the floor for 1 s
    max_joint_step_deg: float   # largest frame-to-frame change of a local rotation, degrees
    problem: str | None         # None: kept


def check_clip(m: Motion, min_seconds: float = 1.0) -> ClipCheck:
    """Sanity checks for a converted clip; ``problem`` names the first that fails.

    Thresholds (a real clip passes each by a wide margin; a broken conversion or capture fails):
    at least ``min_seconds`` long; the pelvis never moves faster than 12 m/s over 0.1 s (a
    sprinter's top speed; a glitch teleports); no local rotation changes by more than 90° between
    two frames at 30 fps (a flipped joint); the lowest joint's 1st percentile no more than 10 cm
    below the floor (a sunk body); the head above the pelvis in at least 20% of frames (a clip
    that is mostly upside down or lying is not what the lab teaches from); in every second of
    the clip some joint comes within 15 cm of the floor (measured on the kept clips: walking on
    tiptoe 0.09 m, cartwheels 0.14 m; a person on a step, a platform or a prop stays higher).
    """
    p = m.joint_positions()
    k = max(1, round(0.1 * m.fps))
    speed = (m.trans[k:] - m.trans[:-k]).norm(dim=-1) * (m.fps / k) if len(m) > k else torch.zeros(1)
    head_up = float((p[:, SMPL22.index("head"), 2] > p[:, 0, 2]).float().mean())
    low = float(torch.quantile(p[..., 2].amin(-1), 0.01))
    rel = m.rot[1:].transpose(-1, -2) @ m.rot[:-1]
    cos = ((rel.diagonal(dim1=-2, dim2=-1).sum(-1) - 1) / 2).clamp(-1, 1)
    step = math.degrees(float(torch.arccos(cos).max())) if len(m) > 1 else 0.0
    lowest = p[..., 2].amin(-1)
    w = max(1, round(m.fps))
    off = float(lowest.unfold(0, w, 1).amin(-1).max()) if len(m) >= w else float(lowest.min())
    c = ClipCheck(m.duration, float(speed.max()), head_up, low, off, step, None)
    if c.seconds < min_seconds:
        c.problem = f"shorter than {min_seconds:g} s"
    elif c.max_pelvis_speed > 12.0:
        c.problem = f"pelvis jumps ({c.max_pelvis_speed:.1f} m/s)"
    elif c.max_joint_step_deg > 90.0:
        c.problem = f"a joint flips ({c.max_joint_step_deg:.0f}° in one frame)"
    elif c.below_floor < -0.10:
        c.problem = f"sunk below the floor ({c.below_floor:.2f} m)"
    elif c.off_floor > 0.15:
        c.problem = f"off the floor for a second ({c.off_floor:.2f} m up: a step, platform or prop)"
    elif c.head_above_pelvis < 0.2:
        c.problem = f"head above the pelvis in only {100 * c.head_above_pelvis:.0f}% of frames"
    return c


# --- storage ------------------------------------------------------------------------------


def encode_motions(motions: list[Motion]) -> dict[str, np.ndarray]:
    """Motions on SMPL22 -> the arrays of ``motion.npz`` (see the module docstring)."""
    quats, trans, offsets = [], [], [0]
    for m in motions:
        q = matrix_to_quat(m.rot.double())  # (T, 22, 4), w >= 0
        # stay in the previous frame's hemisphere: s_t = s_(t-1) * sign(q_t . q_(t-1))
        flips = torch.where((q[1:] * q[:-1]).sum(-1, keepdim=True) < 0, -1.0, 1.0).to(q.dtype)
        sign = torch.cat([torch.ones_like(flips[:1]), flips]).cumprod(0)
        quats.append(torch.round(q * sign * QUAT_UNIT).to(torch.int16).numpy())
        trans.append(np.round(m.trans.double().numpy() / TRANS_UNIT).astype(np.int32))
        offsets.append(offsets[-1] + len(m))
    off = np.asarray(offsets, np.int64)
    q, t = np.concatenate(quats), np.concatenate(trans)
    return {"quat": _diff(_diff(q, off), off), "trans": _diff(_diff(t, off), off), "offsets": off}


def _diff(x: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Per-clip differences along time, each clip's first row kept (integer arithmetic wraps
    around, and ``_undiff`` wraps back exactly)."""
    d = x.copy()
    d[1:] -= x[:-1]
    d[offsets[:-1]] = x[offsets[:-1]]
    return d


def _undiff(d: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """The inverse of ``_diff``: per-clip cumulative sums of ``d`` (N, ...)."""
    c = np.cumsum(d, axis=0, dtype=d.dtype)
    starts = offsets[:-1]
    before = np.zeros((len(starts),) + d.shape[1:], dtype=d.dtype)
    before[1:] = c[starts[1:] - 1]
    return c - np.repeat(before, np.diff(offsets), axis=0)


def decode_motions(arrays: dict[str, np.ndarray], names: list[str], fps: float) -> list[Motion]:
    """The inverse of ``encode_motions`` (float32 motions named ``names``)."""
    quat, trans = _integers(arrays)
    return _motions(quat, trans, arrays["offsets"], names, fps)


def _integers(arrays: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """``motion.npz``'s second differences -> the quantised frames: quaternions (N, 22, 4) int16
    and pelvis positions (N, 3) int32."""
    off = arrays["offsets"]
    return _undiff(_undiff(arrays["quat"], off), off), _undiff(_undiff(arrays["trans"], off), off)


def _motions(quat: np.ndarray, trans: np.ndarray, offsets: np.ndarray, names: list[str], fps: float) -> list[Motion]:
    """Quantised frames (``_integers``) -> float32 Motions, one per clip between consecutive
    ``offsets``. Each frame's numbers depend on that frame alone, so decoding some clips gives
    the bits of decoding all of them."""
    rot = quat_to_matrix(torch.from_numpy(quat.astype(np.float32)))  # normalises
    trans = torch.from_numpy(trans.astype(np.float64) * TRANS_UNIT).float()
    return [Motion(trans[a:b], rot[a:b], fps, SMPL22, n) for n, a, b in zip(names, offsets[:-1], offsets[1:])]


@functools.lru_cache(maxsize=2)
def _stored_integers(f: Path, mtime_ns: int, size: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The quantised frames of the corpus file ``f`` (``_integers``) and its offsets, read-only.
    Kept per process, keyed on the file's modification time and size (a rebuilt corpus is read
    again): undoing the differences takes longer than the rest of ``load_corpus``, which the
    lab calls several times a notebook."""
    try:
        with np.load(f, allow_pickle=False) as z:
            arrays = {k: z[k] for k in ("quat", "trans", "offsets")}
        quat, trans = _integers(arrays)
    except (OSError, ValueError, KeyError) as e:
        raise MotionFormatError(f, f"not a readable corpus file ({e})") from None
    for a in (quat, trans, arrays["offsets"]):
        a.setflags(write=False)
    return quat, trans, arrays["offsets"]


# --- build -------------------------------------------------------------------------------


def _read_index(path: Path) -> dict[str, dict[str, str]]:
    with open(path, newline="", encoding="utf-8") as f:
        return {r["clip"]: r for r in csv.DictReader(f)}


INDEX_FIELDS = ("clip", "subject", "subject_description", "description")


def read_index_text(path: str | os.PathLike) -> dict[str, dict[str, str]]:
    """B. Hahne's CMU index (``cmu-mocap-index-text.txt``: a line "Subject #N (theme)", then one
    "NN_MM<TAB> description" per clip) -> {clip: the ``INDEX_FIELDS`` row of ``cmu_index.csv``};
    CMU's "Unknown" description is left empty."""
    rows, theme = {}, ""
    for line in Path(path).read_text(encoding="utf-8").splitlines():
        head = re.match(r"^Subject #(\d+) \((.*)\)\s*$", line)
        if head:
            theme = head.group(2)
            continue
        clip = re.match(r"^(\d+_\d+)\t\s*(.*)$", line)
        if clip:
            desc = clip.group(2).strip()
            rows[clip.group(1)] = {"clip": clip.group(1), "subject": str(int(clip.group(1).split("_")[0])),
                                   "subject_description": theme, "description": "" if desc == "Unknown" else desc}
    return rows


def write_index(sources=SOURCE_DIRS, out: str | os.PathLike = INDEX_CSV) -> int:
    """Write ``cmu_index.csv`` (atomically): the index rows (``read_index_text``) of every clip the
    subject archives in ``sources`` hold (their ``clips.csv``), by subject and clip. Returns the
    number of rows."""
    rows = {}
    for src in map(Path, sources):
        index = read_index_text(src / "cmu-mocap-index-text.txt")
        with open(src / "clips.csv", newline="", encoding="utf-8") as f:
            held = [r["clip"] for r in csv.DictReader(f)]
        rows.update({c: index[c] for c in held if c in index})
    buf = io.StringIO()
    w = csv.DictWriter(buf, INDEX_FIELDS, lineterminator="\n")
    w.writeheader()
    for clip in sorted(rows, key=lambda c: tuple(map(int, c.split("_")))):
        w.writerow(rows[clip])
    atomic_write(Path(out), buf.getvalue())
    return len(rows)


def _convert_subject(args) -> list[tuple[str, Motion | None, str | None]]:
    """(clip, motion at CORPUS_FPS or None, error) for every FBX of one subject archive."""
    archive, fps = args
    out = []
    with tarfile.open(archive) as tar:
        members = sorted((m for m in tar.getmembers() if m.name.endswith(".fbx")), key=lambda m: m.name)
        for mem in members:
            clip = Path(mem.name).stem
            try:
                fbx = read_fbx(Path(archive.name) / mem.name, data=tar.extractfile(mem).read())
                m, _ = retarget_fbx(fbx, name=clip)
                out.append((clip, m.resample(fps) if m.fps != fps else m, None))
            except MotionFormatError as e:
                out.append((clip, None, e.problem))
    return out


def _subject_of(clip: str) -> int:
    return int(clip.split("_")[0])


def _archive_subject(archive: Path) -> int:
    return int(archive.name.split("_")[1].split(".")[0])


SPLIT_PRIORITY = ("test", "val", "train")  # of two copies in different splits, the first split's is kept
COPY_TOLERANCE = 1e-2  # two clips whose local rotations agree this closely in every frame are one motion


def cross_split_copies(motions: list[Motion], splits: list[str]) -> dict[int, int]:
    """The clips that copy a clip of another split (the library holds some CMU trials under two
    subject numbers): {index of the copy to drop: index of the clip kept}. Two clips are copies when
    they have the same length and every local rotation matrix entry agrees to ``COPY_TOLERANCE``;
    of a pair, the clip of the split that comes first in ``SPLIT_PRIORITY`` is kept. Copies within
    one split are left (no leak between splits)."""
    by_length: dict[int, list[int]] = {}
    for i, m in enumerate(motions):
        by_length.setdefault(len(m), []).append(i)
    drop = {}
    for group in by_length.values():
        for a in group:
            for b in group:
                if a < b and splits[a] != splits[b] and a not in drop and b not in drop and \
                        float((motions[a].rot - motions[b].rot).abs().max()) < COPY_TOLERANCE:
                    keep, lose = sorted((a, b), key=lambda k: SPLIT_PRIORITY.index(splits[k]))
                    drop[lose] = keep
    return drop


def build_corpus(source: str | os.PathLike | tuple = SOURCE_DIRS, out: str | os.PathLike = CORPUS_DIR, *,
                 fps: float = CORPUS_FPS, subjects: list[int] | None = None, workers: int = 2,
                 index: str | os.PathLike = INDEX_CSV) -> dict:
    """Convert the CMU FBX archives in ``source`` (a folder, or several) into the corpus in
    ``out``; returns the manifest.

    Every clip of every ``subject_NN.tar.xz`` (or of ``subjects`` only) is converted, checked and
    labelled; excluded clips are listed with their reason. The files are written atomically
    (a temporary file renamed into place), so an interrupted build never leaves half a corpus.
    """
    sources = [Path(source)] if isinstance(source, (str, os.PathLike)) else [Path(s) for s in source]
    out = Path(out)
    archives = sorted((a for s in sources for a in s.glob("subject_*.tar.xz")), key=_archive_subject)
    if subjects is not None:
        archives = [a for a in archives if _archive_subject(a) in set(subjects)]
    if not archives:
        raise FileNotFoundError(f"{', '.join(map(str, sources))}: no subject_NN.tar.xz archives "
                                "(see ../shared/mocap/README.md)")
    info = _read_index(Path(index))
    kept, manifest_clips, excluded = [], [], []
    tasks = [(a, fps) for a in archives]
    # "spawn", not fork: forking a process whose torch threads are running can deadlock
    pool = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")) if workers > 1 else None
    with pool or contextlib.nullcontext():
        jobs = pool.map(_convert_subject, tasks) if pool else map(_convert_subject, tasks)
        for results in tqdm(jobs, total=len(archives), desc="subjects", unit="subject"):
            for clip, m, error in results:
                row = info.get(clip, {})
                desc, theme = row.get("description", ""), row.get("subject_description", "")
                reason = error or exclusion_reason(desc, theme)
                if reason is None:
                    reason = check_clip(m).problem
                if reason is not None:
                    excluded.append({"clip": clip, "description": desc, "reason": reason})
                    continue
                kept.append(m)
                manifest_clips.append({"clip": clip, "subject": _subject_of(clip), "description": desc,
                                       "category": categorize(desc, theme), "frames": len(m), "fps": fps,
                                       "seconds": round(m.duration, 3)})
    split_of = {s: name for name, subs in SPLIT_SUBJECTS.items() for s in subs}
    for c in manifest_clips:
        c["split"] = split_of.get(c["subject"], "train")
    copies = cross_split_copies(kept, [c["split"] for c in manifest_clips])
    for i, j in sorted(copies.items()):
        c, original = manifest_clips[i], manifest_clips[j]
        excluded.append({"clip": c["clip"], "description": c["description"],
                         "reason": f"a copy of {original['clip']} ({c['split']} and {original['split']} must not "
                                   "share motion)"})
    kept = [m for i, m in enumerate(kept) if i not in copies]
    manifest_clips = [c for i, c in enumerate(manifest_clips) if i not in copies]
    arrays = encode_motions(kept)
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    manifest = {
        "source": "CMU Graphics Lab Motion Capture Database, via the Huge FBX Mocap Library "
                  f"({', '.join('../shared/mocap/' + s.name for s in sources)})",
        "built_by": "python -m lab.data.corpus (lab.data.build_corpus)",
        "fps": fps, "skeleton": "SMPL22", "motion_sha256": hashlib.sha256(buf.getvalue()).hexdigest(),
        "minutes": round(sum(c["seconds"] for c in manifest_clips) / 60, 2),
        "splits": {name: sorted({c["subject"] for c in manifest_clips if c["split"] == name})
                   for name in ("train", "val", "test")},
        "clips": manifest_clips, "excluded": excluded,
    }
    out.mkdir(parents=True, exist_ok=True)
    files = (("motion.npz", buf.getvalue()), ("manifest.json", (json.dumps(manifest, indent=1) + "\n").encode()))
    for name, payload in files:
        tmp = out / f".{name}.tmp"
        tmp.write_bytes(payload)
        os.replace(tmp, out / name)
    return manifest


# --- load --------------------------------------------------------------------------------


def corpus_manifest(path: str | os.PathLike = CORPUS_DIR) -> dict:
    """The parsed ``manifest.json`` of the corpus in ``path``."""
    f = Path(path) / "manifest.json"
    if not f.is_file():
        raise FileNotFoundError(f"{f}: missing; build the corpus with `make corpus`")
    return json.loads(f.read_text())


def load_corpus(split: str | None = "train", fps: float | None = CORPUS_FPS, *,
                categories: list[str] | None = None, path: str | os.PathLike = CORPUS_DIR) -> list[Motion]:
    """The corpus clips of ``split`` ("train", "val", "test" or None for all) as float32 Motions.

    ``fps``: resample by time to this rate (None or the corpus rate: as stored, 30 fps).
    ``categories``: keep only clips of these categories (``CATEGORIES``, or "other").
    """
    if split not in ("train", "val", "test", None):
        raise ValueError(f"split must be 'train', 'val', 'test' or None, got {split!r}")
    man = corpus_manifest(path)
    f = Path(path) / "motion.npz"
    try:
        st = f.stat()
    except OSError as e:
        raise MotionFormatError(f, f"not a readable corpus file ({e})") from None
    quat, trans, off = _stored_integers(f.resolve(), st.st_mtime_ns, st.st_size)
    clips = man["clips"]
    if len(off) != len(clips) + 1 or off[-1] != len(quat):
        raise MotionFormatError(f, f"holds {len(off) - 1} clips; manifest.json lists {len(clips)}")
    chosen = [i for i, c in enumerate(clips) if (split is None or c["split"] == split)
              and (categories is None or c["category"] in categories)]
    rows = np.concatenate([np.arange(off[i], off[i + 1]) for i in chosen]) if chosen else np.zeros(0, np.int64)
    lengths = np.array([off[i + 1] - off[i] for i in chosen], np.int64)
    keep = _motions(quat[rows], trans[rows], np.concatenate([[0], np.cumsum(lengths)]),
                    [clips[i]["clip"] for i in chosen], float(man["fps"]))
    if fps is not None and fps != float(man["fps"]):
        keep = [m.resample(fps) for m in keep]
    return keep


def minutes_by(manifest: dict, key: str = "category", split: str | None = None) -> Counter:
    """Minutes of motion per ``key`` value ("category", "split", "subject") in ``manifest``."""
    c = Counter()
    for clip in manifest["clips"]:
        if split is None or clip["split"] == split:
            c[clip[key]] += clip["seconds"] / 60
    return c


if __name__ == "__main__":
    write_index()
    man = build_corpus()
    print(f"{len(man['clips'])} clips, {man['minutes']} minutes kept; {len(man['excluded'])} excluded")
