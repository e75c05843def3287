"""A naturalness study, as in the paper's Sec. 4.4.3 and Appendix A.2, that a class can run.

The paper shows raters each clip with the *given* frames painted grey and the *generated*
frames red; ground-truth clips are shown too, as a control, split at random after the first
frame, the first 10 % or the first 50 %. Raters score 1 (unnatural) to 5 (very natural), or
0 if the clip would not play (excluded, like the paper's invalid results). Table 5 reports
mean ± std per model and prefix.

The pieces, in the order a class uses them:

- ``build_study``: a shuffled, **blinded** set of clips (real test clips and rollouts of the
  chosen models from 1-frame / 10 % / 50 % prefixes). Clip ids are random tokens; which model
  and prefix made a clip is in a separate *key* (``key.json``) that raters never need.
  ``Study.save`` / ``Study.load``: ``study.json`` (what raters see), ``key.json``,
  ``clips/<id>.npz`` (AMASS format).
- ``lab.apps.study_app.RatingWidget``: the 3D player for the clip, 0-5 buttons, "next"; every rating is appended
  to the rater's CSV at once.
- ``append_ratings`` / ``read_ratings`` / ``merge_ratings``: the ratings CSV (a marker line with
  format version and study id, then ``rater_id,clip_id,score,timestamp``). Files are only ever
  appended to; bad or foreign files are refused with the file, line and problem.
- ``analyse``: the Table-5-style table (mean±std (n) per model × prefix);
  ``pairwise_tests``: Mann-Whitney U tests between models.
- ``SimulatedRater``: a clearly labelled stand-in for humans (rater ids ``sim-*``) whose scores
  come from a computed plausibility of each clip plus noise, so the pipeline can be shown in
  an executed notebook. Its scores are *not* human results.
"""

from __future__ import annotations

import csv
import fcntl
import hashlib
import io
import json
import math
import os
import random
import re
from collections.abc import Callable, Iterable, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field, replace
from datetime import datetime, timezone
from itertools import combinations
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import torch
from scipy.stats import mannwhitneyu
from tqdm.auto import tqdm

from ..generate import rollout
from ..io import load_amass, save_amass
from ..io.errors import FPS_RANGE, short
from ..motion import Motion
from ..utils import atomic_write
from .metrics import PREFIXES, foot_skating, prefix_frames

__all__ = [
    "PREFIXES", "GROUND_TRUTH", "StudyFormatError", "StudyClip", "KeyEntry", "Study",
    "prefix_frames", "build_study", "zero_velocity", "rollout_generator",
    "Rating", "append_ratings", "read_ratings", "merge_ratings",
    "MergeResult", "Cell", "StudyResults", "analyse", "MannWhitney", "mann_whitney", "pairwise_tests",
    "motion_statistics", "reference_bands", "plausibility", "SimulatedRater", "rated_by", "RATER_ID_RE",
]

GROUND_TRUTH = "ground truth"
STUDY_FORMAT, KEY_FORMAT, FORMAT_VERSION = "perpetual-motion-lab study", "perpetual-motion-lab study key", 1
RATINGS_MARKER = "# perpetual-motion-lab ratings"
RATINGS_VERSION = 1
COLUMNS = ("rater_id", "clip_id", "score", "timestamp")
# ids go into file names, CSV fields and the header line: ASCII only, matched in full (with
# re.match, "$" also matches before a final newline, so "eve\n" would pass)
RATER_ID_RE = re.compile(r"[A-Za-z0-9_.@+-]{1,64}")
_CLIP_RE = re.compile(r"[A-Za-z0-9_-]{1,64}")  # a clip id names clips/<id>.npz: no separators, no ".."
_HEADER_RE = re.compile(r"^# perpetual-motion-lab ratings v(\d+); study=(\S+)$")

# (given prefix, total frames, seed) -> a clip of exactly `total frames` starting with the prefix
Generator = Callable[[Motion, int, int], Motion]


class StudyFormatError(ValueError):
    """A study folder or ratings file is missing, malformed or belongs to another study.

    The message names the file, the line where there is one, and the problem, e.g.
    ``alice.csv, line 7: score '6' is not an integer 0..5``.
    """

    def __init__(self, path: str | os.PathLike, problem: str, line: int | None = None):
        self.path, self.problem, self.line = str(path), problem, line
        where = self.path if line is None else f"{self.path}, line {line}"
        super().__init__(f"{where}: {problem}")


# ============================================================================ the study
@dataclass(frozen=True)
class StudyClip:
    """What a rater may know about a clip: its opaque id, its length and where grey turns red."""

    id: str
    n_frames: int
    given_frames: int


@dataclass(frozen=True)
class KeyEntry:
    """The unblinded truth about a clip, kept in ``key.json``."""

    source: str  # GROUND_TRUTH or a model name
    seed_clip: str  # the test clip it comes from
    prefix: str  # one of PREFIXES
    given_frames: int
    sample: int  # which rollout (or control) of that (source, seed clip, prefix)


