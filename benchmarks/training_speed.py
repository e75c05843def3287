"""How fast does the shipped recipe train now, beside the lab before issue 16? (issue 16, item 1)

    .venv/bin/python benchmarks/training_speed.py [--baseline COMMIT] [--rounds 8] [--chunk 4]
                                                  [--curve-steps 300] [--threads 1]

Three trainings of the shipped C-model recipe (``lab.pretrained.train_shipped``: its model and
training config, the shipped pose prior for L_vp, the corpus's training clips), on ``--threads``
torch threads:

- **old**: the lab at ``--baseline`` (default: the last commit before issue 16's training work),
  unpacked from git into a temporary directory;
- **reference** and **fast**: today's ``lab.train.train`` with ``TrainConfig.path`` =
  "reference" (every term computed on its own, as before) and "fast" (the default).

Speed: one process per variant, all started, then stepped in turn ``--chunk`` steps at a time
for ``--rounds`` rounds (the order rotated every round, a first warm-up round dropped), so that
every variant sees the shared machine's slow spells alike. The recipe's own-rollout ramp is set
to 0, so every step is a late-training step (half the windows continued by the model's own
rollout: the dearest step the recipe takes). A step's time is the gap between two calls of
``train``'s callback, the wait between rounds left out. Printed per variant: the median step
over all rounds, the min-max of the rounds' medians, steps/s and the ratio to old; and the
fast/old ratio round by round.

Loss curve: old and fast each train ``--curve-steps`` steps of the recipe as shipped (its ramp
and schedules scaled to that length) from the same seed; printed: the largest relative
difference of the per-step loss over the first 10 steps and over all, and of the mean loss of
each 50-step window. Float32 sums taken in another order make the two runs drift apart slowly;
the window means are what a learning curve shows.

Each run is a process of its own with OMP/OpenBLAS/MKL/numba thread variables set. Nothing is
asserted: on a shared machine the times move with the other jobs; compare ratios within one run.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

ROOT = Path(__file__).resolve().parent.parent
BASELINE = "7362f2a"  # main before issue 16's training work (2026-12-23)
THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")
WINDOW = 50  # steps per window of the loss-curve comparison


def worker(steps: int, path: str | None, steady: bool, threads: int, chunk: int = 0) -> dict:
    """Train the shipped recipe for ``steps`` steps with the ``lab`` on sys.path; per-step
    seconds and losses. ``path``: TrainConfig.path (None: a lab without it). ``chunk`` > 0:
    after every ``chunk`` steps print their seconds as a JSON line and wait for a line on stdin
    (the parent interleaves the variants that way; the wait is not timed)."""
    import torch

    torch.set_num_threads(threads)
    import lab
    from lab.data import load_corpus
    from lab.models.pose_prior import load_pose_prior
    from lab.models.vrnn import TwoStreamVRNN
    from lab.pretrained import train_shipped as shipped
    from lab.train import train

    clips = load_corpus("train", fps=shipped.FPS)
    prior = load_pose_prior(Path(shipped.__file__).parent / "pose_prior.pt").eval()
    for p in prior.parameters():
        p.requires_grad_(False)
    changes = {"steps": steps} | ({"path": path} if path else {}) | ({"own_rollout_ramp": 0.0} if steady else {})
    cfg = dataclasses.replace(shipped.TRAIN_CONFIG, **changes)
    torch.manual_seed(shipped.SEED)
    model = TwoStreamVRNN(shipped.MODEL_CONFIG)
    seconds, last = [], [time.perf_counter()]

    def tick(step, parts):
        now = time.perf_counter()
        seconds.append(now - last[0])
        if chunk and len(seconds) % chunk == 0:
            print(json.dumps({"seconds": seconds[-chunk:], "lab": lab.__file__}), flush=True)
            sys.stdin.readline()
        last[0] = time.perf_counter()

    if chunk:
        print(json.dumps({"ready": lab.__file__}), flush=True)
        sys.stdin.readline()
        last[0] = time.perf_counter()
    result = train(model, clips, cfg, pose_prior=prior, progress=False, callback=tick)
    return {"seconds": seconds, "loss": result.history["loss"], "lab": lab.__file__}


def _unpack(commit: str, into: Path) -> Path:
    """``lab/`` of ``commit`` under ``into``, beside this checkout's ``data_samples/`` (a link): the
    old lab and today's train on the same clips, whatever the corpus held at ``commit``."""
    archive = into / "tree.tar"
    with archive.open("wb") as f:
        subprocess.run(["git", "-C", str(ROOT), "archive", "--format=tar", commit, "lab"], stdout=f, check=True)
    with tarfile.open(archive) as tar:
        tar.extractall(into / "tree", filter="data")
    (into / "tree" / "data_samples").symlink_to(ROOT / "data_samples", target_is_directory=True)
    return into / "tree"


def _env(tree: Path, threads: int) -> dict:
    return os.environ | {v: str(threads) for v in THREAD_VARS} | {"PYTHONPATH": str(tree)}


def _check_lab(tree: Path, lab_file: str) -> None:
    if not Path(lab_file).resolve().is_relative_to(tree.resolve()):
        raise SystemExit(f"training_speed: the worker for {tree} imported {lab_file}")


