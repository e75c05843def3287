"""Does the shipped C-model perform perpetual motion, and how fast? (``make benchmark``)

    .venv/bin/python benchmarks/perpetual_rollout.py [--minutes 10] [--threads 1] [--seed 0]

From the first frame of each test clip (run, dance_b, spinkick) the pretrained model
(``lab.models.load_pretrained``) generates a ``--minutes``-long rollout at its training fps,
batch 1. For each rollout it prints every plausibility measure of ``lab.plausibility.assess``
(ground contact, airborne, floor penetration, uprightness, foot skating, jitter, nearest real
pose, freezing, speed distribution, pose spread, loops) with its threshold, calibrated on the
CMU corpus's validation subjects so that real motion passes (definitions and the real-data
figures in ``lab.plausibility``), and

    speed          the 10-minute rollout at batch 1 takes <= 10 s (wall clock, this machine)

A rollout passes if every measure and the speed pass. For comparison, the same measures of two
trivial baselines: the first test clip's first frame held for the whole length ("frozen") and
the clip itself played over and over ("replayed").

It then prints the batched throughput (frames/s with 32 samples), the model's FLOPs per frame, and the
achieved fraction of this machine's matmul peak (measured with a large float32 torch matmul
on the same number of threads). Timings are printed, never asserted by the test suite.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time

import torch

from lab.data import load_sample
from lab.generate import rollout
from lab.models import load_pretrained
from lab.motion import Motion
from lab.plausibility import THRESHOLDS, assess, corpus_reference

TEST_CLIPS = ("run", "dance_b", "spinkick")
SPEED_LIMIT_S = 10.0  # for a 10-minute rollout; scaled with --minutes


def matmul_peak_flops(n: int = 2048, repeats: int = 5) -> float:
    """Best-of-``repeats`` FLOP/s of an (n x n) @ (n x n) float32 matmul (2 n^3 FLOPs)."""
    a, b = torch.randn(n, n), torch.randn(n, n)
    a @ b  # warm up (allocation, thread pool)
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        a @ b
        best = min(best, time.perf_counter() - t)
    return 2 * n**3 / best


def cpu_name() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def baselines(clip, n_frames: int) -> list:
    """The trivial baselines: ``clip``'s first frame held, and ``clip`` replayed, ``n_frames`` long."""
    frozen = Motion(clip.trans[:1].repeat(n_frames, 1), clip.rot[:1].repeat(n_frames, 1, 1, 1), clip.fps,
                    clip.skeleton, "frozen")
    k = -(-n_frames // len(clip))
    step = clip.trans[-1] - clip.trans[0] + (clip.trans[1] - clip.trans[0])  # one frame's step across the seam
    step[2] = 0
    trans = torch.cat([clip.trans + i * step for i in range(k)])[:n_frames]
    replayed = Motion(trans, clip.rot.repeat(k, 1, 1, 1)[:n_frames], clip.fps, clip.skeleton, "replayed")
    return [frozen, replayed]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--minutes", type=float, default=10.0, help="rollout length per test clip (default 10)")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (default 1: fastest for this small model)")
    ap.add_argument("--seed", type=int, default=0, help="rollout noise seed")
    ap.add_argument("--batch", type=int, default=32, help="samples for the batched-throughput figure")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)

    model = load_pretrained()
    fps = float(model.checkpoint_info["train_config"]["fps"])
    n_frames = int(round(args.minutes * 60 * fps))
    limit = SPEED_LIMIT_S * args.minutes / 10.0
    t = time.perf_counter()
    ref = corpus_reference()
    print(f"machine: {cpu_name()}, {os.cpu_count()} logical CPUs, torch {torch.__version__}, "
          f"{torch.get_num_threads()} thread(s), Python {platform.python_version()}")
    print(f"model: {type(model).__name__} {model.config}, {model.num_parameters()} parameters, {fps:g} fps")
    print(f"reference: CMU corpus, {ref.clips} training clips ({ref.frames / ref.fps / 60:.0f} min), held-out "
          f"nearest-pose p95 {ref.nn_heldout_p95:.3f} m, foot skating {ref.skate:.3f} m/s "
          f"(built in {time.perf_counter() - t:.1f} s)")
    print(f"rollouts: {args.minutes:g} min = {n_frames} frames from the first frame of each test clip, seed {args.seed}\n")

    rows, all_pass = [], True
    for name in TEST_CLIPS:
        seed_clip = load_sample(name)
        seed_clip = seed_clip.resample(fps) if seed_clip.fps != fps else seed_clip
        t = time.perf_counter()
        m = rollout(model, seed_clip[:1], n_frames, n_samples=1, seed=args.seed)[0]
        seconds = time.perf_counter() - t
        m.name = name
        v = assess(m, ref)
        checks = {"plausible": v.ok, "speed": seconds <= limit}
        all_pass &= all(checks.values())
        print(v.table())
        print(f"  {'PASS' if checks['speed'] else 'FAIL'}  speed           {seconds:.2f} s for {n_frames} frames "
              f"({n_frames / seconds:.0f} frames/s; need <= {limit:g} s)\n")
        rows.append((name, v, seconds, checks))
    seed_clip = load_sample(TEST_CLIPS[0])
    seed_clip = seed_clip.resample(fps) if seed_clip.fps != fps else seed_clip
    base = [assess(b, ref) for b in baselines(seed_clip, n_frames)]

    # batched throughput
    B, n_b = args.batch, int(round(60 * fps))
    seed_clip = load_sample(TEST_CLIPS[0])
    seed_clip = seed_clip.resample(fps) if seed_clip.fps != fps else seed_clip
    t = time.perf_counter()
    rollout(model, seed_clip[:1], n_b, n_samples=B, seed=args.seed)
    batched_fps = B * n_b / (time.perf_counter() - t)
    flops = model.flops_per_frame()
    peak = matmul_peak_flops()
    single_fps = sum(n_frames / r[2] for r in rows) / len(rows)

    names = [r[0] for r in rows] + [f"{b.motion} ({TEST_CLIPS[0]})" for b in base]
    print("\n| measure | threshold | " + " | ".join(names) + " |")
    print("|---|---|" + "---|" * len(names))
    for key, th in THRESHOLDS.items():
        cells = []
        for v in [r[1] for r in rows] + base:
            r = v[key]
            cells.append("n/a" if not r.applies else f"{r.value:.3g} {'PASS' if r.passed else '**FAIL**'}")
        print(f"| {key} | {th.op} {th.value:g} {th.unit} | " + " | ".join(cells) + " |")
    cells = [f"{r[2]:.2f} {'PASS' if r[3]['speed'] else '**FAIL**'}" for r in rows] + ["-"] * len(base)
    print(f"| seconds (batch 1) | <= {limit:g} s | " + " | ".join(cells) + " |")
    print("| verdict | | " + " | ".join("PASS" if all(r[3].values()) else "FAIL" for r in rows) + " | "
          + " | ".join("PASS" if b.ok else "FAIL" for b in base) + " |")
    print()
    print(f"batch 1 speed:        {single_fps:.0f} frames/s ({n_frames / single_fps:.2f} s per {args.minutes:g} min)")
    print(f"batched throughput:   {batched_fps:.0f} frames/s ({B} samples x {n_b} frames)")
    print(f"FLOPs per frame:      {flops / 1e6:.3f} MFLOP (Linear + RNN matmuls, batch 1)")
    print(f"matmul peak:          {peak / 1e9:.1f} GFLOP/s (2048^3 float32, {torch.get_num_threads()} thread(s))")
    print(f"achieved fraction:    batch 1 {100 * single_fps * flops / peak:.2f}%, batch {B} "
          f"{100 * batched_fps * flops / peak:.2f}% of the matmul peak")
    print(f"\nOVERALL: {'PASS' if all_pass else 'FAIL'}")
    return 0 if all_pass else 1


if __name__ == "__main__":
    sys.exit(main())