@dataclass
class Study:
    """A blinded set of clips to rate. ``clips`` is the shuffled showing order.

    ``key`` maps clip id -> ``KeyEntry``; it is ``None`` when the study was loaded without
    ``key.json`` (what raters get). ``models`` lists the model names in table order.
    """

    study_id: str
    seed: int
    fps: float
    clips: list[StudyClip]
    models: list[str]
    key: dict[str, KeyEntry] | None = None
    folder: Path | None = None
    _motions: dict[str, Motion] = field(default_factory=dict, repr=False)

    @property
    def ids(self) -> list[str]:
        return [c.id for c in self.clips]

    def clip(self, clip_id: str) -> StudyClip:
        for c in self.clips:
            if c.id == clip_id:
                return c
        raise KeyError(f"clip {clip_id!r} is not in study {self.study_id!r}")

    def motion(self, clip_id: str) -> Motion:
        """The clip's motion (loaded from ``clips/<id>.npz`` on first use)."""
        if clip_id not in self._motions:
            self.clip(clip_id)  # a clear error for unknown ids
            if self.folder is None:
                raise ValueError(f"study {self.study_id!r} has no motion for {clip_id!r} and no folder")
            self._motions[clip_id] = load_amass(_clip_path(self.folder, clip_id))
        return self._motions[clip_id]

    def order_for(self, rater_id: str) -> list[str]:
        """This rater's showing order: the clips shuffled by (study seed, rater), so order
        effects (fatigue, anchoring on the first clips) average out over raters."""
        ids = self.ids
        random.Random(f"{self.seed}:{rater_id}").shuffle(ids)
        return ids

    def require_key(self) -> dict[str, KeyEntry]:
        if self.key is None:
            where = self.folder / "key.json" if self.folder else "key.json"
            raise StudyFormatError(where, f"study {self.study_id!r} was loaded without its key; "
                                          "the analysis needs key.json (the instructor keeps it)")
        return self.key

    # --- files ------------------------------------------------------------------------
    def save(self, folder: str | os.PathLike) -> Path:
        """Write ``study.json`` (what raters see), ``key.json`` and ``clips/<id>.npz``."""
        folder = Path(folder)
        (folder / "clips").mkdir(parents=True, exist_ok=True)
        for cid in self.ids:
            save_amass(self.motion(cid), _clip_path(folder, cid))  # each one atomic
        public = {"format": STUDY_FORMAT, "version": FORMAT_VERSION, "study_id": self.study_id,
                  "seed": self.seed, "fps": self.fps, "clips": [asdict(c) for c in self.clips]}
        atomic_write(folder / "study.json", json.dumps(public, indent=1))
        if self.key is not None:
            key = {"format": KEY_FORMAT, "version": FORMAT_VERSION, "study_id": self.study_id,
                   "models": self.models, "key": {cid: asdict(e) for cid, e in self.key.items()}}
            atomic_write(folder / "key.json", json.dumps(key, indent=1))
        self.folder = folder
        return folder

    @classmethod
    def load(cls, folder: str | os.PathLike, with_key: bool = True) -> "Study":
        """Read a study folder; ``with_key=False`` (or a missing key.json) gives a blinded study."""
        folder = Path(folder)
        where = folder / "study.json"
        public = _read_json(where, STUDY_FORMAT)
        try:
            clips = []
            for k, c in enumerate(public["clips"]):
                n = _whole(where, c["n_frames"], f"clip {k}: n_frames", 1)
                given = _whole(where, c["given_frames"], f"clip {k}: given_frames", 1, n)  # grey turns red inside
                clips.append(StudyClip(str(c["id"]), n, given))
            fps = public["fps"]
            if isinstance(fps, bool) or not isinstance(fps, (int, float)) or not FPS_RANGE[0] <= fps <= FPS_RANGE[1]:
                raise StudyFormatError(where, f"fps is {short(fps)}; expected a frame rate of "
                                              f"{FPS_RANGE[0]:g}-{FPS_RANGE[1]:g}")
            study = cls(str(public["study_id"]), _whole(where, public["seed"], "seed", 0), float(fps), clips, [], None,
                        folder)
        except StudyFormatError:
            raise
        except (KeyError, TypeError, ValueError) as e:
            raise StudyFormatError(where, f"malformed study description ({short(e, 120)})") from None
        for c in clips:  # ids name files: "../../outside" must not reach outside the folder
            _clip_path(folder, c.id)
        if len(set(study.ids)) != len(clips):
            raise StudyFormatError(folder / "study.json", "a clip id is listed twice")
        if with_key and (folder / "key.json").exists():
            raw = _read_json(folder / "key.json", KEY_FORMAT)
            if raw.get("study_id") != study.study_id:
                raise StudyFormatError(folder / "key.json", f"key of study {raw.get('study_id')!r}, "
                                                            f"not of {study.study_id!r}")
            try:
                study.models = [str(m) for m in raw["models"]]
                study.key = {cid: KeyEntry(**e) for cid, e in raw["key"].items()}
            except (KeyError, TypeError) as e:
                raise StudyFormatError(folder / "key.json", f"malformed key ({e!r})") from None
            if set(study.key) != set(study.ids):
                raise StudyFormatError(folder / "key.json", "its clip ids do not match study.json")
        return study


