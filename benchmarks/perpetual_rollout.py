"""Does the shipped C-model perform perpetual motion, and how fast? (``make benchmark``)

    .venv/bin/python benchmarks/perpetual_rollout.py [--minutes 10] [--threads 1] [--seed 0]

From the first frame of each test clip (run, dance_b, spinkick) the pretrained model
(``lab.models.load_pretrained``) generates a ``--minutes``-long rollout at its training fps,
batch 1. For each rollout it prints PASS/FAIL for the criteria of issue 4 (definitions in
``lab.rollout_stats``):

    finite         every value finite
    height         pelvis height within the training data's range +- 0.2 m for >= 99% of frames
    moving         joint-rotation std over the last minute >= 25% of the training data's and
                   >= 25% of the rollout's first minute
    not exploding  >= 99% of frames have every joint's angular speed <= 1.5 x the training
                   data's 99.9th percentile
    speed          the 10-minute rollout at batch 1 takes <= 10 s (wall clock, this machine)

then the batched throughput (frames/s with 32 samples), the model's FLOPs per frame, and the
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

from lab.data import load_sample, load_split
from lab.generate import rollout
from lab.models import load_pretrained
from lab.rollout_stats import reference_stats, verdict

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
    ref = reference_stats(load_split("train", fps=fps), fps=fps)
    print(f"machine: {cpu_name()}, {os.cpu_count()} logical CPUs, torch {torch.__version__}, "
          f"{torch.get_num_threads()} thread(s), Python {platform.python_version()}")
    print(f"model: {type(model).__name__} {model.config}, {model.num_parameters()} parameters, {fps:g} fps")
    print(f"training data: pelvis height [{ref.height_min:.3f}, {ref.height_max:.3f}] m, pose std {ref.pose_std:.4f}, "
          f"angular speed p99.9 {ref.angular_speed_p999:.2f} rad/s")
    print(f"rollouts: {args.minutes:g} min = {n_frames} frames from the first frame of each test clip, seed {args.seed}\n")

    rows, all_pass = [], True
    for name in TEST_CLIPS:
        seed_clip = load_sample(name)
        seed_clip = seed_clip.resample(fps) if seed_clip.fps != fps else seed_clip
        t = time.perf_counter()
        m = rollout(model, seed_clip[:1], n_frames, n_samples=1, seed=args.seed)[0]
        seconds = time.perf_counter() - t
        v = verdict(m, ref)
        checks = {
            "finite": v["finite"],
            "height": v["height_ok"],
            "moving": v["moving_ok"],
            "not exploding": v["not_exploding_ok"],
            "speed": seconds <= limit,
        }
        all_pass &= all(checks.values())
        print(f"{name}:")
        print(f"  finite         {'PASS' if checks['finite'] else 'FAIL'}")
        if v["finite"]:
            print(f"  height         {'PASS' if checks['height'] else 'FAIL'}  {100 * v['height_in_range_frac']:.2f}% of "
                  f"frames in [{ref.height_min - 0.2:.2f}, {ref.height_max + 0.2:.2f}] m (need >= 99%)")
            print(f"  moving         {'PASS' if checks['moving'] else 'FAIL'}  last-minute pose std {v['pose_std_last']:.4f}"
                  f" = {100 * v['last_vs_data']:.0f}% of data's, {100 * v['last_vs_first']:.0f}% of first minute's "
                  f"(need >= 25% of both)")
            print(f"  not exploding  {'PASS' if checks['not exploding'] else 'FAIL'}  {100 * v['angular_ok_frac']:.2f}% "
                  f"of frames with all joints <= {1.5 * ref.angular_speed_p999:.1f} rad/s (need >= 99%)")
        print(f"  speed          {'PASS' if checks['speed'] else 'FAIL'}  {seconds:.2f} s for {n_frames} frames "
              f"({n_frames / seconds:.0f} frames/s; need <= {limit:g} s)")
        rows.append((name, v, seconds, checks))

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

    print("\n| clip | finite | height in range | last-min std / data | last / first min | angular ok | seconds "
          "| verdict |")
    print("|---|---|---|---|---|---|---|---|")
    for name, v, seconds, checks in rows:
        if v["finite"]:
            print(f"| {name} | yes | {100 * v['height_in_range_frac']:.2f}% | {100 * v['last_vs_data']:.0f}% | "
                  f"{100 * v['last_vs_first']:.0f}% | {100 * v['angular_ok_frac']:.2f}% | {seconds:.2f} | "
                  f"{'PASS' if all(checks.values()) else 'FAIL'} |")
        else:
            print(f"| {name} | NO | - | - | - | - | {seconds:.2f} | FAIL |")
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
