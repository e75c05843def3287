"""The lab's shipped real mocap samples and their fixed train/test split.

``data_samples/<name>.npz`` holds the 15 DeepMimic clips of the pybullet 3.2.7 wheel, retargeted
onto SMPL22 (Z up, ground at z = 0) in the AMASS ``.npz`` layout, each at its own uniform rate
(1 / median DeepMimic frame duration: 60, 30, 24 or 16 fps; see ``manifest.json``). Rebuild with
``python -m lab.data.build_samples``; licences and acknowledgments are in ``data_samples/NOTICE``.

    >>> import lab.data
    >>> lab.data.list_samples()[:3]
    ['walk', 'run', 'jump']
    >>> train = lab.data.load_split("train", fps=30.0)   # list[Motion], 12 clips

The CMU corpus (``load_corpus``, ``lab.data.corpus``) is the training data at scale: about two
hours of CMU motion capture on SMPL22, split by subject into train / val / test.

The test clips (``TEST`` = run, dance_b, spinkick) are held out like the paper's HumanEva and
MPI-Mosh sets; each has a training sibling (walk; dance_a; kick and spin).
"""

from __future__ import annotations

import json

from ..io import load_amass
from ..motion import Motion
from .corpus import CORPUS_DIR, build_corpus, corpus_manifest, load_corpus
from .splits import CLIPS, SAMPLES_DIR, TEST, TRAIN

__all__ = ["SAMPLES_DIR", "TRAIN", "TEST", "list_samples", "load_sample", "load_split", "manifest",
           "CORPUS_DIR", "build_corpus", "load_corpus", "corpus_manifest"]


def manifest() -> dict:
    """The parsed ``data_samples/manifest.json`` (source, sha256, fps, frames, label, split)."""
    path = SAMPLES_DIR / "manifest.json"
    if not path.is_file():
        raise FileNotFoundError(f"{path}: missing; build the samples with `python -m lab.data.build_samples`")
    return json.loads(path.read_text())


def list_samples() -> list[str]:
    """Names of the shipped samples (train then test order as in ``CLIPS``)."""
    return list(CLIPS)


def load_sample(name: str) -> Motion:
    """One shipped sample as a float32 ``Motion`` on SMPL22 at its native uniform rate.

    Raises ``KeyError`` listing the available names for an unknown ``name``.
    """
    if name not in CLIPS:
        raise KeyError(f"no sample named {name!r}; available: {', '.join(CLIPS)}")
    return load_amass(SAMPLES_DIR / f"{name}.npz", name=name)


def load_split(split: str, fps: float | None = 30.0) -> list[Motion]:
    """All clips of ``split`` ("train" or "test"), resampled by time to ``fps`` (None: native)."""
    if split not in ("train", "test"):
        raise ValueError(f"split must be 'train' or 'test', got {split!r}")
    names = TRAIN if split == "train" else TEST
    motions = [load_sample(n) for n in names]
    return motions if fps is None else [m.resample(fps) for m in motions]
