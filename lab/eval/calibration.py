"""Where the plausibility thresholds come from: the distribution of real validation motion.

Every threshold of ``lab.eval.plausibility.THRESHOLDS`` follows from a quantile of the figures
that real motion of the CMU corpus's validation split gives its measure, by the margin its rule
(``RULES``) adds: a "<=" measure passes up to a multiple of its 90th percentile, a ">=" measure
down to its 10th percentile less a margin. So about one real validation clip in ten sits near
its threshold and a few may fail it, while motion several times as far from the corpus's
median as real motion goes (a foot-skating figure four times the median) fails. The worst real
clip plays no part. The figures are:

    clips    every per-clip measure of ``assess`` on each clip of >= ``CALIBRATION_MIN_S`` (10 s)
    60s      frozen_s, spread_m and loop on 60-s windows of all the split's clips played back
             to back (``concatenate``)
    300s     speed_w1 and stature_w1 on 300-s windows of the same, 60 s apart

``calibrate()`` reads the validation split only (choices are made on the validation subjects;
the test subjects are for scoring, and ``tests/test_plausibility.py`` scores them) and records,
per measure, the median, 10th and 90th percentile of its figures, the same per category of the
corpus manifest (clips only: a window mixes activities), and the threshold the rule derives;
``python -m lab.eval.calibration --write`` writes that, and every figure, to
``lab/eval/plausibility_calibration.json``.

The activity classifier's vote weights (``lab.eval.benchmark.VOTE_EXPONENT``) are chosen here too,
on the same split: ``vote_exponent_figures`` names the one-minute bins of the validation clips
grouped by category (one block per category) with each candidate exponent, and the shipped one
names the most of them right while keeping the walking minutes "walk"
(``python -m lab.eval.calibration --vote-exponent`` prints the table).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import torch

from ..data import corpus_manifest, load_corpus
from ..geometry.skeleton import SMPL22
from ..motion import Motion
from ..utils import atomic_write
from .benchmark import VOTE_EXPONENT, build_classifier, minute_categories, vote_weights
from .plausibility import (
    LONG_S,
    RULES,
    SPEED_LONG_S,
    THRESHOLDS,
    Reference,
    Threshold,
    assess,
    check_motion,
    corpus_reference,
    long_measure_functions,
)

__all__ = [
    "CALIBRATION_JSON", "CALIBRATION_MIN_S", "WINDOWS", "WINDOW_MEASURES", "concatenate", "windows",
    "calibration_figures", "rule_figures", "rule_quantile", "rule_threshold", "calibrate", "VOTE_EXPONENTS",
    "WALK_KEPT_MIN", "vote_exponent_figures", "chosen_vote_exponent", "main",
]

CALIBRATION_JSON = Path(__file__).with_name("plausibility_calibration.json")
CALIBRATION_MIN_S = 10.0  # clips of at least this long calibrate the per-clip measures
WINDOWS = {"60s": (LONG_S, LONG_S), "300s": (SPEED_LONG_S, 60.0)}  # kind -> (length, stride) in s
WINDOW_MEASURES = {"60s": ("frozen_s", "spread_m", "loop"), "300s": ("speed_w1", "stature_w1")}
VOTE_EXPONENTS = (0.0, 0.25, 0.5, 0.75)  # the candidates ``vote_exponent_figures`` compares
WALK_KEPT_MIN = 0.8  # a vote exponent must keep at least this fraction of walking minutes "walk"


def concatenate(motions: list[Motion], name: str = "") -> Motion:
    """Clips played back to back (same fps, SMPL22): each clip is moved horizontally so that it
    starts where the previous one ended (no jump of the pelvis); its height and heading are kept.
    The pose still changes abruptly at each seam (one frame)."""
    if not motions:
        raise ValueError("concatenate needs at least one motion")
    fps = motions[0].fps
    if any(m.fps != fps for m in motions):
        raise ValueError(f"concatenate: clips at different rates {sorted({m.fps for m in motions})}")
    trans, rot, end = [], [], None
    for m in motions:
        check_motion(m, 1, "concatenate")
        t = m.trans.double().clone()
        if end is not None:
            t[:, :2] += end - t[0, :2]
        end = t[-1, :2]
        trans.append(t)
        rot.append(m.rot.double())
    return Motion(torch.cat(trans).to(motions[0].trans.dtype), torch.cat(rot).to(motions[0].rot.dtype), fps,
                  SMPL22, name)


def windows(motion: Motion, seconds: float, stride_s: float) -> list[Motion]:
    """Windows of ``motion`` lasting ``seconds`` (round(seconds · fps) + 1 frames), starting every
    ``stride_s`` seconds; named "<name> <start>-<end> s"."""
    w, step = int(round(seconds * motion.fps)), int(round(stride_s * motion.fps))
    out = []
    for a in range(0, len(motion) - w, step):
        seg = motion[a : a + w + 1]
        seg.name = f"{motion.name} {a / motion.fps:.0f}-{(a + w) / motion.fps:.0f} s"
        out.append(seg)
    return out


def calibration_figures(split: str, reference: Reference | None = None) -> dict[str, dict[str, dict[str, float]]]:
    """The real-data figures of ``split`` of the CMU corpus ("val", which ``calibrate`` reads; "test",
    which only the tests read, to score clips of people no threshold was chosen on):

        {"clips": {clip: {measure: value}}      every measure that applies, clips >= 10 s
         "60s":   {window: {measure: value}}    frozen_s, spread_m, loop on 60-s windows
         "300s":  {window: {measure: value}}}   speed_w1, stature_w1 on 300-s windows, 60 s apart

    of all the split's clips played back to back (``concatenate``, in the corpus's order).
    """
    if split not in ("val", "test"):
        raise ValueError(f"calibration_figures: split must be 'val' or 'test', got {split!r}")
    ref = corpus_reference() if reference is None else reference
    clips = load_corpus(split, fps=ref.fps)
    out: dict[str, dict[str, dict[str, float]]] = {"clips": {}}
    for m in clips:
        if m.duration >= CALIBRATION_MIN_S:
            v = assess(m, ref)
            out["clips"][m.name] = {n: r.value for n, r in v.measures.items() if r.applies and n != "finite"}
    whole = concatenate(clips, split)
    funcs = long_measure_functions(ref)
    for kind, (seconds, stride) in WINDOWS.items():
        out[kind] = {w.name: {n: float(funcs[n](w)) for n in WINDOW_MEASURES[kind]}
                     for w in windows(whole, seconds, stride)}
    return out


def _round_out(x: float, op: str) -> float:
    """``x`` rounded to 2 significant digits, away from the passing side's boundary (looser)."""
    if x == 0:
        return 0.0
    e = 10.0 ** (math.floor(math.log10(abs(x))) - 1)
    return float(round((math.ceil(x / e - 1e-9) if op == "<=" else math.floor(x / e + 1e-9)) * e, 12))


