"""The lab's command line: ``python -m lab {train, generate, prepare, experiments, ablations} ...``.

    python -m lab train --steps 2000 --out runs/c_gru.pt          # train a C-model on the samples
    python -m lab prepare ~/AMASS --out prepared/amass             # a large collection, once (lab.data.prepare)
    torchrun --standalone --nproc_per_node=2 -m lab train --data prepared/amass --out runs/amass.pt
    python -m lab generate --seed-clip walk --minutes 10 --out walk10.npz --gif walk10.gif
    python -m lab experiments --quick                             # the paper's tables (lab.runs.experiments)

Every subcommand has ``--help``. Bad input (an unknown seed clip, a missing checkpoint, a seed
frame out of range, more than the machine's memory, ...) ends with a one-line ``error:`` message
on stderr and exit status 2; Ctrl-C with one line saying what was written and what was kept, and
exit status 130.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
from pathlib import Path

import torch

from . import distributed
from .data import list_samples, load_sample, load_split
from .data.prepare import PreparedClips, prepare_dataset
from .eval.calibration import CALIBRATION_MIN_S
from .eval.plausibility import assess, corpus_reference
from .generate import generation_path, model_fps, rollout
from .io import MotionFormatError, load_amass, load_bvh, save_amass, save_bvh
from .models import (
    CheckpointError,
    TwoStreamVRNN,
    VRNNConfig,
    load_checkpoint,
    load_pose_prior,
    load_pretrained,
    read_checkpoint,
)
from .motion.gravity import GRAVITY
from .pretrained import train_shipped
from .runs import ablation, experiments
from .train import PRECISIONS, TrainConfig, TrainingDiverged, train, train_config_from_dict
from .utils import COUNT, FPS, NONNEG, POSITIVE, available_memory, check_writable, memory_text, number, resident_memory
from .viz import save_gif

__all__ = ["main", "build_parser", "CliError", "MODEL_PRESETS", "output_paths", "MAX_FRAMES"]

PROG = "python -m lab"


class CliError(Exception):
    """A user error: printed as one line, exit status 2."""


# The most frames one `generate` may ask for, samples together (--minutes 1e9 must be an error, not
# an OOM kill); below it the memory the machine has is the limit (``generate_memory``).
MAX_FRAMES = 2_000_000
MAX_STEPS = 100_000_000  # a training of more steps would run for years on any machine

# Memory of `generate` beyond what the process holds once the model and the seed are loaded, in
# bytes, measured on runs of 9,000-400,000 frames (peak resident set; docs/PERFORMANCE.md). The
# motions are held to the end; the later steps' transients come one at a time, the largest counts.
GEN_HELD = 2e3  # per frame and sample: the rollout's buffers and the motions
GEN_ASSESS = 6e3  # per frame: lab.eval.plausibility.assess of one sample
GEN_BVH = 10e3  # per frame: save_bvh's text of one sample
GEN_REFERENCE = 0.75e9  # loading the plausibility reference corpus
GEN_GIF = 0.3e9  # matplotlib drawing the GIF's frames
# ... and of `train`, beyond what the process holds with the model and the data loaded, measured on
# steps of 8-2048 windows of the tiny, small and paper configurations: the gradients and Adam's two
# moments per parameter, and a step's activations, kept for the backward pass, per window frame a
# part for the features and the losses and a part per unit of the recurrent cells' widths.
TRAIN_BASE = 0.12e9  # the statistics' windows, the first step's buffers
TRAIN_PARAM = 12.0  # float32 gradient and two moments
TRAIN_FRAME = 10e3
TRAIN_HIDDEN = 105.0  # per unit of trans_hidden + pose_hidden


# Model widths per --config. "small" is VRNNConfig's default (CPU training in minutes), "paper"
# VRNNConfig.paper_scale() (the paper's GRU widths, A.1), "tiny" a toy for tests and quick demos,
# "shipped" the recipe of the pretrained model (model *and* training settings, read from
# lab.pretrained.train_shipped so that they cannot drift apart).
MODEL_PRESETS: dict[str, dict] = {
    "shipped": {},  # filled from lab.pretrained.train_shipped.MODEL_CONFIG in _model_and_train_configs
    "tiny": dict(trans_embed=8, pose_embed=16, trans_hidden=16, pose_hidden=32, trans_latent=4, pose_latent=8),
    "small": {},
    "paper": dict(trans_embed=256, pose_embed=512, trans_hidden=1000, pose_hidden=1000,
                  trans_latent=32, pose_latent=32),
}

TRAIN_EPILOG = """\
examples:
  # the lab's small C-model (alpha-residual, GRU) with the library's defaults (tens of minutes on 2 CPU cores)
  python -m lab train --out runs/c_gru.pt
  # a quick look: 200 steps of smaller batches
  python -m lab train --steps 200 --batch-size 16 --out /tmp/quick.pt
  # the recipe of the shipped pretrained model (lab/pretrained/README.md), into your own file
  python -m lab train --config shipped --out runs/c_shipped.pt
  # the LSTM variant without the alpha-residual, plain KL instead of the Charbonnier one
  python -m lab train --rnn lstm --alpha 0 --kl standard --out runs/c_lstm_noares.pt
  # continue a run to 4000 steps (model and training settings come from the checkpoint)
  python -m lab train --resume runs/c_gru.pt --steps 4000 --out runs/c_gru_4k.pt
  # a prepared collection (python -m lab prepare), data-parallel in 2 processes (README: Training at scale)
  torchrun --standalone --nproc_per_node=2 -m lab train --data prepared/amass --out runs/amass.pt
  # ... on the 4 GPUs of one machine
  torchrun --standalone --nproc_per_node=4 -m lab train --data prepared/amass --device cuda --out runs/amass.pt