def _clip_path(folder: Path, clip_id: str) -> Path:
    """``folder/clips/<clip_id>.npz``, refusing ids that could point anywhere else."""
    if not isinstance(clip_id, str) or not _CLIP_RE.fullmatch(clip_id):
        raise StudyFormatError(folder / "study.json", f"clip id {clip_id!r} is not 1-64 ASCII letters, digits, _ or -")
    return folder / "clips" / f"{clip_id}.npz"


def _whole(path: Path, value, what: str, lo: int, hi: int | None = None) -> int:
    """``value`` if it is a JSON integer in lo..hi (no bound above for None); else a StudyFormatError."""
    if isinstance(value, bool) or not isinstance(value, int) or value < lo or (hi is not None and value > hi):
        bound = f"{lo}..{hi}" if hi is not None else f">= {lo}"
        raise StudyFormatError(path, f"{what} is {short(value)}; expected a whole number {bound}")
    return value


def _read_json(path: Path, fmt: str) -> dict:
    if not path.exists():
        raise StudyFormatError(path, "file not found")
    try:
        data = json.loads(path.read_text())
    except RecursionError:
        raise StudyFormatError(path, "JSON nested too deeply to be a study file") from None
    except (ValueError, UnicodeDecodeError) as e:  # JSONDecodeError, or an integer of more than 4300 digits
        raise StudyFormatError(path, f"not valid JSON ({e})") from None
    if not isinstance(data, dict) or data.get("format") != fmt:
        raise StudyFormatError(path, f"not a {fmt!r} file")
    if data.get("version") != FORMAT_VERSION:
        raise StudyFormatError(path, f"format version {data.get('version')!r}; this lab reads {FORMAT_VERSION}")
    return data


def _token(rng: random.Random, taken: set[str], prefix: str = "c") -> str:
    """A fresh random id such as ``c3fa91b``: random, so it carries no information."""
    while True:
        t = f"{prefix}{rng.getrandbits(28):07x}"
        if t not in taken:
            taken.add(t)
            return t


def _study_digest(seed: int, n_frames: int, plan: list) -> str:
    """``study-`` + 7 hex digits of a hash of the study's design (models, seed clips, prefixes,
    rollout seeds, showing order). Two studies built with the same seed but other models or
    clips get different ids, so a CSV of one is refused by the other; rebuilding the same
    study gives the same id. (Not the motions themselves: their float bits may differ
    across CPUs, and the id should not.)"""
    design = [seed, n_frames, [(src, clip.name, len(clip), p, k, s) for src, clip, p, k, s in plan]]
    return "study-" + hashlib.sha256(json.dumps(design).encode()).hexdigest()[:7]


