"""One variant of the shipped recipe, trained and looked at quickly: the README's scratch rows.

    python benchmarks/recipe_variant.py --model '{"residual": "alpha", "alpha": 0.9}' \\
        --train '{"lambda_contact": 2, "lambda_kl": 0.03, "seed": 1}' --out runs/variant.pt
    python benchmarks/recipe_variant.py --checkpoint runs/variant.pt      # measure a trained one
    python benchmarks/recipe_variant.py --checkpoint runs/variant.pt --timescale 8   # its prior refitted
    python benchmarks/recipe_variant.py                                  # the shipped recipe itself

Trains ``lab.pretrained.train_shipped``'s C-model recipe with the fields of ``--model`` /
``--train`` replaced (``lab.runs.recipe.train_recipe``: the shipped initial weights and pose
prior, the corpus's training subjects), measures it with ``lab.runs.recipe.measure``, the
evaluator ``python -m lab.pretrained.recipe_ablation`` uses, and prints

1. the one-step table on the validation subjects' 32-frame windows
   (``lab.eval.benchmark.one_step_windows``): the model's forecast beside copy-the-last-frame and
   constant velocity, and the decoder's ceiling (given the true next frame's code);
2. one ``--minutes`` rollout (batch 1, with gravity, as ``rollout`` generates) from the first
   frame of each of ``--seeds`` evenly spaced validation seeds (``lab.eval.benchmark.benchmark_seeds``,
   the k-th with noise seed k): its
   per-minute timeline, median pelvis speed and failing plausibility measures;
3. a summary line: rollouts passing every measure, the measures failing most often, the median
   of the walking seeds' median speeds against the corpus's walking range, and the rollouts whose
   timeline holds >= 2 categories.

A quick look, one training seed: compare variants over several ``"seed"`` values before believing
a row, and use ``benchmarks/perpetual_rollout.py --checkpoint`` for the full protocol.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import numpy as np
import torch

from lab.data import load_corpus
from lab.eval import benchmark as E
from lab.models import VRNNConfig, load_checkpoint
from lab.models.pose_prior import load_pose_prior
from lab.pretrained.train_shipped import FPS
from lab.runs.recipe import failed_measures, measure, recipe_configs, train_recipe
from lab.train import TrainConfig, prepare_clips, refit_prior_process, train_config_from_dict


def _overrides(text: str, cls, what: str) -> dict:
    try:
        d = json.loads(text)
    except json.JSONDecodeError as e:
        raise SystemExit(f"recipe_variant: --{what} is not JSON ({e}): {text!r}") from None
    names = {f.name for f in dataclasses.fields(cls)}
    if not isinstance(d, dict) or set(d) - names:
        raise SystemExit(f"recipe_variant: --{what} must be a JSON object of {cls.__name__} fields; "
                         f"unknown: {sorted(set(d) - names) if isinstance(d, dict) else d!r}")
    return d


def build_and_train(model_over: dict, train_over: dict, progress: bool = True):
    """(model, TrainResult, seconds): the shipped recipe with these fields replaced, trained."""
    try:
        mc, tc = recipe_configs(model_over, train_over)
    except (TypeError, ValueError) as e:
        raise SystemExit(f"recipe_variant: {e}") from None
    return train_recipe(mc, tc, pose_prior=load_pose_prior(), progress=progress)


def refit_with_timescale(model, timescale: float) -> None:
    """Refit a trained checkpoint's generation prior (``prior_process="fitted"``) with
    ``prior_timescale`` = ``timescale``, on the windows ``train`` fits it on (its training
    config's clips, seed and window length); the weights do not change."""
    if getattr(model.config, "prior_process", None) != "fitted":
        raise SystemExit("recipe_variant: --timescale needs a checkpoint with prior_process='fitted'")
    try:
        model.config = dataclasses.replace(model.config, prior_timescale=timescale)
    except ValueError as e:
        raise SystemExit(f"recipe_variant: {e}") from None
    tc = train_config_from_dict(model.checkpoint_info["train_config"])
    train_clips = load_corpus("train", fps=tc.fps)
    clips = [c.float() for c in prepare_clips(train_clips, tc.fps, tc.mirror, model.config.floor_height)]
    refit_prior_process(model, clips, tc)


def look(model, n_seeds: int, minutes: float, out=print) -> dict:
    """Print sections 1-3 of the module docstring for ``model``; return the summary figures."""
    windows = E.one_step_windows(model, load_corpus("val", fps=FPS), length=32)
    ref = E.benchmark_reference()
    seeds = E.benchmark_seeds(FPS, n_seeds)
    f = measure(model, windows, seeds, minutes, ref)
    out("one-step (validation-subject windows of 32 frames): " + ", ".join(
        f"{k} e_rec {v['e_rec']:.4f} / {v['joint_m']:.4f} m" for k, v in f.one_step.items()))
    if f.ceiling is not None:
        out(f"  the decoder given the posterior's code of the true next frame: e_rec {f.ceiling['e_rec']:.4f} / "
            f"{f.ceiling['joint_m']:.4f} m")
    for k, (s, r) in enumerate(zip(seeds, f.rollouts)):
        out(f"{k:3d} {s.name:>10s} {s.category:>10s}  {' '.join(r.timeline)}  speed {r.median_speed:.2f} m/s  "
            f"fails {', '.join(failed_measures(r)) or '-'}")
    walk = [r.median_speed for r in f.rollouts if r.category == "walk" and np.isfinite(r.median_speed)]
    lo, hi = ref.walking.speed_range
    summary = {
        "one_step": f.one_step["model"]["e_rec"],
        "plausible": sum(r.plausible for r in f.rollouts), "n": len(f.rollouts),
        "failing": f.failing(3),
        "walking_speed": float(np.median(walk)) if walk else float("nan"),
        "two_categories": sum(E.distinct_categories(r.timeline) >= 2 for r in f.rollouts),
    }
    out(f"plausible {summary['plausible']}/{summary['n']}; most failed "
        f"{', '.join(f'{n} {c}' for n, c in summary['failing']) or '-'}; walking seeds' median speed "
        f"{summary['walking_speed']:.2f} m/s (corpus walking {lo:.2f}-{hi:.2f}); >= 2 categories in "
        f"{summary['two_categories']}/{summary['n']}")
    return summary


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--model", default="{}", help="JSON object of VRNNConfig fields to replace")
    ap.add_argument("--train", default="{}", help="JSON object of TrainConfig fields to replace (e.g. seed, steps)")
    ap.add_argument("--checkpoint", type=Path, default=None, help="measure this checkpoint instead of training")
    ap.add_argument("--out", type=Path, default=None, help="write the trained checkpoint here")
    ap.add_argument("--timescale", type=float, default=None,
                    help="with --checkpoint: refit its fitted prior process with this prior_timescale first")
    ap.add_argument("--seeds", type=int, default=16, help="benchmark seeds to roll out from (evenly spaced)")
    ap.add_argument("--minutes", type=float, default=3.0)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--no-progress", action="store_true")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    if args.checkpoint is not None:
        if not args.checkpoint.is_file():
            raise SystemExit(f"recipe_variant: {args.checkpoint}: no such checkpoint")
        model = load_checkpoint(args.checkpoint)
        if args.timescale is not None:
            refit_with_timescale(model, args.timescale)
            print(f"refitted the prior process with prior_timescale {args.timescale:g}")
    else:
        if args.timescale is not None:
            raise SystemExit("recipe_variant: --timescale refits a --checkpoint; to train with one, "
                             "pass --model '{\"prior_timescale\": K}'")
        model, result, seconds = build_and_train(_overrides(args.model, VRNNConfig, "model"),
                                                 _overrides(args.train, TrainConfig, "train"), not args.no_progress)
        print(f"trained {result.step} steps in {seconds:.0f} s: {model.config}\n{result.config}")
        if args.out is not None:
            args.out.parent.mkdir(parents=True, exist_ok=True)
            result.save(args.out)
            print(f"wrote {args.out}")
    look(model, args.seeds, args.minutes)
    return 0


if __name__ == "__main__":
    sys.exit(main())