def rule_figures(name: str, figures: dict[str, dict[str, dict[str, float]]]) -> list[tuple[float, str]]:
    """(value, label) of every figure of measure ``name`` in ``figures`` (``calibration_figures``)
    over the sources its rule names, clips before windows."""
    vals = [(v[name], label) for kind in RULES[name].sources for label, v in figures[kind].items() if name in v]
    if not vals:
        raise ValueError(f"no figure of {name} to calibrate on")
    return vals


def rule_quantile(name: str, figures: dict[str, dict[str, dict[str, float]]]) -> float:
    """The quantile of measure ``name``'s figures that its rule starts from (``RULES[name].percentile``,
    linearly interpolated as ``numpy.percentile``)."""
    return float(np.percentile([v for v, _ in rule_figures(name, figures)], RULES[name].percentile))


def rule_threshold(name: str, q: float) -> float:
    """The threshold ``RULES`` gives measure ``name`` from its quantile figure ``q`` (``rule_quantile``),
    rounded outwards to 2 significant digits."""
    r = RULES[name]
    x = {"plus": q + r.a, "times": q * r.a, "over": q / r.a}[r.how]
    return _round_out(x, THRESHOLDS[name].op)


def _summary(values: list[float]) -> dict[str, float]:
    x = np.asarray(values, dtype=np.float64)
    return {"n": int(len(x)), "median": float(np.median(x)), "p10": float(np.percentile(x, 10)),
            "p90": float(np.percentile(x, 90))}


def calibrate(reference: Reference | None = None, write: bool = False) -> dict:
    """Recompute the real-data figures of the validation split and the thresholds ``RULES``
    derives from them.

    Returns {"reference": the corpus reference's figures, "thresholds": {measure: {"op", "rule",
    "n", "median", "p10", "p90" (over the rule's sources pooled), "by_category": {category:
    {"n", "median", "p10", "p90"}} (the measure's figures on clips of that manifest category; none
    for a measure of windows alone), "threshold" (the rule's), "stored" (``THRESHOLDS``'s), "fails"
    (the validation figures that fail the rule's threshold: labels)}}, "figures": {"val": ...}
    (``calibration_figures``)}. ``write=True`` also writes it to ``CALIBRATION_JSON``.
    """
    ref = corpus_reference() if reference is None else reference
    val = calibration_figures("val", ref)
    category = {c["clip"]: c["category"] for c in corpus_manifest()["clips"]}
    rows = {}
    for name, th in THRESHOLDS.items():
        if name == "finite":
            continue
        r = RULES[name]
        figs = rule_figures(name, val)
        value = rule_threshold(name, rule_quantile(name, val))
        rule = Threshold(name, th.op, value, th.unit, th.why)
        per: dict[str, list[float]] = {}
        if "clips" in r.sources:
            for clip, v in val["clips"].items():
                per.setdefault(category[clip], []).append(v[name])
        rows[name] = {"op": th.op, "rule": r.text(), **_summary([v for v, _ in figs]),
                      "by_category": {c: _summary(x) for c, x in sorted(per.items())},
                      "threshold": value, "stored": th.value,
                      "fails": [label for v, label in figs if not rule.passes(v)]}
    result = {"reference": {"nn_heldout_p95_m": ref.nn_heldout_p95, "skate_m_s": ref.skate,
                            "mean_speed_m_s": float(ref.speeds.mean()),
                            "median_stature_m": float(np.median(ref.statures)),
                            "train_clips": ref.clips,
                            "heldout_clips": ref.heldout_clips},
              "thresholds": rows, "figures": {"val": val}}
    if write:
        atomic_write(CALIBRATION_JSON, json.dumps(result, indent=1, sort_keys=False) + "\n")
    return result