def build_study(
    seed_clips: Sequence[Motion],
    generators: Mapping[str, Generator],
    n_frames: int = 240,
    prefixes: Sequence[str] = PREFIXES,
    samples: int = 1,
    controls: int = 1,
    seed: int = 0,
    study_id: str | None = None,
) -> Study:
    """Build a blinded, shuffled study.

    For every seed clip (cut to ``n_frames``, or shorter if the clip is), there are
    ``controls`` ground-truth clips, each split at a prefix drawn at random (App. A.2), and for
    every model and prefix ``samples`` rollouts from the clip's first ``prefix_frames`` frames,
    generated to the same length as the ground truth (so length does not give a clip away).

    Args:
        seed_clips: real test clips with distinct, non-empty names, one fps.
        generators: model name -> ``generate(prefix, n_total, seed) -> Motion``
                    (see ``rollout_generator`` and ``zero_velocity``).
        seed:       fixes the prefixes of the controls, the rollout seeds, the order and the ids.
    """

    names = [m.name for m in seed_clips]
    if not seed_clips or any(not n for n in names) or len(set(names)) != len(names):
        raise ValueError(f"build_study needs seed clips with distinct non-empty names, got {names}")
    if len({m.fps for m in seed_clips}) != 1:
        raise ValueError(f"seed clips have different fps {sorted({m.fps for m in seed_clips})}; resample them first")
    for p in prefixes:
        prefix_frames(10, p)  # validates the name
    if GROUND_TRUTH in generators:
        raise ValueError(f"{GROUND_TRUTH!r} is reserved for the real clips")
    if study_id is not None and not RATER_ID_RE.fullmatch(study_id):  # it goes into every CSV's first line
        raise ValueError(f"study id {study_id!r} is not 1-64 ASCII letters, digits or _ . @ + -")
    rng = random.Random(seed)
    plan = []  # (source, clip, prefix, sample, rollout seed)
    for clip in seed_clips:
        if min(n_frames, len(clip)) < 3:
            raise ValueError(f"seed clip {clip.name!r} has {len(clip)} frames; a study clip needs at least 3")
        for k in range(controls):
            plan.append((GROUND_TRUTH, clip, rng.choice(list(prefixes)), k, 0))
        for model in generators:
            for p in prefixes:
                for k in range(samples):
                    plan.append((model, clip, p, k, rng.randrange(2**31)))
    rng.shuffle(plan)
    taken: set[str] = set()
    study_id = study_id or _study_digest(seed, n_frames, plan)
    clips, key, motions = [], {}, {}
    for source, clip, p, k, gen_seed in tqdm(plan, desc="study clips", leave=False):
        L = min(n_frames, len(clip))
        g = prefix_frames(L, p)
        truth = clip[:L]
        if source == GROUND_TRUTH:
            m = truth
        else:
            m = generators[source](truth[:g], L, gen_seed)
            if len(m) != L:
                raise ValueError(f"model {source!r} returned {len(m)} frames for a {L}-frame clip")
        cid = _token(rng, taken)
        clips.append(StudyClip(cid, L, g))
        key[cid] = KeyEntry(source, clip.name, p, g, k)
        motions[cid] = replace(m, name=cid)  # the motion's name must not give it away either
    return Study(study_id, seed, float(seed_clips[0].fps), clips, list(generators), key, None, motions)


def zero_velocity(prefix: Motion, n_total: int, seed: int = 0) -> Motion:
    """The zero-velocity baseline (Martinez et al. 2017): hold the last given pose.

    A classic, surprisingly strong baseline for short-term prediction; over seconds it is
    a statue. ``seed`` is unused (the baseline is deterministic).
    """
    n_new = n_total - len(prefix)
    last = prefix[len(prefix) - 1 :]
    trans = torch.cat([prefix.trans, last.trans.expand(n_new, 3)])
    rot = torch.cat([prefix.rot, last.rot.expand(n_new, *prefix.rot.shape[1:])])
    return replace(prefix, trans=trans, rot=rot)


def rollout_generator(model) -> Generator:
    """Wrap a trained model as a study generator, through ``lab.generate.rollout``.

    ``rollout(model, seed_motion, n_frames, ...)`` returns the given prefix followed by
    ``n_frames`` generated frames, so a clip of ``n_total`` frames asks for
    ``n_total - len(prefix)`` new ones.
    """

    def generate(prefix: Motion, n_total: int, seed: int) -> Motion:
        out = rollout(model, prefix, n_total - len(prefix), n_samples=1, seed=seed)[0]
        if len(out) != n_total:
            raise ValueError(f"rollout returned {len(out)} frames; expected {n_total} "
                             f"({len(prefix)} given + {n_total - len(prefix)} generated)")
        return out

    return generate


# ============================================================================ ratings CSV
@dataclass(frozen=True)
class Rating:
    """One score: 1 (unnatural) .. 5 (very natural), 0 = "could not play" (excluded).

    ``where`` ("file, line n") is filled in by ``read_ratings``; it is not part of equality.
    """

    rater_id: str
    clip_id: str
    score: int
    timestamp: str
    where: str = field(default="", compare=False)

    @staticmethod
    def now() -> str:
        """The current time, ISO 8601 in UTC to the second."""
        return datetime.now(timezone.utc).isoformat(timespec="seconds")


def _check_rating(r: Rating, study: Study) -> str | None:
    """The problem with a rating, or None."""
    if not isinstance(r.rater_id, str) or not RATER_ID_RE.fullmatch(r.rater_id):
        return (f"rater id {short(r.rater_id, 72)} is not 1-64 ASCII letters, digits or _ . @ + - "
                "(no spaces or commas)")
    if r.clip_id not in set(study.ids):
        return f"clip id {short(r.clip_id, 72)} is not in study {study.study_id!r} (ratings for another study?)"
    if isinstance(r.score, bool) or not isinstance(r.score, int) or not 0 <= r.score <= 5:
        return f"score {short(r.score)} is not an integer 0..5"
    try:
        datetime.fromisoformat(r.timestamp)
    except (TypeError, ValueError):
        return f"timestamp {short(r.timestamp, 40)} is not ISO 8601 (e.g. 2024-05-01T14:03:00+00:00)"
    return None


def _header(study: Study) -> str:
    return f"{RATINGS_MARKER} v{RATINGS_VERSION}; study={study.study_id}"


