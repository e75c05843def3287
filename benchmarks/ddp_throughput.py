"""How fast do ``lab prepare`` and data-parallel training run here? (README: "Training at scale")

    .venv/bin/python benchmarks/ddp_throughput.py [--procs 1,2] [--steps 30] [--batch-size 32] [--seq-len 32]
                                                  [--config small] [--work-dir DIR] [--device cpu]
    .venv/bin/python benchmarks/ddp_throughput.py --write-tree DIR    # only step 1's AMASS tree, to try
                                                                      # `python -m lab prepare` without AMASS

1. prepare: the CMU corpus's training clips (``lab.data.load_corpus("train")``, about 1.5 h)
   are written as an AMASS tree (CMU/<subject>/<clip>_poses.npz) into ``--work-dir`` and
   prepared with ``lab.data.prepare.prepare_dataset`` in 2 worker processes; printed: files, hours
   and frames per second of wall time (a second run shows the resume: nothing to convert).
2. training: for each N in ``--procs``, ``torchrun --standalone --nproc_per_node=N`` runs this
   script's ``--worker`` mode, which trains a TwoStreamVRNN (``--config``, a ``lab.cli``
   preset) on the prepared folder with ``lab.train.train`` for ``--steps`` steps of a global
   batch of ``--batch-size`` x ``--seq-len`` frames (N = 1 without torchrun: the single-process
   path), one torch thread per process. Rank 0 times the steps after the first 5 (warm-up)
   and prints steps/s and training frames/s (global batch x seq_len x steps / s).

Nothing is asserted: the figures are for the README, with the machine, its CPU count and load
average printed beside them (on a shared machine they move with the other jobs).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import torch

from lab import distributed
from lab.cli import MODEL_PRESETS
from lab.data import load_corpus
from lab.data.prepare import PreparedClips, prepare_dataset
from lab.io import save_amass
from lab.models import TwoStreamVRNN, VRNNConfig
from lab.train import TrainConfig, train

WARMUP = 5


def write_corpus_tree(root: Path) -> int:
    """The corpus's training clips as an AMASS tree under ``root``; returns the number of files."""
    clips = load_corpus("train")
    for m in clips:
        d = root / "CMU" / m.name.split("_")[0]
        d.mkdir(parents=True, exist_ok=True)
        save_amass(m, d / f"{m.name}_poses.npz")
    return len(clips)


def bench_prepare(work: Path, workers: int) -> Path:
    src, out = work / "amass", work / "prepared"
    if not src.is_dir():
        n = write_corpus_tree(src)
        print(f"wrote {n} corpus clips as an AMASS tree in {src}", flush=True)
    shutil.rmtree(out, ignore_errors=True)
    for attempt in ("first run", "second run (resume)"):
        t = time.perf_counter()
        r = prepare_dataset(src, out, workers=workers, progress=False, log=lambda line: None)
        s = time.perf_counter() - t
        hours = r.index["frames"] / r.index["fps"] / 3600 / (2 if r.index["mirror"] else 1)
        print(f"prepare, {attempt}: {r.index['files']} files ({hours:.2f} h of motion, {r.index['frames']} frames with "
              f"mirrors), {r.converted} converted, in {s:.1f} s: {r.index['files'] / s:.1f} files/s, "
              f"{hours * 3600 / s:.0f} s of motion per s, {workers} workers", flush=True)
    return out


def worker(args) -> None:
    """One torchrun rank (or the single process): train and time the steps."""
    torch.set_num_threads(1)
    ctx = distributed.init_from_env(args.device)
    try:
        cfg = TrainConfig(steps=args.steps, batch_size=args.batch_size, seq_len=args.seq_len, lambda_vp=0.0,
                          device=args.device)
        torch.manual_seed(cfg.seed)
        model = TwoStreamVRNN(VRNNConfig(**MODEL_PRESETS[args.config]))
        clips = PreparedClips(args.data, "train")
        times = []
        train(model, clips, cfg, progress=False, callback=lambda step, rec: times.append(time.perf_counter()))
        if ctx is None or ctx.main:
            n = len(times) - 1 - WARMUP
            s = times[-1] - times[WARMUP]
            world = 1 if ctx is None else ctx.world_size
            print(json.dumps({"procs": world, "steps_per_s": n / s,
                              "frames_per_s": n * cfg.batch_size * cfg.seq_len / s,
                              "params": sum(p.numel() for p in model.parameters())}), flush=True)
    finally:
        distributed.close()


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--procs", default="1,2", help="process counts to time, comma-separated (default 1,2)")
    p.add_argument("--steps", type=int, default=30)
    p.add_argument("--batch-size", type=int, default=32, help="the global batch (default 32)")
    p.add_argument("--seq-len", type=int, default=32)
    p.add_argument("--config", default="small", choices=[k for k in MODEL_PRESETS if k != "shipped"])
    p.add_argument("--device", default="cpu")
    p.add_argument("--prepare-workers", type=int, default=2)
    p.add_argument("--work-dir", default=None, help="where the AMASS tree and the prepared "
                                                    "folder go (default: a temp dir)")
    p.add_argument("--write-tree", metavar="DIR", default=None,
                   help="only write the corpus's training clips as an AMASS tree into DIR, and stop")
    p.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--data", default=None, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.worker:
        worker(args)
        return 0
    if args.write_tree:
        n = write_corpus_tree(Path(args.write_tree))
        print(f"wrote {n} corpus clips as an AMASS tree in {args.write_tree}")
        return 0
    if args.steps <= WARMUP + 1:
        p.error(f"--steps must be more than {WARMUP + 1} (the first {WARMUP} are warm-up)")

    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, load average "
          f"{', '.join(f'{x:.2f}' for x in os.getloadavg())}; torch {torch.__version__}", flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(args.work_dir or tmp)
        data = bench_prepare(work, args.prepare_workers)
        exe = shutil.which("torchrun", path=os.path.dirname(sys.executable))
        torchrun = [exe] if exe else [sys.executable, "-m", "torch.distributed.run"]
        common = [__file__, "--worker", "--data", str(data), "--steps", str(args.steps),
                  "--batch-size", str(args.batch_size), "--seq-len", str(args.seq_len),
                  "--config", args.config, "--device", args.device]
        env = {**os.environ, "OMP_NUM_THREADS": "1"}
        env.pop("WORLD_SIZE", None)
        for n in (int(x) for x in args.procs.split(",")):
            cmd = [sys.executable, *common] if n == 1 else [*torchrun, "--standalone", f"--nproc_per_node={n}", *common]
            r = subprocess.run(cmd, capture_output=True, text=True, env=env)
            lines = [ln for ln in r.stdout.splitlines() if ln.startswith("{")]
            if r.returncode != 0 or not lines:
                print(f"{n} process(es): failed (exit {r.returncode})\n{r.stderr[-2000:]}")
                return 1
            res = json.loads(lines[-1])
            print(f"train, {n} process(es){' (torchrun, gloo)' if n > 1 else ' (no torchrun)'}: "
                  f"{res['steps_per_s']:.2f} steps/s, {res['frames_per_s']:.0f} frames/s "
                  f"({args.config}, {res['params'] / 1e6:.2f} M parameters, global batch {args.batch_size} x "
                  f"{args.seq_len}, {args.steps - WARMUP - 1} timed steps)", flush=True)
    print(f"load average after: {', '.join(f'{x:.2f}' for x in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