def vote_exponent_figures(exponents: tuple[float, ...] = VOTE_EXPONENTS) -> dict[float, dict[str, float]]:
    """For each candidate exponent e of the activity classifier's vote (``build_classifier``'s
    ``vote_exponent``, trained on the training split): over the validation split's clips played
    back to back one category at a time (a block shorter than a minute is one bin),
    ``bins_right`` = the fraction of one-minute bins ``minute_categories`` names by their
    category, ``walk_kept`` = the fraction of the walking block's minutes named "walk", and
    ``clips_right`` = the fraction of validation clips named right as one bin each; ``n_bins``
    the number of bins."""
    category = {c["clip"]: c["category"] for c in corpus_manifest()["clips"]}
    train, val = load_corpus("train"), load_corpus("val")
    blocks = {c: concatenate([m for m in val if category[m.name] == c], c)
              for c in sorted({category[m.name] for m in val})}
    tree = build_classifier(train, [category[m.name] for m in train])  # the exponent only sets the votes
    out = {}
    for e in exponents:
        clf = dataclasses.replace(tree, vote=vote_weights(tree.labels, e))
        named = {c: minute_categories(b, clf) for c, b in blocks.items()}
        bins = [n == c for c, t in named.items() for n in t]
        clips = [minute_categories(m, clf, minute_s=m.duration + 1)[0] == category[m.name] for m in val]
        walk = named.get("walk", [])
        out[e] = {"bins_right": float(np.mean(bins)), "n_bins": len(bins), "clips_right": float(np.mean(clips)),
                  "walk_kept": float(np.mean([n == "walk" for n in walk])) if walk else math.nan}
    return out


def chosen_vote_exponent(figures: dict[float, dict[str, float]]) -> float:
    """The exponent of ``vote_exponent_figures`` that names the most bins right among those that
    keep at least ``WALK_KEPT_MIN`` of the walking minutes "walk"."""
    keeping = {e: r["bins_right"] for e, r in figures.items() if r["walk_kept"] >= WALK_KEPT_MIN}
    if not keeping:
        raise ValueError(f"no vote exponent keeps {WALK_KEPT_MIN:.0%} of the walking minutes 'walk'")
    return max(keeping, key=keeping.get)


def main(argv: list[str] | None = None) -> int:
    """``python -m lab.eval.calibration [--write] [--vote-exponent]``: recompute the calibration
    and print it; with ``--vote-exponent``, the activity classifier's vote table instead."""

    ap = argparse.ArgumentParser(prog="python -m lab.eval.calibration", description=calibrate.__doc__.split("\n")[0])
    ap.add_argument("--write", action="store_true", help=f"write {CALIBRATION_JSON.name}")
    ap.add_argument("--vote-exponent", action="store_true",
                    help="compare the activity classifier's vote exponents on the validation clips")
    args = ap.parse_args(argv)
    if args.vote_exponent:
        figures = vote_exponent_figures()
        for e, r in figures.items():
            print(f"vote exponent {e:g}: {r['bins_right']:.0%} of {r['n_bins']} one-minute bins named right, "
                  f"walking minutes kept 'walk' {r['walk_kept']:.0%}, clips named right {r['clips_right']:.0%}")
        print(f"chosen: {chosen_vote_exponent(figures):g} (shipped: {VOTE_EXPONENT:g})")
        return 0
    res = calibrate(write=args.write)
    print(f"reference: {res['reference']}")
    for name, r in res["thresholds"].items():
        flag = "" if r["threshold"] == r["stored"] else f"  (stored {r['stored']:g})"
        print(f"{name:<15} {r['op']} {r['threshold']:<8g}{flag} {r['rule']}: val median {r['median']:.4g}, "
              f"p10 {r['p10']:.4g}, p90 {r['p90']:.4g} ({r['n']} figures, {len(r['fails'])} fail"
              + (f": {', '.join(r['fails'])}" if r["fails"] else "") + ")")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