def read_ratings(path: str | os.PathLike, study: Study) -> list[Rating]:
    """Read and check a ratings CSV of ``study``; any problem raises ``StudyFormatError``.

    Each (rater, clip) comes back once: a row repeated with the same score is dropped; two
    different scores for one (rater, clip) in one file are refused with both lines.
    """
    path = Path(path)
    if not path.exists():
        raise StudyFormatError(path, "file not found")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise StudyFormatError(path, "not a UTF-8 text file") from None
    lines = text.splitlines()
    if not lines:
        raise StudyFormatError(path, f"empty file; expected the header {_header(study)!r}", 1)
    m = _HEADER_RE.match(lines[0])
    if not m:
        raise StudyFormatError(path, f"not a ratings file of this lab: line 1 is {lines[0][:60]!r}, "
                                     f"expected {_header(study)!r}", 1)
    if int(m.group(1)) != RATINGS_VERSION:
        raise StudyFormatError(path, f"ratings format v{m.group(1)}; this lab reads v{RATINGS_VERSION}", 1)
    if m.group(2) != study.study_id:
        raise StudyFormatError(path, f"ratings of study {m.group(2)!r}, not of {study.study_id!r} "
                                     "(a file from another study?)", 1)
    reader = csv.reader(lines[1:])
    seen: dict[tuple[str, str], Rating] = {}
    cols = next(reader, None)
    if cols is None or tuple(c.strip() for c in cols) != COLUMNS:
        raise StudyFormatError(path, f"columns are {cols}; expected {','.join(COLUMNS)}", 2)
    out = []
    for row in reader:
        line = reader.line_num + 1  # +1: the marker line was not given to the reader
        if not row:  # a blank line is harmless
            continue
        if len(row) != len(COLUMNS):
            raise StudyFormatError(path, f"{len(row)} fields {row}; expected {len(COLUMNS)} ({','.join(COLUMNS)})",
                                   line)
        rater, clip, score, stamp = (s.strip() for s in row)
        score_int = int(score) if re.fullmatch(r"[0-9]{1,9}", score) else score  # int() of 5,000 digits raises
        r = Rating(rater, clip, score_int, stamp, where=f"{path.name}, line {line}")
        problem = _check_rating(r, study)
        if problem:
            raise StudyFormatError(path, problem, line)
        before = seen.setdefault((r.rater_id, r.clip_id), r)
        if before is r:
            out.append(r)
        elif before.score != r.score:  # a file that holds two scores for one (rater, clip) is damaged
            raise StudyFormatError(path, f"rater {r.rater_id!r} scored clip {r.clip_id!r} {r.score} here but "
                                         f"{before.score} in {before.where}; fix one by hand", line)
        # else: the same score again (an append repeated by hand, a line pasted twice): kept once
    return out


def append_ratings(path: str | os.PathLike, study: Study, ratings: Iterable[Rating]) -> Path:
    """Append ratings to a CSV, creating it (with its header) if needed; never loses a rating.

    Several processes may append to one file at once (two widgets, a notebook and a script):
    the read-check-write runs under an exclusive lock (``fcntl.flock`` on ``.<name>.lock``
    beside the file), and the file is replaced atomically with its old content plus the new
    rows, so a crash or a full disk leaves the previous file, never a truncated one.

    The existing file is checked first (header, study id, every row), so nothing is ever
    added to a foreign or damaged file; the new ratings are checked before anything is written.
    A rater's second, *different* score for a clip is refused (scores are never changed); the
    same score again is not written twice (the call is idempotent).
    """
    path = Path(path)
    ratings = list(ratings)
    for r in ratings:
        problem = _check_rating(r, study)
        if problem:
            raise ValueError(f"{path}: refusing to append {r}: {problem}")
    with _locked(path):
        nonempty = path.exists() and path.stat().st_size > 0
        existing = read_ratings(path, study) if nonempty else []
        new = _new_ratings(path, existing, ratings)
        # an empty file left behind holds nothing, so it gets the header like a new one
        text = path.read_text(encoding="utf-8") if nonempty else _header(study) + "\n" + ",".join(COLUMNS) + "\n"
        if new or not nonempty:
            atomic_write(path, text + ("" if text.endswith("\n") else "\n") + _rows(new))
    return path


def _new_ratings(path: Path, existing: list[Rating], ratings: list[Rating]) -> list[Rating]:
    """The ratings not yet in the file; a *different* score for a scored (rater, clip) is a
    ValueError. A rating is never changed: a second score would make the file one that
    read_ratings and merge_ratings must refuse, so it is refused here, before writing."""
    scored = {(r.rater_id, r.clip_id): r for r in existing}
    new = []
    for r in ratings:
        before = scored.setdefault((r.rater_id, r.clip_id), r)
        if before is r:
            new.append(r)
        elif before.score != r.score:
            where = before.where or "the same batch"
            raise ValueError(f"{path}: refusing to append {r}: rater {r.rater_id!r} already scored clip "
                             f"{r.clip_id!r} {before.score} ({where}); ratings are never changed")
    return new


