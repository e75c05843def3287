"""``python -m lab experiments`` (also ``python -m lab.runs.experiments``): which parts to run,
at which configuration, written where."""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

from ...utils import COUNT, POSITIVE, check_writable
from .claims import STUDIES
from .run import RESULTS_DIR, run
from .spec import MODEL_NAMES, PARTS, ExperimentConfig

DESCRIPTION = "The paper's experiments (Sec. 4.3-4.4) on the CMU corpus, with seeds, intervals and trivial rows."


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--quick", action="store_true",
                   help="the small CI configuration (ExperimentConfig.quick: 2 seeds, narrow models, "
                        "one clip per activity)")
    p.add_argument("--out", default=str(RESULTS_DIR), help="output folder (default: results/)")
    p.add_argument("--models", nargs="+", default=None, choices=list(MODEL_NAMES), help="subset of the learned models")
    p.add_argument("--seeds", nargs="+", type=int, default=None, help="training seeds (default: 0 1 2; --quick: 0 1)")
    p.add_argument("--steps", type=COUNT, default=None, help="override the training steps")
    p.add_argument("--long-s", type=POSITIVE, default=None, help="override the long-rollout length (seconds)")
    p.add_argument("--workers", type=COUNT, default=None,
                   help="models trained at once, one process each (default 2; --quick 1)")
    p.add_argument("--part", nargs="+", default=list(PARTS), choices=list(PARTS),
                   help="what to run: the model family (Tables 2-4, long rollouts), the KL regime study, "
                        "the VQ collapse study (default: all three)")
    p.add_argument("--no-progress", action="store_true")


def run_from_args(args: argparse.Namespace, argv: list[str] | None = None) -> int:
    kw = {}
    for key in ("models", "seeds"):
        if getattr(args, key):
            kw[key] = tuple(getattr(args, key))
    for key in ("long_s", "workers"):
        if getattr(args, key) is not None:
            kw[key] = getattr(args, key)
    try:
        cfg = ExperimentConfig.quick(**kw) if args.quick else ExperimentConfig.full(**kw)
        if args.steps is not None:
            cfg = replace(cfg, train=replace(cfg.train, steps=args.steps))
    except ValueError as e:
        print(f"python -m lab experiments: error: {e}", file=sys.stderr)
        return 2
    cmd = "python -m lab experiments" + ("" if argv is None else " " + " ".join(argv))

    try:  # the results are written after minutes of training: find an unwritable --out now
        check_writable(Path(args.out) / "experiments.json", what="--out folder")
    except OSError as e:
        print(f"python -m lab experiments: error: {e}", file=sys.stderr)
        return 2
    res = run(cfg, args.out, progress=not args.no_progress, command=cmd.strip(), parts=tuple(args.part))
    suffix = "" if cfg.name == "full" else "_" + cfg.name
    for part, stem in (("family", "experiments"), *((k, s.stem) for k, s in STUDIES.items())):
        if part in res:
            for c in res[part]["claims"]:
                print(f"[{c['verdict']}] {c['claim']}")
            print(f"wrote {args.out}/{stem}{suffix}.{{json,md}} in {res[part]['timings_s']['total']:.0f} s")
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m lab experiments", description=DESCRIPTION)
    add_arguments(p)
    argv = sys.argv[1:] if argv is None else argv
    return run_from_args(p.parse_args(argv), argv)
