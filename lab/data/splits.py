"""The shipped samples: names, labels and the fixed train/test split (no heavy imports)."""

from __future__ import annotations

from pathlib import Path

__all__ = ["SAMPLES_DIR", "CLIPS", "TRAIN", "TEST"]

# The repository's data_samples/ folder (the package is installed editable from the repo).
SAMPLES_DIR = Path(__file__).resolve().parents[2] / "data_samples"

# name -> (motion label, short description). Test clips are in TEST.
CLIPS: dict[str, tuple[str, str]] = {
    "walk": ("walk", "a walking gait cycle"),
    "run": ("run", "a running gait cycle"),
    "jump": ("jump", "a jump forward"),
    "kick": ("kick", "a kick with the right leg"),
    "punch": ("punch", "punches, mostly with the right arm"),
    "spin": ("spin", "a spinning jump, the body horizontal in mid-air"),
    "spinkick": ("kick", "a spinning kick, the leg swung high"),
    "backflip": ("flip", "a standing backflip"),
    "cartwheel": ("cartwheel", "a cartwheel"),
    "crawl": ("crawl", "crawling low on hands and knees"),
    "dance_a": ("dance", "a dance sequence"),
    "dance_b": ("dance", "a second dance sequence"),
    "getup_facedown": ("get up", "getting up from lying face down"),
    "getup_faceup": ("get up", "getting up from lying face up"),
    "roll": ("roll", "a forward roll"),
}
# Held out like the paper's HumanEva / MPI-Mosh test sets; each has a training sibling
# (run ~ walk, dance_b ~ dance_a, spinkick ~ kick and spin).
TEST: tuple[str, ...] = ("run", "dance_b", "spinkick")
TRAIN: tuple[str, ...] = tuple(n for n in CLIPS if n not in TEST)
