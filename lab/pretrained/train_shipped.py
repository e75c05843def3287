"""Train the lab's shipped models and record how: ``python -m lab.pretrained.train_shipped``.

``make pretrained`` runs this. It writes, next to this file:

1. ``pose_prior.pt``: ``PosePrior`` (VPoser architecture, 21 body joints, 32-D latent) on every
   pose of the CMU corpus's training subjects (``lab.data.load_corpus("train")``) and their
   mirror images;
2. ``vrnn_c_ares_gru.pt``: the C-model, ``TwoStreamVRNN(MODEL_CONFIG)`` trained by
   ``lab.train.train`` with ``TRAIN_CONFIG`` on the same clips (mirrored), that pose prior giving
   L_vp (the file keeps the name of the paper's C-αRes-GRU);
3. ``README.md``: the exact command, seeds, configurations, steps, training time, machine,
   final losses and library versions.

The recipe is the paper's C-model (GRU, Ψ(KL) per window, λ_ts = 5, λ_vp = 1e-4) with the
departures that keep ten-minute rollouts plausible on this corpus at CPU scale. Each is a row of
``ABLATION.md`` (``python -m lab.pretrained.recipe_ablation``), and ``docs/PAPER_MAP.md`` says
where it leaves the paper:

- root motion in the body's own heading frame (``trans_input="heading"``);
- a conditional VAE (``decoder_sees_frame``, ``posterior_sees_next``): the paper's posterior sees
  only the past, so its z cannot say what happens next (``lab.models.vrnn``);
- λ_KL = 0.1: at 1 the posterior carries so little that the model is near-deterministic and its
  rollouts settle into one pose;
- half the windows continued by the model's own generation (``own_rollout``, scheduled sampling,
  ``lab.train``): a long rollout is nothing but the model's own errors;
- z drawn from a Gaussian process fitted after training to the posterior's codes on real motion
  (``prior_process="fitted"``, ``lab.models.latent_process``), its slow part kept
  ``prior_timescale`` times longer: real codes change slowly, and fresh N(0, I) draws each frame
  make the body jitter and its feet slide;
- the α-residual pulled towards a per-feature linear forecast fitted to the training windows
  (``residual="linear_except_step"``, α = 0.97), with a forecast term and a joint-position term
  in the loss (``lambda_forecast``, ``lambda_joint``): the one-step forecast then beats constant
  velocity;
- a short schedule (``TRAIN_CONFIG.steps``): longer runs of an earlier recipe were worse.

The recipes shipped before this one, and what was measured on them: ``docs/history/RECIPES.md``.

Everything is seeded (``SEED``), one torch thread (fastest for these small models on a shared
CPU, and a fixed reduction order). The C-model checkpoint holds the weights, the model and
training configs and the data statistics as plain data (no optimiser state: it is for
generation, and stays well under 10 MB); it loads with ``torch.load(..., weights_only=True)``.

Options: ``--out-dir DIR`` (default: this package's folder), ``--steps N`` (override the
C-model's steps, e.g. for a quick look), ``--threads N``.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import os
import platform
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
import torch

from ..data import load_corpus
from ..geometry.rotations import matrix_to_axis_angle
from ..models import TwoStreamVRNN, VRNNConfig, save_checkpoint
from ..models.pose_prior import PosePriorConfig, save_pose_prior, train_pose_prior
from ..train import TrainConfig, train
from ..utils import atomic_write, cpu_name
from . import PRETRAINED_DIR

SEED = 0
FPS = 30.0
POSE_PRIOR_CONFIG = PosePriorConfig(hidden=128, latent=32, dropout=0.1)
POSE_PRIOR_TRAIN = dict(steps=3000, batch_size=256, lr=1e-3, kl_weight=5e-3)
MODEL_CONFIG = VRNNConfig(rnn="gru", alpha=0.97, trans_input="heading", trans_embed=16, pose_embed=64,
                          trans_hidden=32, pose_hidden=128, trans_latent=8, pose_latent=32,
                          decoder_sees_frame=True, posterior_sees_next=True, residual="linear_except_step",
                          prior_process="fitted", prior_timescale=8.0, floor_height=True, rotate_z=True)
TRAIN_CONFIG = TrainConfig(steps=2500, batch_size=32, seq_len=32, lr=3e-3, lr_final=1e-4, grad_clip=10.0, seed=SEED,
                           mirror=True, fps=FPS, lambda_ts=5.0, lambda_kl=0.1, lambda_vp=1e-4,
                           kl_mode="charbonnier_sequence", reduction="sum", rec_units="step",
                           own_rollout=0.5, own_rollout_ramp=0.5, lambda_contact=0.0,
                           lambda_forecast=1.0, lambda_joint=30.0)


def training_poses(clips) -> torch.Tensor:
    """(N, 21, 3) axis-angle body poses (root excluded) of ``clips`` and their mirror images."""
    poses = []
    for m in clips:
        for v in (m, m.mirror()):
            poses.append(matrix_to_axis_angle(v.rot[:, 1:].float()))
    return torch.cat(poses, 0)


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _mean_last(history: dict[str, list[float]], key: str, n: int = 100) -> float:
    v = history.get(key, [])[-n:]
    return float(sum(v) / len(v)) if v else float("nan")


def write_readme(path: Path, info: dict) -> None:
    tc, mc = info["train_config"], info["model_config"]
    h = info["history"]
    losses = " | ".join(f"{_mean_last(h, k):.4g}" for k in
                        ("loss", "rec", "kl", "trans", "pose", "trans_ts", "pose_ts", "vp", "kl_raw_0", "kl_raw_1"))
    lines = [
        "# Shipped pretrained models",
        "",
        "Written by `python -m lab.pretrained.train_shipped` (`make pretrained`), except the section "
        "'Measured by `make benchmark`', which `benchmarks/perpetual_rollout.py --record` writes; do not edit by hand. "
        "What each departure from the paper's recipe buys: `ABLATION.md` (`python -m lab.pretrained.recipe_ablation`); "
        "the recipes shipped before this one: `docs/history/RECIPES.md`.",
        "",
        "## How they were made",
        "",
        f"- command: `{info['command']}` (from the repository root)",
        f"- seed: {SEED} for both models (weights: `torch.manual_seed`; batches, rotations and sampling noise: "
        f"the `torch.Generator` of `lab.train.train`, seeded with `TrainConfig.seed`)",
        f"- date (UTC): {info['date']}",
        f"- machine: {info['machine']}; torch threads: {info['threads']}",
        f"- versions: Python {platform.python_version()}, torch {torch.__version__}, numpy {np.__version__}",
        f"- data: the CMU corpus's training subjects (`lab.data.load_corpus('train', fps={FPS:g})`: "
        f"{info['n_clips']} clips, {info['n_frames']} frames = {info['n_frames'] / FPS / 60:.1f} min), "
        "plus mirror images; the validation and test subjects never seen",
        "",
        "## pose_prior.pt",
        "",
        f"- `PosePrior({POSE_PRIOR_CONFIG})` (VPoser architecture, 21 body joints, 32-D latent)",
        f"- `train_pose_prior(poses, steps={POSE_PRIOR_TRAIN['steps']}, batch_size={POSE_PRIOR_TRAIN['batch_size']}, "
        f"lr={POSE_PRIOR_TRAIN['lr']:g}, kl_weight={POSE_PRIOR_TRAIN['kl_weight']:g}, seed={SEED})` on "
        f"{info['n_poses']} poses",
        f"- training time: {info['prior_seconds']:.0f} s; final loss (mean of the last 100 steps): "
        f"{info['prior_final_loss']:.4f}",
        f"- size: {info['prior_bytes'] / 1e6:.2f} MB, sha256 `{info['prior_sha256']}`",
        "",
        "## vrnn_c_ares_gru.pt (the C-model)",
        "",
        f"- `TwoStreamVRNN(VRNNConfig(**{mc}))`: {info['n_params']} parameters",
        f"- `TrainConfig(**{tc})`",
        f"- steps: {info['steps']}; training time: {info['seconds'] / 60:.1f} min "
        f"({info['seconds'] / info['steps']:.3f} s/step); with the pose prior "
        f"{(info['seconds'] + info['prior_seconds']) / 60:.1f} min in all (the recipe's limit: 45 min on 2 CPU cores)",
        "- final losses (mean of the last 100 steps; units as configured: "
        f"reduction `{tc['reduction']}`, reconstruction in `{tc['rec_units']}` units, KL mode `{tc['kl_mode']}`):",
        "",
        "| loss | rec | KL term | trans | pose | trans_ts | pose_ts | vp "
        "| raw KL trans (nats/seq) | raw KL pose (nats/seq) |",
        "|---|---|---|---|---|---|---|---|---|---|",
        "| " + losses + " |",
        "",
        f"- size: {info['model_bytes'] / 1e6:.2f} MB, sha256 `{info['model_sha256']}`",
        "",
        "`lab.models.load_pretrained()` returns the C-model ready for `lab.generate.rollout`; its fps is "
        f"`checkpoint_info['train_config']['fps']` = {FPS:g}. Check it with `make benchmark` "
        "(`benchmarks/perpetual_rollout.py`).",
        "",
    ]
    atomic_write(path, "\n".join(lines))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="Train the shipped PosePrior and C-model (see lab/pretrained/README.md).")
    ap.add_argument("--out-dir", type=Path, default=PRETRAINED_DIR, help="where to write (default: lab/pretrained)")
    ap.add_argument("--steps", type=int, default=None, help=f"C-model steps (default {TRAIN_CONFIG.steps})")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    out = args.out_dir
    out.mkdir(parents=True, exist_ok=True)
    command = ("python -m lab.pretrained.train_shipped"
               + (" " + " ".join(argv if argv is not None else sys.argv[1:])).rstrip())

    clips = load_corpus("train", fps=FPS)
    poses = training_poses(clips)
    print(f"pose prior: {len(poses)} poses from {len(clips)} training clips and their mirrors", flush=True)
    t = time.perf_counter()
    prior, prior_losses = train_pose_prior(poses, POSE_PRIOR_CONFIG, seed=SEED, **POSE_PRIOR_TRAIN)
    prior_seconds = time.perf_counter() - t
    prior_path = out / "pose_prior.pt"
    save_pose_prior(prior, prior_path)
    prior.eval()
    for p in prior.parameters():
        p.requires_grad_(False)
    print(f"wrote {prior_path} ({prior_seconds:.0f} s, final loss {np.mean(prior_losses[-100:]):.4f})", flush=True)

    tc = TRAIN_CONFIG if args.steps is None else dataclasses.replace(TRAIN_CONFIG, steps=args.steps)
    torch.manual_seed(SEED)
    model = TwoStreamVRNN(MODEL_CONFIG)
    print(f"C-model: {model.num_parameters()} parameters, {tc.steps} steps of {tc.batch_size} x {tc.seq_len} frames",
          flush=True)
    t = time.perf_counter()
    result = train(model, clips, tc, pose_prior=prior)
    seconds = time.perf_counter() - t
    model_path = out / "vrnn_c_ares_gru.pt"
    save_checkpoint(model_path, result.model, train_config=tc, step=result.step, history=result.history)
    print(f"wrote {model_path} ({seconds / 60:.1f} min)", flush=True)

    info = {
        "command": command, "date": datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M"),
        "machine": f"{cpu_name()}, {os.cpu_count()} logical CPUs, {platform.system()} {platform.machine()}",
        "threads": torch.get_num_threads(), "n_clips": len(clips), "n_frames": sum(len(c) for c in clips),
        "n_poses": len(poses), "prior_seconds": prior_seconds, "prior_final_loss": float(np.mean(prior_losses[-100:])),
        "prior_bytes": prior_path.stat().st_size, "prior_sha256": _sha256(prior_path),
        "model_config": dataclasses.asdict(MODEL_CONFIG), "train_config": dataclasses.asdict(tc),
        "n_params": model.num_parameters(), "steps": result.step, "seconds": seconds, "history": result.history,
        "model_bytes": model_path.stat().st_size, "model_sha256": _sha256(model_path),
    }
    write_readme(out / "README.md", info)
    print(f"wrote {out / 'README.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
