"""How fast does generation run here, against what the machine can do?

    .venv/bin/python benchmarks/generation_speed.py [--checkpoint PATH] [--batches 1,32,512]
                                                    [--threads 1,2] [--repeats 3]

For the shipped model (or ``--checkpoint``), without gravity (the loops alone):

1. FLOPs per frame and sample: *useful*, 2 x the nonzero weights one generation step multiplies;
   *executed*, 2 x every weight of the fused matrices the compiled loop multiplies
   (``lab.models.vrnn_compiled``; their block-diagonal zeros included);
2. the float32 matmul peak, measured (torch, 2048^3, best of 5) at each thread count;
3. frames/s of every generation loop that runs the model (``lab.generate.generation_path``:
   reference and compiled; each forced at every batch) at each ``--batches`` and
   ``--threads``: the median and the min-max of ``--repeats`` runs, and the fraction of the
   peak that the median reaches in executed FLOPs;
4. the time floor of 10 minutes at batch 1: executed FLOPs x frames / peak, beside the fastest
   loop's time;
5. the row ``matmuls alone (torch)``: a step's matrix products and nothing else, timed like the
   loops. It is the ceiling of every loop that calls torch's matmul on these matrices, and its
   ratio to the reference bounds what such a loop can gain (at batch 1 it is mostly torch's cost
   per call, which the compiled loop does not pay: it multiplies in its own code);
6. each rollout's time *outside the loop* (``rollout`` less its ``rollout_features`` call: the
   seed's canonical frame and, mostly, every generated frame's way back to the world as a
   ``Motion``), which every loop pays alike, and with it the most a rollout can gain from any
   loop that runs at the matmuls-alone speed.

Each thread count runs in a process of its own, started with OMP/OpenBLAS/MKL/numba thread
variables set (numpy's BLAS cannot change its thread count once loaded).
Nothing is asserted: the figures are printed with the machine (on a shared machine they move
with the other jobs; compare ratios within one run).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from unittest import mock

import numpy as np
import torch

import lab.generate
from lab.data import load_sample
from lab.generate import PATHS, generation_path, rollout, seed_features
from lab.models import load_checkpoint, load_pretrained
from lab.models.vrnn_compiled import CompiledRollout, supports
from lab.utils import cpu_name

sys.path.insert(0, str(Path(__file__).resolve().parent))
from perpetual_rollout import matmul_peak_flops  # noqa: E402  (benchmarks/ is not a package)

THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")
SAMPLE_FRAMES = 7200  # sample-frames per timed run (frames x batch), and at least MIN_FRAMES frames:
MIN_FRAMES = 300  # a rollout call's fixed costs (seed, warm-up, world frame) are spread over 10 s of motion


def _model(checkpoint):
    return load_checkpoint(checkpoint) if checkpoint else load_pretrained()


def step_matrices(model) -> list[np.ndarray] | None:
    """The (in, out) float32 matrices one generation step of the compiled loop multiplies (the fused
    ones; None where the compiled loop does not run the model)."""
    if supports(model) is not None:
        return None
    prefix = seed_features(model, load_sample("walk").resample(30.0)[:1])[0][None].float()
    with torch.inference_mode():
        state = model.warm_up(model.conform_seed(prefix), None)
        x, state = model.step(prefix[:, -1], state, torch.zeros(1, model.noise_dim))
        loop = CompiledRollout(model, x, state)
    mats = [loop.W_emb, loop.W_din, loop.dec[0], loop.W_h_hh, loop.W_o]
    if not model.config.posterior_sees_next:  # z from the encoder's posterior
        mats += [loop.enc[0], loop.enc[1], loop.W_post]
    return mats


def step_flops(model) -> tuple[int, int] | None:
    """(useful, executed) FLOPs of one generation step of one sample, from the matrices the compiled
    loop multiplies (None where the compiled loop does not run the model)."""
    mats = step_matrices(model)
    if mats is None:
        return None
    return 2 * sum(int(np.count_nonzero(m)) for m in mats), 2 * sum(m.size for m in mats)


MATMULS = "matmuls alone (torch)"  # a step's matrix products and nothing else: the ceiling row


def matmuls_alone(mats: list[np.ndarray], batch: int, n: int) -> None:
    """n steps of nothing but one step's matrix products at ``batch`` (torch, as the reference
    multiplies): what every loop that calls torch's matmul on these matrices spends at least."""
    ws = [torch.from_numpy(m) for m in mats]
    xs = [torch.rand(batch, m.shape[0]) for m in mats]
    outs = [torch.empty(batch, m.shape[1]) for m in mats]
    for _ in range(n):
        for x, w, o in zip(xs, ws, outs):
            torch.mm(x, w, out=o)


