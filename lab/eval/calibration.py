"""Where the plausibility thresholds come from: real held-out motion, measured and ruled on.

Every threshold of ``lab.eval.plausibility.THRESHOLDS`` follows from the least plausible figure
that real motion of the CMU corpus's validation split gives its measure, by the margin its rule
(``RULES``) adds; the test split checks that real motion the rule never saw passes too
(``lab.eval.plausibility.KNOWN_FAILURES`` are the exceptions, with the reason each threshold
stays). The figures are:

    clips    every per-clip measure of ``assess`` on each clip of >= ``CALIBRATION_MIN_S`` (10 s)
    60s      frozen_s, spread_m and loop on 60-s windows of all the split's clips played back
             to back (``concatenate``)
    300s     speed_w1 and stature_w1 on 300-s windows of the same, 60 s apart

``calibrate()`` recomputes them, the thresholds the rules derive and the test split's failures;
``python -m lab.eval.calibration --write`` records them clip by clip in
``lab/eval/plausibility_calibration.json``.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
import torch

from ..data import load_corpus
from ..geometry.skeleton import SMPL22
from ..motion import Motion
from ..utils import atomic_write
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
    "calibration_figures", "worst_figure", "rule_threshold", "calibrate", "main",
]

CALIBRATION_JSON = Path(__file__).with_name("plausibility_calibration.json")
CALIBRATION_MIN_S = 10.0  # clips of at least this long calibrate the per-clip measures
WINDOWS = {"60s": (LONG_S, LONG_S), "300s": (SPEED_LONG_S, 60.0)}  # kind -> (length, stride) in s
WINDOW_MEASURES = {"60s": ("frozen_s", "spread_m", "loop"), "300s": ("speed_w1", "stature_w1")}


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
    """The real-data figures of ``split`` ("val" or "test" of the CMU corpus):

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


def worst_figure(name: str, figures: dict[str, dict[str, dict[str, float]]]) -> tuple[float, str]:
    """(value, label) of the least plausible figure of measure ``name`` in ``figures``
    (``calibration_figures``) over the sources its rule names."""
    op = THRESHOLDS[name].op
    vals = [(v[name], label) for kind in RULES[name][0] for label, v in figures[kind].items() if name in v]
    if not vals:
        raise ValueError(f"no figure of {name} to calibrate on")
    return min(vals) if op == ">=" else max(vals)


def rule_threshold(name: str, worst: float) -> float:
    """The threshold ``RULES`` gives measure ``name`` from the worst validation figure."""
    _, how, a = RULES[name]
    x = worst + a if how == "plus" else worst * a
    return _round_out(x, THRESHOLDS[name].op)


def calibrate(reference: Reference | None = None, write: bool = False) -> dict:
    """Recompute the real-data figures of the validation and test splits, the thresholds
    ``RULES`` derives from the validation figures, and whether the test figures pass them.

    Returns {"figures": {"val": ..., "test": ...} (``calibration_figures``), "thresholds":
    {measure: {"worst_val", "worst_val_at", "threshold", "stored", "worst_test", "worst_test_at",
    "test_failures": [labels]}}}. ``write=True`` also writes it to ``CALIBRATION_JSON``.
    """
    ref = corpus_reference() if reference is None else reference
    figures = {s: calibration_figures(s, ref) for s in ("val", "test")}
    rows = {}
    for name, th in THRESHOLDS.items():
        if name == "finite":
            continue
        w, at = worst_figure(name, figures["val"])
        tw, tat = worst_figure(name, figures["test"])
        value = rule_threshold(name, w)
        fails = [label for kind in RULES[name][0] for label, v in figures["test"][kind].items()
                 if name in v and not Threshold(name, th.op, value, th.unit, th.why).passes(v[name])]
        rows[name] = {"op": th.op, "worst_val": w, "worst_val_at": at, "threshold": value, "stored": th.value,
                      "worst_test": tw, "worst_test_at": tat, "test_failures": fails}
    result = {"reference": {"nn_heldout_p95_m": ref.nn_heldout_p95, "skate_m_s": ref.skate,
                            "mean_speed_m_s": float(ref.speeds.mean()),
                            "median_stature_m": float(np.median(ref.statures)),
                            "train_clips": ref.clips,
                            "heldout_clips": ref.heldout_clips},
              "thresholds": rows, "figures": figures}
    if write:
        atomic_write(CALIBRATION_JSON, json.dumps(result, indent=1, sort_keys=False) + "\n")
    return result


def main(argv: list[str] | None = None) -> int:
    """``python -m lab.eval.calibration [--write]``: recompute the calibration and print it."""

    ap = argparse.ArgumentParser(prog="python -m lab.eval.calibration", description=calibrate.__doc__.split("\n")[0])
    ap.add_argument("--write", action="store_true", help=f"write {CALIBRATION_JSON.name}")
    args = ap.parse_args(argv)
    res = calibrate(write=args.write)
    print(f"reference: {res['reference']}")
    for name, r in res["thresholds"].items():
        flag = "" if r["threshold"] == r["stored"] else f"  (stored {r['stored']:g})"
        print(f"{name:<15} {r['op']} {r['threshold']:<8g}{flag} val worst {r['worst_val']:.4g} ({r['worst_val_at']}), "
              f"test worst {r['worst_test']:.4g} ({r['worst_test_at']})"
              + (f", test fails: {', '.join(r['test_failures'])}" if r["test_failures"] else ""))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