Options left out take their value from --config (model widths) and lab.train.TrainConfig
(training), or from the checkpoint with --resume. The data are the training split of the
shipped samples (lab.data.load_split("train")), canonicalised and mirrored, or with --data the
training split of a prepared folder. Under torchrun --batch-size is the global batch (a
multiple of the number of processes), and only rank 0 prints and writes --out.
"""

PREPARE_EPILOG = """\
examples:
  # an AMASS tree as AMASS ships it (<subset>/<subject>/*_poses.npz), in 8 worker processes
  python -m lab prepare ~/data/AMASS --out prepared/amass --workers 8
  # a folder of CMU BVH files (subjects from the NN_MM names; the lab's CMU test subjects stay test)
  python -m lab prepare ~/data/cmu_bvh --out prepared/cmu
  # run it again after an interruption, or after adding files: only what is new is converted
  python -m lab prepare ~/data/AMASS --out prepared/amass --workers 8

Files that cannot be read are skipped, each with a one-line reason; the rest is kept. The folder
holds a memory-mapped feature array (float32, 135 per frame) and index.json (clips, subjects,
subsets, offsets, the split by subject); see lab.data.prepare.
"""

GENERATE_EPILOG = """\
examples:
  # 10 minutes from the first frame of the walk clip with the shipped pretrained model
  python -m lab generate --seed-clip walk --minutes 10 --out walk10.npz
  # also a BVH for Blender and a GIF of the first 10 seconds
  python -m lab generate --seed-clip walk --minutes 10 --out walk10.npz --bvh walk10.bvh --gif walk10.gif
  # three samples from a 30-frame prefix of the dance, with your own checkpoint
  python -m lab generate --checkpoint runs/c_gru.pt --seed-clip dance_a --seed-frame 40 \\
      --prefix-frames 30 --frames 900 --samples 3 --out dance.npz      # -> dance_sample0.npz ...
  # seed from your own AMASS .npz or BVH file
  python -m lab generate --seed-clip my_clip.bvh --frames 600 --out mine.npz

Seed clips: the shipped samples (walk, run, jump, ...; see lab.data.list_samples()) or a path
to an AMASS .npz / .bvh file. Frame numbers count at the model's frame rate (30 fps for the
shipped model). The outputs hold the seed frames first, then the generated ones, in the seed
clip's world frame (Z up, metres). With --samples > 1, sample k goes to NAME_sample<k>.EXT.
Motions of 10 s or more end with the plausibility verdict of lab.eval.plausibility.assess (each
measure, its threshold calibrated on real held-out clips, PASS/FAIL); the files are written
either way.
"""


# ------------------------------------------------------------------------------ parser
def device_problem(text: str) -> str | None:
    """Why ``text`` is not a device this PyTorch can run on (cpu, cuda[:N], mps), or None."""
    try:
        dev = torch.device(text)
    except (RuntimeError, ValueError):
        return f"{text!r} is not a device (cpu, or cuda / cuda:N for a GPU)"
    available = {"cpu": True, "cuda": torch.cuda.is_available(), "mps": torch.backends.mps.is_available()}
    if dev.type not in available:
        return f"{text!r}: the lab runs on cpu, cuda or mps, not {dev.type}"
    if not available[dev.type]:
        where = "cuda.is_available()" if dev.type == "cuda" else "backends.mps.is_available()"
        return f"{text!r}: this PyTorch has no {dev.type} device (torch.{where} is False); use cpu"
    if dev.type == "cuda" and dev.index is not None and dev.index >= torch.cuda.device_count():
        return f"{text!r}: this machine has {torch.cuda.device_count()} CUDA device(s)"
    return None


def _device(text: str) -> str:
    """argparse's ``type=`` for --device."""
    problem = device_problem(text)
    if problem:
        raise argparse.ArgumentTypeError(problem)
    return text