def worker(threads: int, batches: list[int], repeats: int, checkpoint) -> dict:
    """One thread count's figures (run in a process whose thread variables are set)."""
    torch.set_num_threads(threads)
    model = _model(checkpoint)
    seed = load_sample("walk").resample(30.0)[:1]
    loops = []
    for path in PATHS[1:]:
        try:
            generation_path(model, 1, path=path)
            loops.append(path)
        except ValueError:
            pass

    def run(path, n, batch, s):
        if path == MATMULS:
            return matmuls_alone(mats, batch, n)
        return rollout(model, seed, n, n_samples=batch, seed=s, path=path, gravity=None)

    in_loop = [0.0]  # seconds spent in rollout_features (the loop) since the last reset
    rollout_features = lab.generate.rollout_features

    def timed_rollout_features(*args, **kwargs):
        t = time.perf_counter()
        try:
            return rollout_features(*args, **kwargs)
        finally:
            in_loop[0] += time.perf_counter() - t

    mats = step_matrices(model)
    if mats is not None:
        loops.append(MATMULS)
    for path in loops:  # warm up: the compiled loop compiles (or loads numba's cache) here
        run(path, 2, 1, 0)
    out = {"threads": threads, "peak": matmul_peak_flops(), "runs": []}
    with mock.patch.object(lab.generate, "rollout_features", timed_rollout_features):
        for batch in batches:
            n = max(MIN_FRAMES, SAMPLE_FRAMES // batch)
            times = {p: [] for p in loops}
            loop_times = {p: [] for p in loops}
            for _ in range(repeats):  # the loops alternated, so that the machine's load falls on each alike
                for path in loops:
                    in_loop[0] = 0.0
                    t = time.perf_counter()
                    run(path, n, batch, 1)
                    times[path].append(time.perf_counter() - t)
                    loop_times[path].append(in_loop[0] if path != MATMULS else times[path][-1])
            for path in loops:
                out["runs"].append({"loop": path, "batch": batch, "frames": n, "seconds": times[path],
                                    "loop_seconds": loop_times[path]})
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--checkpoint", type=Path, default=None, help="a lab checkpoint (default: the shipped model)")
    ap.add_argument("--batches", default="1,32,512", help="comma-separated batch sizes (default 1,32,512)")
    ap.add_argument("--threads", default="1,2", help="comma-separated thread counts (default 1,2)")
    ap.add_argument("--repeats", type=int, default=3, help="timed runs per loop, batch and thread count (default 3)")
    ap.add_argument("--worker", type=int, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    try:
        batches = [int(b) for b in args.batches.split(",")]
        thread_counts = [int(t) for t in args.threads.split(",")]
    except ValueError:
        ap.error("--batches and --threads take comma-separated integers, e.g. 1,32,512")
    if min(batches) < 1 or min(thread_counts) < 1 or args.repeats < 1:
        ap.error("--batches, --threads and --repeats must be >= 1")
    if args.worker is not None:
        print(json.dumps(worker(args.worker, batches, args.repeats, args.checkpoint)))
        return 0

    model = _model(args.checkpoint)
    flops = step_flops(model)
    print(f"machine: {cpu_name()}, {os.cpu_count()} logical CPUs, load average "
          f"{' '.join(f'{v:.2f}' for v in os.getloadavg())}; torch {torch.__version__}, numpy {np.__version__}")
    print(f"model: {args.checkpoint or 'shipped (load_pretrained)'}, {model.num_parameters()} parameters; "
          "rollouts without gravity, from the first frame of the walk sample")
    if flops is None:
        print("FLOPs per frame: n/a (the compiled loop does not run this model)")
    else:
        print(f"FLOPs per frame and sample: useful {flops[0] / 1e6:.3f} M (nonzero weights), executed "
              f"{flops[1] / 1e6:.3f} M (the fused matrices, {100 * (1 - flops[0] / flops[1]):.0f}% of them zeros)")
    results = []
    for t in thread_counts:
        env = dict(os.environ, **{v: str(t) for v in THREAD_VARS})
        proc = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--worker", str(t),
                               "--batches", args.batches, "--repeats", str(args.repeats)]
                              + (["--checkpoint", str(args.checkpoint)] if args.checkpoint else []),
                              env=env, capture_output=True, text=True, cwd=Path(__file__).resolve().parents[1])
        if proc.returncode != 0:
            print(proc.stderr[-2000:], file=sys.stderr)
            raise SystemExit(f"generation_speed: the {t}-thread worker failed (exit {proc.returncode})")
        results.append(json.loads(proc.stdout.strip().splitlines()[-1]))

    print("\n| threads | matmul peak GFLOP/s | loop | batch | frames/s (median) | min-max | fraction of peak "
          "| the loop alone, frames/s |")
    print("|---|---|---|---|---|---|---|---|")
    best_1 = None
    for r in results:
        for run in r["runs"]:
            fps = [run["batch"] * run["frames"] / s for s in run["seconds"]]
            med = float(np.median(fps))
            frac = "-" if flops is None else f"{100 * med * flops[1] / r['peak']:.2f}%"
            alone = np.median([run["batch"] * run["frames"] / s for s in run["loop_seconds"]])
            print(f"| {r['threads']} | {r['peak'] / 1e9:.1f} | {run['loop']} | {run['batch']} | {med:.0f} | "
                  f"{min(fps):.0f}-{max(fps):.0f} | {frac} | {alone:.0f} |")
            if run["loop"] != MATMULS and run["batch"] == 1 and (best_1 is None or med > best_1[0]):
                best_1 = (med, run["loop"], r["threads"])
    print(f"\n'{MATMULS}': one step's matrix products and nothing else, at the same batch. No loop that calls "
          "torch's matmul on these matrices runs faster, so its ratio to the reference is the most such a loop can "
          "gain (at small batches the row is mostly torch's cost per call, which the compiled loop, multiplying "
          "in its own code, does not pay). 'Outside the loop': a rollout's time less its loop's (rollout_features), "
          "per sample-frame of the reference's runs, mostly the frames' way back to the world; every loop pays it:")
    for r in results:
        med, outside = {}, {}
        for run in r["runs"]:
            sample_frames = run["batch"] * run["frames"]
            med[run["loop"], run["batch"]] = float(np.median([sample_frames / s for s in run["seconds"]]))
            if run["loop"] == "reference":
                outside[run["batch"]] = float(np.median([(s - s_loop) / sample_frames for s, s_loop in
                                                         zip(run["seconds"], run["loop_seconds"])]))
        for b in sorted({b for _, b in med}):
            if (MATMULS, b) in med and ("reference", b) in med:
                fastest = max((v, k[0]) for k, v in med.items() if k[1] == b and k[0] != MATMULS)
                bound = 1 / (outside[b] + 1 / med[MATMULS, b])  # a rollout whose loop is its matmuls alone
                ratio = med[MATMULS, b] / med["reference", b]
                print(f"  {r['threads']} thread(s), batch {b}: matmuls alone {ratio:.2f}x "
                      f"the reference; the fastest loop ({fastest[1]}) {fastest[0] / med['reference', b]:.2f}x; "
                      f"outside the loop {1e6 * outside[b]:.2f} us a frame, so a rollout whose loop ran as fast as "
                      f"the matmuls alone would run {bound / med['reference', b]:.2f}x the reference")
    if flops is not None and best_1 is not None:
        frames = 10 * 60 * 30
        peak = max(r["peak"] for r in results if r["threads"] == 1) if 1 in thread_counts else results[0]["peak"]
        print(f"\n10 min at batch 1 ({frames} frames): time floor {frames * flops[1] / peak:.3f} s at the "
              f"{'1-thread ' if 1 in thread_counts else ''}matmul peak; fastest measured: the {best_1[1]} loop "
              f"on {best_1[2]} thread(s), {frames / best_1[0]:.2f} s "
              f"({frames * flops[1] / peak / (frames / best_1[0]):.1%} "
              "of the floor's speed)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