def _run(tree: Path, steps: int, path: str | None, threads: int) -> dict:
    """One training of ``steps`` steps in a process of its own (the loss-curve runs)."""
    cmd = [sys.executable, __file__, "--worker", "--steps", str(steps), "--threads", str(threads)]
    out = subprocess.run(cmd + (["--path", path] if path else []), cwd=tree, env=_env(tree, threads),
                         capture_output=True, text=True)
    if out.returncode:
        raise SystemExit(f"training_speed: the worker in {tree} failed:\n{out.stderr[-3000:]}")
    result = json.loads(out.stdout.strip().splitlines()[-1])
    _check_lab(tree, result["lab"])
    return result


def _interleaved(variants: dict, rounds: int, chunk: int, threads: int) -> dict[str, list[list[float]]]:
    """Per variant, the step seconds of each of ``rounds`` rounds of ``chunk`` steps: one
    process per variant, all started, then stepped in turn (the order rotated every round), so
    that every variant sees the machine's slow and fast spells alike. A first round warms up
    and is dropped."""
    procs = {}
    for name, (tree, path) in variants.items():
        cmd = [sys.executable, __file__, "--worker", "--steady", "--steps", str((rounds + 1) * chunk),
               "--chunk", str(chunk), "--threads", str(threads)] + (["--path", path] if path else [])
        procs[name] = subprocess.Popen(cmd, cwd=tree, env=_env(tree, threads), stdin=subprocess.PIPE,
                                       stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)

    def read(name):
        line = procs[name].stdout.readline()
        if not line:
            raise SystemExit(f"training_speed: the {name} worker failed:\n{procs[name].stderr.read()[-3000:]}")
        return json.loads(line)

    for name, (tree, _) in variants.items():
        _check_lab(tree, read(name)["ready"])
    names = list(variants)
    times = {name: [] for name in names}
    for r in tqdm(range(rounds + 1), desc="rounds"):
        for name in names[r % len(names):] + names[: r % len(names)]:
            procs[name].stdin.write("\n")
            procs[name].stdin.flush()
            seconds = read(name)["seconds"]
            if r:
                times[name].append(seconds)
    for proc in procs.values():
        proc.communicate("\n")
    return times


def _rel(a, b) -> np.ndarray:
    a, b = np.asarray(a, float), np.asarray(b, float)
    return np.abs(a - b) / np.abs(a)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--baseline", default=BASELINE, help=f"git commit of the old lab (default {BASELINE})")
    ap.add_argument("--rounds", type=int, default=8, help="timed rounds per variant (default 8)")
    ap.add_argument("--chunk", type=int, default=4, help="steps per round (default 4)")
    ap.add_argument("--curve-steps", type=int, default=300, help="steps of the loss-curve runs (default 300; 0: none)")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--steps", type=int, default=0, help=argparse.SUPPRESS)
    ap.add_argument("--path", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--steady", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        print(json.dumps(worker(args.steps, args.path, args.steady, args.threads, args.chunk)), flush=True)
        return 0
    if args.rounds < 1 or args.chunk < 1:
        ap.error("--rounds and --chunk must be at least 1")

    with tempfile.TemporaryDirectory(prefix="training_speed_") as tmp:
        old = _unpack(args.baseline, Path(tmp))
        variants = {"old": (old, None), "reference": (ROOT, "reference"), "fast": (ROOT, "fast")}
        print(f"shipped recipe, {args.threads} thread(s); old = lab at {args.baseline}; {args.rounds} rounds of "
              f"{args.chunk} steps per variant, interleaved, own rollout from step 0", flush=True)
        times = _interleaved(variants, args.rounds, args.chunk, args.threads)
        old_ms = float(np.median(np.concatenate(times["old"])))
        print(f"\n{'variant':10s} {'ms/step':>8s} {'rounds min-max':>15s} {'steps/s':>8s} {'vs old':>7s}")
        for name, rounds in times.items():
            m, per_round = float(np.median(np.concatenate(rounds))), [float(np.median(r)) for r in rounds]
            print(f"{name:10s} {m * 1e3:8.1f} {min(per_round) * 1e3:7.1f}-{max(per_round) * 1e3:<7.1f} {1 / m:8.2f} "
                  f"{old_ms / m:6.2f}x")
        ratios = [float(np.median(o) / np.median(f)) for o, f in zip(times["old"], times["fast"])]
        print(f"fast vs old, round by round: median {np.median(ratios):.2f}x, min {min(ratios):.2f}x, "
              f"max {max(ratios):.2f}x")

        if args.curve_steps:
            print(f"\nloss curve: old vs fast, {args.curve_steps} steps of the shipped recipe, seed 0", flush=True)
            a = _run(old, args.curve_steps, None, args.threads)["loss"]
            b = _run(ROOT, args.curve_steps, "fast", args.threads)["loss"]
            d = _rel(a, b)
            n = len(a) // WINDOW * WINDOW
            wa, wb = (np.reshape(v[:n], (-1, WINDOW)).mean(1) for v in (a, b))
            print(f"  per-step loss, largest relative difference: first 10 steps {d[:10].max():.1e}, "
                  f"all {d.max():.1e} (median {np.median(d):.1e})")
            if n:
                print(f"  {WINDOW}-step window means: old  " + " ".join(f"{v:.1f}" for v in wa))
                print(f"  {WINDOW}-step window means: fast " + " ".join(f"{v:.1f}" for v in wb))
                print(f"  largest relative difference of a window mean: {_rel(wa, wb).max():.1e}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