class _Parser(argparse.ArgumentParser):
    """argparse with one-line usage errors, like every other error of the CLI (the full usage
    is one ``--help`` away and would bury the line that matters)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    d = TrainConfig()  # the defaults shown in --help are the library's
    p = _Parser(
        prog=PROG,
        description="Perpetual Motion Lab: train the two-stream VRNN, generate unbounded motion, "
                    "run the paper's experiments.",
        epilog="Run `python -m lab COMMAND --help` for the options of each command.",
    )
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    t = sub.add_parser("train", help="train a C-model (two-stream VRNN) on the shipped samples",
                       description="Train the cross-conditional two-stream VRNN (paper Sec. 3.2-3.3) "
                                   "on the training split and save a checkpoint.",
                       epilog=TRAIN_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    t.add_argument("--out", required=True, metavar="PATH", help="where to write the checkpoint (.pt)")
    m = t.add_argument_group("model")
    m.add_argument("--config", choices=sorted(MODEL_PRESETS), default=None,
                   help="model widths: small (default; CPU minutes), paper (the paper's widths), tiny (tests), "
                        "shipped (the pretrained model's recipe: its widths and training settings)")
    m.add_argument("--rnn", choices=("gru", "lstm"), default=None, help="recurrent cell (default gru)")
    m.add_argument("--floor-height", action=argparse.BooleanOptionalAction, default=None,
                   help=f"feed the pelvis height above the floor instead of relative to the first frame "
                        f"(default {'on' if VRNNConfig.floor_height else 'off'}; the shipped recipe: on)")
    m.add_argument("--alpha", type=number(float, 0, 1, hi_open=True), default=None, metavar="A",
                   help="alpha-residual x_i = a x_(i-1) + (1-a) f(.), fixed; 0 = none (default 0.9)")
    tr = t.add_argument_group("training")
    tr.add_argument("--kl", choices=("charbonnier_sequence", "charbonnier_mean", "standard"), default=None,
                    help="KL term: Psi of each sequence's KL (Eq. 7, default), Psi of the averaged KL, or plain KL")
    tr.add_argument("--lambda-kl", type=NONNEG, default=None, metavar="X",
                    help=f"weight of L_KL (default {d.lambda_kl:g})")
    tr.add_argument("--lambda-vp", type=NONNEG, default=None, metavar="X",
                    help=f"weight of the pose-prior loss L_vp (default {d.lambda_vp:g}; 0 skips the pose prior)")
    if hasattr(d, "rec_units"):
        tr.add_argument("--rec-units", choices=("step", "raw"), default=None,
                        help=f"units of the L1 of Eq. 3: step (each feature's mean one-step change; see lab.losses) "
                             f"or raw (metres, 6D) (default {d.rec_units})")
    tr.add_argument("--mirror", action=argparse.BooleanOptionalAction, default=None,
                    help=f"add each clip's left/right mirror image (default {'on' if d.mirror else 'off'}; "
                         f"--no-mirror for a folder prepared with --no-mirror)")
    tr.add_argument("--steps", type=number(int, 1, MAX_STEPS), default=None, metavar="N",
                    help=f"optimisation steps in total (default {d.steps})")
    tr.add_argument("--batch-size", type=COUNT, default=None, metavar="N",
                    help=f"sub-sequences per step (default {d.batch_size})")
    tr.add_argument("--seq-len", type=number(int, 2), default=None, metavar="N",
                    help=f"frames per sub-sequence (default {d.seq_len})")
    tr.add_argument("--lr", type=POSITIVE, default=None, metavar="LR",
                    help=f"Adam learning rate, cosine-decayed to {d.lr_final:g} (default {d.lr:g})")
    tr.add_argument("--seed", type=number(int, 0), default=None, metavar="N",
                    help=f"seed of weights, batches and noise (default {d.seed})")
    tr.add_argument("--fps", type=FPS, default=None, metavar="FPS",
                    help=f"frame rate the clips are resampled to (default {d.fps:g})")
    tr.add_argument("--device", type=_device, default=None, metavar="DEV", help="cpu (default) or cuda")
    tr.add_argument("--precision", choices=PRECISIONS, default=None,
                    help="float32 (default), or bfloat16: mixed precision under torch.autocast "
                         "(for GPUs with bfloat16; see TrainConfig.precision)")
    tr.add_argument("--resume", metavar="CKPT", default=None,
                    help="continue from a checkpoint written by this command (to --steps in total)")
    tr.add_argument("--threads", type=COUNT, default=None, metavar="N",
                    help="torch CPU threads (default: torch's choice; 1 is fastest for small models)")
    tr.add_argument("--data", metavar="DIR", default=None,
                    help="train on the training split of a folder written by `python -m lab prepare` "
                         "(default: the shipped samples)")
    t.add_argument("--force", action="store_true", help="replace --out if it exists (always atomically)")
    t.add_argument("--no-progress", action="store_true", help="no progress bar")

    pr = sub.add_parser("prepare", help="convert a large collection (AMASS tree, BVH/FBX folder) for training",
                        description="Convert every motion file under SOURCE into a memory-mapped feature array "
                                    "and an index split by subject (lab.data.prepare), in parallel; resumable.",
                        epilog=PREPARE_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    pr.add_argument("source", metavar="SOURCE", help="an AMASS tree or a folder of .bvh / .fbx files")
    pr.add_argument("--out", required=True, metavar="DIR", help="the prepared folder (created; re-running resumes)")
    pr.add_argument("--fps", type=FPS, default=d.fps, metavar="FPS", help=f"the model's frame rate (default {d.fps:g})")
    pr.add_argument("--workers", type=COUNT, default=2, metavar="N", help="worker processes (default 2)")
    pr.add_argument("--no-mirror", action="store_true", help="do not store the mirror images (half the disk; "
                    "train on it with --no-mirror)")
    pr.add_argument("--val-fraction", type=number(float, 0, 1), default=0.05, metavar="F",
                    help="share of the (non-CMU) subjects held out for validation (default 0.05)")
    pr.add_argument("--test-fraction", type=number(float, 0, 1), default=0.05, metavar="F",
                    help="share of the (non-CMU) subjects held out for testing (default 0.05)")
    pr.add_argument("--no-progress", action="store_true", help="no progress bar")

    g = sub.add_parser("generate", help="roll out a trained model from a seed clip (perpetual motion)",
                       description="Generate motion autoregressively from one frame (or a prefix) of a "
                                   "seed clip (paper Sec. 3.3) and write it as AMASS .npz (and BVH/GIF).",
                       epilog=GENERATE_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    g.add_argument("--checkpoint", metavar="PATH", default=None,
                   help="a checkpoint from `python -m lab train` (default: the shipped pretrained model)")
    g.add_argument("--seed-clip", default="walk", metavar="NAME",
                   help="a shipped sample name or an AMASS .npz / .bvh path (default walk)")
    g.add_argument("--seed-frame", type=number(int, 0), default=0, metavar="N",
                   help="first seed frame, at the model's fps (default 0)")
    g.add_argument("--prefix-frames", type=COUNT, default=1, metavar="N",
                   help="how many seed frames the model sees (default 1)")
    n = g.add_mutually_exclusive_group(required=True)
    n.add_argument("--minutes", type=POSITIVE, metavar="M", help="length of the generated motion in minutes")
    n.add_argument("--frames", type=number(int, 1, MAX_FRAMES), metavar="N",
                   help="length of the generated motion in frames")
    g.add_argument("--samples", type=number(int, 1, 1000), default=1, metavar="K",
                   help="independent samples from the same seed (default 1)")
    g.add_argument("--seed", type=number(int, 0), default=0, help="random seed; same seed -> same motion (default 0)")
    g.add_argument("--out", required=True, metavar="PATH", help="AMASS-format .npz to write")
    g.add_argument("--bvh", metavar="PATH", default=None, help="also write a BVH file")
    g.add_argument("--gif", metavar="PATH", default=None, help="also write a GIF of the first --gif-seconds")
    g.add_argument("--gif-seconds", type=POSITIVE, default=10.0, metavar="S",
                   help="seconds shown in the GIF (default 10)")
    g.add_argument("--gif-fps", type=FPS, default=15.0, metavar="F",
                   help="GIF frame rate; every k-th frame is drawn, k = model fps / F (default 15)")
    g.add_argument("--device", type=_device, default=None, metavar="DEV", help="cpu (default) or cuda")
    g.add_argument("--no-gravity", action="store_true",
                   help="the model's raw output, without lab.motion.gravity "
                        "(a body in the air for 0.6 s falls; the floor holds)")
    g.add_argument("--threads", type=COUNT, default=None, metavar="N",
                   help="torch CPU threads (default: torch's choice)")
    g.add_argument("--force", action="store_true", help="replace output files that exist (always atomically)")
    g.add_argument("--no-progress", action="store_true", help="no progress bar")

    sub.add_parser("experiments", add_help=False, help="the paper's experiments and tables (lab.runs.experiments; "
                   "see `python -m lab experiments --help`)")
    sub.add_parser("ablations", add_help=False, help="ablation studies (lab.runs.ablation; "
                   "see `python -m lab ablations --help`)")
    return p


# ------------------------------------------------------------------------------- train
def _model_and_train_configs(args):
    """(VRNNConfig, TrainConfig) from --config / --resume, then the explicitly given options."""

    if args.resume is not None:
        ck, _ = read_checkpoint(args.resume)  # validated; FileNotFoundError / CheckpointError naming the file
        if ck.get("model_class") != "TwoStreamVRNN":
            raise CliError(f"{args.resume}: holds a {ck.get('model_class')}; `train` trains TwoStreamVRNN")
        model_kw = dict(ck["model_config"])
        if args.config is not None and args.config != "shipped":
            model_kw.update(MODEL_PRESETS[args.config])
        tcfg = train_config_from_dict(ck.get("train_config") or {}, args.resume)
    elif args.config == "shipped":
        model_kw = dataclasses.asdict(train_shipped.MODEL_CONFIG)
        tcfg = train_shipped.TRAIN_CONFIG
    else:
        model_kw = dict(MODEL_PRESETS[args.config or "small"])
        tcfg = TrainConfig()
    for name in ("rnn", "alpha", "floor_height"):
        if getattr(args, name) is not None:
            model_kw[name] = getattr(args, name)
    overrides = {"kl_mode": args.kl, "lambda_kl": args.lambda_kl, "lambda_vp": args.lambda_vp, "steps": args.steps,
                 "batch_size": args.batch_size, "seq_len": args.seq_len, "lr": args.lr, "seed": args.seed,
                 "fps": args.fps, "device": args.device, "precision": args.precision,
                 "rec_units": getattr(args, "rec_units", None), "mirror": args.mirror}
    tcfg = dataclasses.replace(tcfg, **{k: v for k, v in overrides.items() if v is not None})
    try:
        mcfg = VRNNConfig(**model_kw)
    except ValueError as e:
        raise CliError(str(e)) from e
    problem = device_problem(tcfg.device)
    if problem:  # a checkpoint trained on a GPU, resumed where there is none
        raise CliError(f"device {problem} (the device --resume {args.resume} trained on); pass --device cpu")
    for name in ("steps", "batch_size", "seq_len"):
        if getattr(tcfg, name) < (2 if name == "seq_len" else 1):
            raise CliError(f"--{name.replace('_', '-')} must be at least {2 if name == 'seq_len' else 1}, "
                           f"got {getattr(tcfg, name)}")
    if not tcfg.lr > 0:
        raise CliError(f"--lr must be positive, got {tcfg.lr}")
    return mcfg, tcfg


def cmd_train(args) -> int:
    # under torchrun: join the group first (every rank runs this same command)
    ctx = distributed.init_from_env(args.device or "cpu")
    try:
        return _train(args, ctx)
    finally:
        distributed.close()


def _train(args, ctx) -> int:
    if args.threads:
        torch.set_num_threads(args.threads)
    main_rank = ctx is None or ctx.main
    _check_outputs([("--out", Path(args.out))], args.force)  # before minutes of training, not after
    args.outputs = Outputs([("--out", Path(args.out))])
    mcfg, tcfg = _model_and_train_configs(args)
    if ctx is not None and tcfg.batch_size % ctx.world_size:
        raise CliError(f"--batch-size {tcfg.batch_size} must be a multiple of the {ctx.world_size} processes")
    pose_prior = None
    if tcfg.lambda_vp > 0:
        try:
            pose_prior = load_pose_prior()
        except FileNotFoundError as e:
            raise CliError(f"{e}; or train without the pose prior: --lambda-vp 0") from e
    torch.manual_seed(tcfg.seed)  # the initial weights
    model = TwoStreamVRNN(mcfg)
    n_params = sum(p.numel() for p in model.parameters())
    if args.data is None:
        clips = load_split("train", fps=tcfg.fps)
        what = f"{len(clips)} training clips (+ mirrors)"
    else:
        try:
            clips = PreparedClips(args.data, "train", mirror=tcfg.mirror, floor_height=mcfg.floor_height)
        except ValueError as e:
            raise CliError(str(e)) from None
        if clips.fps != tcfg.fps:
            raise CliError(f"--data {args.data} was prepared at {clips.fps:g} fps, the model trains at {tcfg.fps:g}; "
                           f"pass --fps {clips.fps:g} or prepare again with --fps {tcfg.fps:g}")
        what = f"{len(clips)} training clips of {args.data} ({clips.frames / tcfg.fps / 3600:.2f} h with mirrors)"
    longest = _longest_clip(clips)
    if tcfg.seq_len > longest:
        raise CliError(f"--seq-len {tcfg.seq_len}: no training clip has {tcfg.seq_len} frames "
                       f"(the longest has {longest} at {tcfg.fps:g} fps)")
    memory = ""
    if torch.device(tcfg.device).type == "cpu":  # on a GPU the activations are in its memory (main: OutOfMemoryError)
        here = int(os.environ.get("LOCAL_WORLD_SIZE", "1")) if ctx is not None else 1  # torchrun's processes here
        need = _check_memory(here * train_memory(model, tcfg, ctx), f"{tcfg.batch_size} x {tcfg.seq_len} frames a step",
                             "a smaller --batch-size or --seq-len")
        memory = f"; peak memory about {memory_text(resident_memory() + need // here)}"
    procs = "" if ctx is None else f" in {ctx.world_size} processes"
    if main_rank:
        print(f"training TwoStreamVRNN ({mcfg.rnn}, alpha={mcfg.alpha}, {n_params / 1e6:.2f} M parameters) on "
              f"{what} for {tcfg.steps} steps of {tcfg.batch_size} x {tcfg.seq_len} "
              f"frames{procs}, KL {tcfg.kl_mode}, seed {tcfg.seed}{memory}", flush=True)
    start = time.perf_counter()
    args.step = (0, tcfg.steps)

    def count(step, _parts):  # the step a Ctrl-C stops at
        args.step = (step + 1, tcfg.steps)

    result = train(model, clips, tcfg, pose_prior=pose_prior, resume=args.resume, progress=not args.no_progress,
                   callback=count)
    seconds = time.perf_counter() - start
    out = Path(args.out)
    if main_rank:
        args.step = None  # trained: an interruption now is one of the write
        args.outputs.write("--out", out, result.save, out)  # atomic: --resume a.pt --out a.pt keeps a.pt
        print(summarize_history(result.history, result.step, seconds))
        print(f"wrote {out}")
    return 0


def _longest_clip(clips) -> int:
    """Frames of the longest training clip (a list of Motions or a PreparedClips)."""
    if isinstance(clips, PreparedClips):
        return int(clips.window_counts(1).max())  # a clip of T frames has T windows of one frame
    return max(len(c) for c in clips)


def train_memory(model, tcfg: TrainConfig, ctx=None) -> int:
    """Bytes of memory ``train`` needs beyond what the process holds with the model and the data
    loaded (``TRAIN_*``): the optimiser's state, and a step's activations, which grow with the window
    frames of the batch (under torchrun, one process's share of it) and the widths of the cells."""
    c = model.config
    n_params = sum(p.numel() for p in model.parameters())
    rows = tcfg.batch_size if ctx is None else -(-tcfg.batch_size // ctx.world_size)
    per_frame = TRAIN_FRAME + TRAIN_HIDDEN * (c.trans_hidden + c.pose_hidden)
    return int(TRAIN_BASE + TRAIN_PARAM * n_params + rows * tcfg.seq_len * per_frame)


def cmd_prepare(args) -> int:
    start = time.perf_counter()
    args.interrupt_note = f"{args.out} keeps the files converted so far; the same command goes on from them"
    print(f"preparing {args.source} -> {args.out} at {args.fps:g} fps ({args.workers} workers)", flush=True)
    try:
        r = prepare_dataset(args.source, args.out, fps=args.fps, mirror=not args.no_mirror, workers=args.workers,
                            val_fraction=args.val_fraction, test_fraction=args.test_fraction,
                            progress=not args.no_progress)
    except ValueError as e:
        raise CliError(str(e)) from None
    idx = r.index
    per = {s: sum(c["frames"] for c in idx["clips"] if c["split"] == s and c["variant"] == 0) / idx["fps"] / 3600
           for s in ("train", "val", "test")}  # hours of motion, mirror images not counted
    print(f"{idx['files'] - len(r.failed)} of {idx['files']} files kept "
          f"({r.converted} read now, {r.reused} done before), "
          f"{len(r.failed)} skipped; {idx['frames']} frames" + (" with mirrors" if idx["mirror"] else "")
          + "; hours of motion: " + ", ".join(f"{s} {h:.2f}" for s, h in per.items())
          + f" ({', '.join(f'{len(v)} {s} subjects' for s, v in idx['splits'].items())}); "
            f"{time.perf_counter() - start:.1f} s")
    print(f"wrote {Path(args.out) / 'index.json'}")
    return 0


def summarize_history(history: dict[str, list[float]], step: int, seconds: float, last: int = 20) -> str:
    """One-paragraph summary of a training history: the losses averaged over the last steps."""
    h = {k: v[-last:] for k, v in history.items() if v}
    if not h:
        return f"no training steps run (already at step {step}); {seconds:.1f} s"

    def avg(k):
        return sum(h[k]) / len(h[k]) if k in h else float("nan")

    n = len(h.get("loss", []))
    parts = [f"loss {avg('loss'):.4g}", f"rec {avg('rec'):.4g}", f"KL term {avg('kl'):.4g}"]
    if "kl_raw_0" in h:
        parts.append(f"raw KL per sequence: translation {avg('kl_raw_0'):.3g}, pose {avg('kl_raw_1'):.3g} nats")
    if "vp" in h:
        parts.append(f"vp {avg('vp'):.3g}")
    return f"step {step}: mean of the last {n} steps: " + ", ".join(parts) + f"; {seconds:.1f} s"


# ---------------------------------------------------------------------------- generate
def output_paths(path: str | Path, n_samples: int) -> list[Path]:
    """``m.npz`` -> [m.npz] for one sample, [m_sample0.npz, m_sample1.npz, ...] for several."""
    path = Path(path)
    if n_samples == 1:
        return [path]
    return [path.with_name(f"{path.stem}_sample{k}{path.suffix}") for k in range(n_samples)]


def _check_outputs(outputs: list[tuple[str, Path]], force: bool, inputs: tuple = ()) -> None:
    """Refuse, before any work, outputs that cannot be written, exist (without ``--force``), are
    named twice, or are one of the command's ``inputs`` (replacing the seed clip or the
    checkpoint the motion comes from is never what was meant)."""

    ins = {Path(p).resolve() for p in inputs if p is not None}
    seen: dict[Path, str] = {}
    for flag, path in outputs:
        key = path.resolve()
        if key in ins:
            raise CliError(f"{flag} {path} is also an input of this command; write the output elsewhere")
        if key in seen:
            raise CliError(f"{flag} {path}: the same file as {seen[key]}")
        seen[key] = flag
        try:
            check_writable(path, what=flag, force=force)
        except OSError as e:
            raise CliError(str(e)) from None


def _load_seed(name: str, fps: float):
    """The seed clip at the model's fps: a shipped sample name or an .npz/.bvh path."""

    p = Path(name)
    if p.suffix.lower() in (".npz", ".bvh"):
        if not p.is_file():
            raise CliError(f"seed clip file {p} not found")
        m = load_amass(p) if p.suffix.lower() == ".npz" else load_bvh(p)
    elif name in list_samples():
        m = load_sample(name)
    else:
        raise CliError(f"unknown seed clip {name!r}; available: {', '.join(list_samples())} "
                       f"(or a path to an AMASS .npz / .bvh file)")
    return m.resample(fps) if m.fps != fps else m


def cmd_generate(args) -> int:
    if args.threads:
        torch.set_num_threads(args.threads)
    outputs = []
    for flag, path, ext in (("--out", args.out, ".npz"), ("--bvh", args.bvh, ".bvh"), ("--gif", args.gif, ".gif")):
        if path is not None and Path(path).suffix.lower() != ext:
            raise CliError(f"{flag} {path}: the file name must end in {ext}")
        if path is not None:
            outputs += [(flag, p) for p in output_paths(path, args.samples)]
    seed_file = args.seed_clip if Path(args.seed_clip).suffix.lower() in (".npz", ".bvh") else None
    _check_outputs(outputs, args.force, inputs=(seed_file, args.checkpoint))
    args.outputs = Outputs(outputs)
    device = args.device or "cpu"
    model = load_pretrained(device) if args.checkpoint is None else load_checkpoint(args.checkpoint, device=device)
    source = "the pretrained model" if args.checkpoint is None else args.checkpoint
    fps = model_fps(model, 30.0)
    n_frames = args.frames if args.frames is not None else int(round(args.minutes * 60 * fps))
    if n_frames < 1:
        raise CliError(f"nothing to generate: {n_frames} frames (use --frames N or --minutes M > 0)")
    if n_frames * args.samples > MAX_FRAMES:
        raise CliError(f"{args.samples} x {n_frames} frames is more than this command generates at once "
                       f"({MAX_FRAMES} frames, {MAX_FRAMES / fps / 3600:.1f} h at {fps:g} fps)")

    clip = _load_seed(args.seed_clip, fps)
    T, s, P = len(clip), args.seed_frame, args.prefix_frames
    if not 0 <= s < T:
        raise CliError(f"--seed-frame {s} out of range: {clip.name} has {T} frames at {fps:g} fps (0..{T - 1})")
    if s + P > T:
        raise CliError(f"--seed-frame {s} with --prefix-frames {P} needs frames {s}..{s + P - 1}, "
                       f"but {clip.name} has {T} frames at {fps:g} fps")
    seed_motion = clip[s : s + P]
    need = generate_memory(P + n_frames, args.samples, bvh=args.bvh is not None, gif=args.gif is not None,
                           assessed=(P + n_frames - 1) / fps >= CALIBRATION_MIN_S)
    peak = resident_memory() + _check_memory(need, f"{args.samples} x {n_frames} frames", "fewer --frames or --samples")
    print(f"generating {args.samples} x {n_frames} frames ({n_frames / fps / 60:.3g} min at {fps:g} fps) with "
          f"{source}, seeded by {clip.name} frames {s}..{s + P - 1}, seed {args.seed}; peak memory about "
          f"{memory_text(peak)}", flush=True)
    start = time.perf_counter()
    gravity = None if args.no_gravity else GRAVITY
    motions = rollout(model, seed_motion, n_frames, n_samples=args.samples, seed=args.seed, device=device,
                      progress=not args.no_progress, gravity=gravity)
    seconds = time.perf_counter() - start
    loop = generation_path(model, args.samples, device, gravity=gravity is not None)
    print(f"generated {args.samples * n_frames} frames in {seconds:.1f} s "
          f"({args.samples * n_frames / max(seconds, 1e-9):.0f} frames/s; {loop} loop, "
          f"{'no gravity' if gravity is None else 'with gravity'})")
    for m in motions:
        if not (torch.isfinite(m.trans).all() and torch.isfinite(m.rot).all()):
            raise CliError(f"{m.name}: the rollout produced NaN/inf; nothing written")

    out = args.outputs
    for m, p in zip(motions, output_paths(args.out, args.samples)):
        out.write("--out", p, save_amass, m, p)
    if args.bvh is not None:
        for m, p in zip(motions, output_paths(args.bvh, args.samples)):
            out.write("--bvh", p, save_bvh, m, p)
    if args.gif is not None:
        # matplotlib draws a 3D frame slowly (docs/PERFORMANCE.md): a GIF of the first seconds, every k-th frame
        n_gif = min(len(motions[0]), P + int(round(args.gif_seconds * fps)))
        stride = max(1, int(round(fps / args.gif_fps)))
        for m, p in zip(motions, output_paths(args.gif, args.samples)):
            out.write("--gif", p, save_gif, m[:n_gif], p, given_frames=P, stride=stride)
    for p in out.written:
        print(f"wrote {p}")
    _print_plausibility(motions)
    return 0


def generate_memory(frames: int, samples: int, bvh: bool = False, gif: bool = False, assessed: bool = True) -> int:
    """Bytes of memory ``generate`` needs beyond what it holds once the model and the seed are
    loaded, for ``samples`` motions of ``frames`` frames each (the seed's included), measured
    (``GEN_*``). The motions are held to the end; the steps after the rollout (the BVH, the GIF,
    the plausibility verdict) run one at a time, so the largest of their transients counts."""
    after = [GEN_GIF if gif else 0.0, GEN_BVH * frames if bvh else 0.0]
    if assessed:
        after += [GEN_REFERENCE, GEN_ASSESS * frames]
    return int(GEN_HELD * frames * samples + max(after))


def _check_memory(need: int, what: str, instead: str) -> int:
    """``need`` (bytes, estimated) if this machine has that much memory available; a CliError
    stating the estimate and the limit otherwise, before the work starts (a command that outgrows
    the memory is killed by the system, or swaps the machine to a halt)."""
    have = available_memory()
    if have is not None and need > have:
        raise CliError(f"{what} need about {memory_text(need)} of memory (estimated) and this machine has "
                       f"{memory_text(have)} available; ask for {instead}")
    return need


class Outputs:
    """The files a command writes, in order, and which of them it has written: what the one line
    that ends an interrupted or failed command says was written and was kept."""

    def __init__(self, outputs: list[tuple[str, Path]]):
        self.outputs = [(flag, Path(p)) for flag, p in outputs]
        self.existed = {p: p.exists() for _, p in self.outputs}
        self.written: list[Path] = []

    def write(self, flag: str, path: Path, save, *args, **kwargs) -> None:
        """``save(*args, **kwargs)``, an atomic writer of ``path``; an OSError (a full disk, a
        file-size limit) becomes a CliError naming the file and what the command leaves behind."""
        try:
            save(*args, **kwargs)
        except OSError as e:
            raise CliError(f"{flag} {path}: cannot write it ({e.strerror or e}); {self.report()}") from None
        self.written.append(path)

    def report(self) -> str:
        """"wrote a.npz; b.bvh kept as it was", "nothing written; a.pt kept as it was", ..."""
        kept = [p for _, p in self.outputs if p not in self.written and self.existed[p]]
        parts = [f"wrote {_names(self.written)}" if self.written else "nothing written"]
        if kept:
            parts.append(f"{_names(kept)} kept as {'it was' if len(kept) == 1 else 'they were'}")
        return "; ".join(parts)


def _names(paths: list[Path], most: int = 3) -> str:
    shown = ", ".join(map(str, paths[:most]))
    return shown if len(paths) <= most else f"{shown} and {len(paths) - most} more"


def _interrupted(args) -> str:
    """The line a Ctrl-C ends a command with: where it stopped, what it wrote and kept."""
    step = getattr(args, "step", None)
    where = f" at step {step[0]} of {step[1]}" if step else ""
    outputs = getattr(args, "outputs", None)
    note = getattr(args, "interrupt_note", None)
    return f"interrupted{where}: {note or (outputs.report() if outputs else 'nothing written')}"


def _print_plausibility(motions) -> None:
    """The ``lab.eval.plausibility.assess`` verdict: the table for the first sample, one line for the others."""

    if motions[0].duration < CALIBRATION_MIN_S:
        print(f"plausibility: not assessed (the motion lasts {motions[0].duration:.1f} s; the thresholds are "
              f"calibrated on real clips of >= {CALIBRATION_MIN_S:g} s)")
        return
    try:
        ref = corpus_reference()
    except (FileNotFoundError, OSError) as e:
        print(f"plausibility: not assessed (no reference corpus: {e})")
        return
    for i, m in enumerate(motions):
        v = assess(m, ref)
        if i == 0:
            print(v.table())
        else:
            print(f"plausibility of {m.name}: {'PASS' if v.ok else 'FAIL'}"
                  + (f" ({', '.join(v.failed())})" if v.failed() else ""))


# -------------------------------------------------------------------------- delegation
def _delegate(main, argv: list[str], name: str) -> int:
    """Run a runner's own command line (``lab.runs.experiments.main``, ``lab.runs.ablation.main``)."""
    try:
        return int(main(argv) or 0)
    except SystemExit as e:  # argparse's --help / usage errors inside the delegate
        return e.code if isinstance(e.code, int) else (0 if e.code is None else 2)
    except KeyboardInterrupt:
        print(f"{PROG} {name}: interrupted: every file it wrote is whole, every other as it was", file=sys.stderr)
        return 130


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``python -m lab``; returns the exit status (0 ok, 2 bad input)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "experiments":
        return _delegate(experiments.main, argv[1:], "experiments")
    if argv and argv[0] == "ablations":
        return _delegate(ablation.main, argv[1:], "ablations")
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:  # --help (0) or a usage error (2, message already printed)
        return int(e.code or 0)

    try:
        return {"train": cmd_train, "generate": cmd_generate, "prepare": cmd_prepare}[args.command](args)
    except (CliError, FileNotFoundError, CheckpointError, MotionFormatError, TrainingDiverged) as e:
        print(f"{PROG} {args.command}: error: {e}", file=sys.stderr)
        return 2
    except torch.cuda.OutOfMemoryError as e:  # the GPU's memory is not estimated beforehand: its own error says it
        print(f"{PROG} {args.command}: error: out of GPU memory ({str(e).splitlines()[0]}); ask for a smaller "
              "--batch-size or --seq-len (train), fewer --samples (generate)", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # Ctrl-C: one line, not a traceback; every write is atomic, so this is all of it
        print(f"{PROG} {args.command}: {_interrupted(args)}", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