def _rows(ratings: list[Rating]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    for r in ratings:
        w.writerow([r.rater_id, r.clip_id, r.score, r.timestamp])
    return buf.getvalue()


@contextmanager
def _locked(path: Path):
    """An exclusive ``flock`` on ``.<name>.lock`` next to ``path`` for the ``with`` body. A lock
    file of its own because the CSV itself is replaced (a new inode) on every append."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path.with_name(f".{path.name}.lock"), "a") as lock:
        fcntl.flock(lock.fileno(), fcntl.LOCK_EX)  # released when the file is closed
        yield


@dataclass
class MergeResult:
    ratings: list[Rating]
    duplicates: list[str]  # "rater/clip: a.csv, line 3 = b.csv, line 9", dropped


def merge_ratings(paths: Sequence[str | os.PathLike], study: Study) -> MergeResult:
    """Merge several students' CSVs of one study.

    A rater scores a clip once. The same (rater, clip) twice with the same score (a file
    merged twice, a copied file) is a duplicate: kept once and reported. With different
    scores it is a conflict, refused with both places, since no rule can say which is right.
    """
    seen: dict[tuple[str, str], Rating] = {}
    dups = []
    for p in paths:
        for r in read_ratings(p, study):
            k = (r.rater_id, r.clip_id)
            if k not in seen:
                seen[k] = r
            elif seen[k].score == r.score:
                dups.append(f"{r.rater_id}/{r.clip_id}: {seen[k].where} = {r.where}")
            else:
                raise StudyFormatError(p, f"rater {r.rater_id!r} scored clip {r.clip_id!r} {r.score} here but "
                                          f"{seen[k].score} in {seen[k].where}; fix one by hand")
    return MergeResult(list(seen.values()), dups)


# ============================================================================ analysis
@dataclass(frozen=True)
class Cell:
    mean: float
    std: float  # sample standard deviation (ddof=1); nan for n = 1
    n: int

    def __str__(self) -> str:
        if self.n == 1:
            return f"{self.mean:.2f} (n=1)"
        return f"{self.mean:.2f}±{self.std:.2f} (n={self.n})"


@dataclass(repr=False)
class StudyResults:
    """Table 5 of the paper for one study: rows = sources, columns = prefixes + "all".

    Shown as an HTML table in Jupyter and as Markdown in text (``print``, ``repr``).
    """

    rows: list[str]
    columns: list[str]
    cells: dict[tuple[str, str], Cell]
    scores: dict[tuple[str, str], list[int]]  # the valid scores behind each cell
    n_valid: int
    n_invalid: int
    raters: list[str]

    @property
    def valid_fraction(self) -> float:
        return self.n_valid / max(1, self.n_valid + self.n_invalid)

    def caption(self) -> str:
        sim = sum(r.startswith("sim-") for r in self.raters)
        who = (f"{len(self.raters)} rater" + ("s" if len(self.raters) != 1 else "")
               + (f", {sim} of them SIMULATED (sim-*), not humans" if sim else ""))
        return (f"mean±std (n) of scores 1-5; {who}; {self.n_valid} valid ratings, "
                f"{self.n_invalid} 'could not play' excluded ({100 * self.valid_fraction:.1f}% valid)")

    def _grid(self) -> list[list[str]]:
        return [[r] + [str(self.cells[(r, c)]) if (r, c) in self.cells else "—" for c in self.columns]
                for r in self.rows]

    def to_markdown(self) -> str:
        head = "| model | " + " | ".join(self.columns) + " |"
        sep = "|" + " --- |" * (len(self.columns) + 1)
        body = ["| " + " | ".join(row) + " |" for row in self._grid()]
        return "\n".join([head, sep, *body, "", self.caption()])

    __str__ = __repr__ = to_markdown

    def _repr_html_(self) -> str:
        th = "".join(f"<th>{c}</th>" for c in ["model", *self.columns])
        trs = "".join("<tr>" + "".join(f"<td>{v}</td>" for v in row) + "</tr>" for row in self._grid())
        return f"<table><thead><tr>{th}</tr></thead><tbody>{trs}</tbody></table><p><small>{self.caption()}</small></p>"

    def plot(self, ax=None):
        """Grouped bars: mean ± std per source and prefix (the "all" column left out)."""

        ax = ax or plt.subplots(figsize=(7, 3.5))[1]
        cols = [c for c in self.columns if c != "all"]
        w = 0.8 / len(self.rows)
        for i, r in enumerate(self.rows):
            xs = [j + (i - (len(self.rows) - 1) / 2) * w for j, c in enumerate(cols) if (r, c) in self.cells]
            cs = [self.cells[(r, c)] for c in cols if (r, c) in self.cells]
            ax.bar(xs, [c.mean for c in cs], w, yerr=[0 if c.n < 2 else c.std for c in cs],
                   capsize=3, label=r)
        ax.set_xticks(range(len(cols)), [f"{c} given" for c in cols])
        ax.set_ylim(0, 6.6)  # headroom above 5 (+ error bars) for the legend
        ax.set_yticks(range(6))
        ax.set_ylabel("naturalness score (1-5)")
        ax.legend(fontsize=8, loc="upper center", ncols=len(self.rows), frameon=False)
        return ax


def _cell(scores: list[int]) -> Cell:
    a = np.asarray(scores, dtype=float)
    return Cell(float(a.mean()), float(a.std(ddof=1)) if len(a) > 1 else math.nan, len(a))


def _unique(ratings: Iterable[Rating]) -> list[Rating]:
    """Each (rater, clip) once: a doubled row counts once (n is the number of ratings, not of
    lines); two different scores for one (rater, clip) are a ValueError (merge_ratings says where)."""
    seen: dict[tuple[str, str], Rating] = {}
    for r in ratings:
        before = seen.setdefault((r.rater_id, r.clip_id), r)
        if before.score != r.score:
            raise ValueError(f"rater {r.rater_id!r} scored clip {r.clip_id!r} both {before.score} and {r.score}; "
                             "merge the files with merge_ratings, which names both places")
    return list(seen.values())


def analyse(ratings: Iterable[Rating], study: Study) -> StudyResults:
    """Mean ± std (n) of the valid scores per source and prefix, plus an "all" column.

    Each (rater, clip) counts once, however often it was passed in.
    Scores of 0 ("could not play") are excluded, as in the paper. The ground-truth controls
    have random prefixes, so their "all" column is the paper's single ground-truth number.
    """
    key = study.require_key()
    ratings = _unique(ratings)
    scores: dict[tuple[str, str], list[int]] = {}
    n_invalid = 0
    for r in ratings:
        if r.clip_id not in key:
            raise ValueError(f"rating {r} is for clip {r.clip_id!r}, which is not in study {study.study_id!r}")
        if r.score == 0:
            n_invalid += 1
            continue
        e = key[r.clip_id]
        for col in (e.prefix, "all"):
            scores.setdefault((e.source, col), []).append(r.score)
    used = {p for e in key.values() for p in [e.prefix]}
    columns = [p for p in PREFIXES if p in used] + ["all"]
    rows = [GROUND_TRUTH] + list(study.models)
    cells = {k: _cell(v) for k, v in scores.items()}
    n_valid = sum(len(v) for (s, c), v in scores.items() if c == "all")
    return StudyResults(rows, columns, cells, scores, n_valid, n_invalid, sorted({r.rater_id for r in ratings}))


@dataclass(frozen=True)
class MannWhitney:
    """A two-sided Mann-Whitney U test of "scores of a and b come from the same distribution".

    ``p_superiority`` = P(score_a > score_b) + ½ P(tie) = U / (n_a n_b), an effect size that
    reads directly (0.5 = no difference). ``p_holm``: p adjusted for all pairs (Holm).
    """

    a: str
    b: str
    column: str
    n_a: int
    n_b: int
    U: float
    p: float
    p_superiority: float
    p_holm: float = math.nan

    def __str__(self) -> str:
        return (f"{self.a} vs {self.b} [{self.column}]: U={self.U:.1f}, n={self.n_a}/{self.n_b}, "
                f"P(a>b)={self.p_superiority:.2f}, p={self.p:.3g}, Holm p={self.p_holm:.3g}")


def mann_whitney(x: Sequence[int], y: Sequence[int], a: str = "a", b: str = "b", column: str = "all") -> MannWhitney:
    """Mann-Whitney U, not a t-test: the scores are ordinal (is 4 - 3 the same step as 2 - 1?)
    and bounded, with many ties; the U test uses only their order. scipy corrects for ties."""

    if len(x) == 0 or len(y) == 0:
        raise ValueError(f"Mann-Whitney test {a} vs {b} [{column}] needs scores on both sides")
    res = mannwhitneyu(x, y, alternative="two-sided")
    return MannWhitney(a, b, column, len(x), len(y), float(res.statistic), float(res.pvalue),
                       float(res.statistic) / (len(x) * len(y)))


def pairwise_tests(results: StudyResults, column: str = "all") -> list[MannWhitney]:
    """Mann-Whitney U between every pair of sources (ground truth included) in ``column``,
    with Holm's correction for testing several pairs at once.

    Caveat: one rater scores many clips, so scores are not fully independent; with few raters
    treat the p-values as a guide (a mixed-effects model would be the careful analysis).
    """
    rows = [r for r in results.rows if (r, column) in results.scores]
    tests = [mann_whitney(results.scores[(a, column)], results.scores[(b, column)], a, b, column)
             for a, b in combinations(rows, 2)]
    order = sorted(range(len(tests)), key=lambda i: tests[i].p)
    adjusted, running = [0.0] * len(tests), 0.0
    for rank, i in enumerate(order):  # Holm: step down, keep monotone
        running = max(running, min(1.0, (len(tests) - rank) * tests[i].p))
        adjusted[i] = running
    return [replace(t, p_holm=q) for t, q in zip(tests, adjusted)]


# ============================================================================ simulated rater
STATISTICS = ("joint speed", "joint acceleration", "foot skating")


def motion_statistics(motion: Motion) -> dict[str, float]:
    """Three plausibility statistics of a clip, from its joint positions (Z up):

    - joint speed (m/s): mean over joints and frames; a statue has ~0, an explosion a lot;
    - joint acceleration (m/s²): mean; jitter and pops make it large;
    - foot skating (m/s): ``lab.eval.metrics.foot_skating``, the mean horizontal speed of the feet
      while they touch the ground; real feet barely slide.
    """

    if len(motion) < 3:
        raise ValueError(f"motion {motion.name!r}: statistics need at least 3 frames, got {len(motion)}")
    with torch.no_grad():
        p = motion.joint_positions().double().numpy()
    v = np.diff(p, axis=0) * motion.fps
    a = np.diff(v, axis=0) * motion.fps
    return {"joint speed": float(np.linalg.norm(v, axis=-1).mean()),
            "joint acceleration": float(np.linalg.norm(a, axis=-1).mean()),
            "foot skating": foot_skating(p, motion.fps)}


def reference_bands(motions: Sequence[Motion], window: int, low: float = 5,
                    high: float = 95) -> dict[str, tuple[float, float]]:
    """The [low, high] percentile band of each statistic over windows of real clips
    (``window`` frames, half-overlapping): what real motion of that length looks like."""
    values: dict[str, list[float]] = {s: [] for s in STATISTICS}
    for m in motions:
        for start in range(0, max(1, len(m) - window + 1), max(1, window // 2)):
            for s, v in motion_statistics(m[start : start + window]).items():
                values[s].append(v)
    return {s: (float(np.percentile(v, low)), float(np.percentile(v, high))) for s, v in values.items()}


def plausibility(motion: Motion, bands: Mapping[str, tuple[float, float]]) -> float:
    """exp(-Σ d) in (0, 1], d = how far (in log units) each statistic falls outside the band
    of real motion (0 inside it). 1: looks like real data on all three counts."""
    stats = motion_statistics(motion)
    d = 0.0
    for s, (lo, hi) in bands.items():
        v = max(stats[s], 1e-3)  # a floor so a perfect statue gives a large but finite penalty
        d += max(0.0, math.log(max(lo, 1e-3) / v), math.log(v / max(hi, 1e-3)))
    return math.exp(-d)


class SimulatedRater:
    """A stand-in rater for demonstrations, **not a human**: its id always starts with ``sim-``.

    Score = round(1 + 4 · plausibility(clip) + bias + noise), clipped to 1..5, where
    ``bias`` ~ N(0, bias_sd) is fixed per rater (some people are harsher) and noise ~
    N(0, noise_sd) per clip; with probability ``p_invalid`` the rater reports 0 ("could not
    play"), like the 6.9 % invalid results in the paper. Seeded, so reproducible.
    """

    def __init__(self, name: str, bands: Mapping[str, tuple[float, float]], seed: int = 0,
                 noise_sd: float = 0.7, bias_sd: float = 0.3, p_invalid: float = 0.05):
        self.rater_id = name if name.startswith("sim-") else f"sim-{name}"
        self.bands, self.noise_sd, self.p_invalid = dict(bands), noise_sd, p_invalid
        self.rng = np.random.default_rng(seed)
        self.bias = float(self.rng.normal(0, bias_sd))

    def score(self, motion: Motion) -> int:
        if self.rng.random() < self.p_invalid:
            return 0
        s = 1 + 4 * plausibility(motion, self.bands) + self.bias + self.rng.normal(0, self.noise_sd)
        return int(np.clip(round(s), 1, 5))

    def rate(self, study: Study) -> list[Rating]:
        """Rate every clip, in this rater's own order, time-stamped now."""
        return [Rating(self.rater_id, cid, self.score(study.motion(cid)), Rating.now())
                for cid in study.order_for(self.rater_id)]


# ============================================================================ rating widget
def rated_by(path: Path, study: Study, rater_id: str) -> set[str]:
    """The ids of the clips ``rater_id`` has rated in the CSV at ``path`` (none if it does not exist)."""
    return {r.clip_id for r in read_ratings(path, study) if r.rater_id == rater_id} if path.exists() else set()
