"""Does the model perform perpetual motion that a person calls human, and how fast? (``make benchmark``)

    .venv/bin/python benchmarks/perpetual_rollout.py [--checkpoint PATH] [--minutes 10] [--max-clips N]
                                                     [--seed 0] [--threads 1] [--figure-dir artifacts/benchmark/]
    .venv/bin/python benchmarks/perpetual_rollout.py --split test --record     # once per shipped model

From the first frame of every seed -- with ``--split val`` (the default, where every choice of
the lab is made) the clips of the CMU corpus's validation subjects and the 15 DeepMimic samples,
with ``--split test`` the test subjects' clips (``lab.eval.benchmark.benchmark_seeds``;
``--max-clips N``: N of them, evenly spaced, for a quick look) -- the model (default: the shipped
one) generates a ``--minutes``-long rollout at its training fps, batch 1. The measures, their
thresholds and how each was calibrated on real data are in ``lab.eval.benchmark``,
``lab.eval.plausibility`` and ``lab.eval.realism``; this script runs them and prints, each figure
beside its threshold:

 1. plausibility: per measure of ``lab.eval.plausibility.assess``, the pass rate over the rollouts
    (target >= 95 % each), beside the same measures of real motion (the split played back to
    back) and two trivial baselines (a frozen first frame, a clip replayed);
 2. walking: from walking seeds, median pelvis speed and turning rate against the training
    corpus's walking range (10th-90th percentile of its walk clips);
 3. activities: a per-minute timeline of the nearest corpus category (figure: ``--figure-dir``
    /timeline.png); target >= 2 categories in >= 50 % of the rollouts (needs >= 2 minutes);
 4. divergence: 3 samples from each of 6 seeds; target: the median time at which they are
    farther apart than half the typical distance of two real poses <= 5 s;
 5. one-step: teacher-forced e_rec and joint error of the model on the split's windows against
    copy-the-last-frame and constant velocity (target: below both, both figures);
 6. speed: 10 minutes at batch 1 in <= 2 s (the median rollout; scaled with --minutes), the
    generation loop ``rollout`` took beside every loop's time in the same run, the batched
    throughput, FLOPs per frame and the achieved fraction of the matmul peak;
 7. what a viewer sees (``lab.eval.realism``): gait energy per pelvis-speed bin (target 0.75-1.33
    in every bin), the two-sample classifier test against the split's real windows with its two
    controls (target <= 0.80 and within 0.05 of the other-subjects control), the seed response
    after 1-s prefixes (Spearman >= 0.6 of pelvis and limb speed over 5 s), the running seeds'
    speed (>= 1.8 m/s over 3 s) and the minutes neither walking nor standing (>= 20 %).

A final OVERALL: PASS only if every target was measured and passes (exit status 0; else 1).
``--record`` writes the target table into ``lab/pretrained/README.md``, each split in its own
section; the test split can only be scored that way, with the full protocol, once per model (its
sha256 is recorded with the figures). Timings are printed, never asserted by the test suite.
"""

from __future__ import annotations

import argparse
import hashlib
import math
import os
import platform
import re
import sys
import time
from pathlib import Path

import numpy as np
import torch
from tqdm.auto import tqdm

from lab.data import corpus_manifest, load_corpus
from lab.eval import benchmark as E
from lab.eval import realism as R
from lab.eval.calibration import concatenate
from lab.generate import generation_path, rollout
from lab.models import PRETRAINED_MODEL, load_checkpoint, load_pretrained
from lab.motion.gravity import GRAVITY
from lab.utils import atomic_write, check_writable, cpu_name

ROOT = Path(__file__).resolve().parents[1]
ABBREV = {"walk": "W", "run": "R", "jump": "J", "dance": "D", "sport": "S", "everyday": "E", "acrobatics": "A",
          "other": "O", "": "."}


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


def _runs(model, path: str) -> bool:
    """Whether ``rollout(..., path=path)`` runs ``model`` at batch 1."""
    try:
        generation_path(model, 1, path=path)
    except ValueError:
        return False
    return True


def pf(ok: bool | None) -> str:
    return "n/a" if ok is None else ("PASS" if ok else "**FAIL**")


def fmt(x: float, nd: int = 3) -> str:
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.{nd}g}"


PRETRAINED_README = ROOT / "lab" / "pretrained" / "README.md"
RECORD_START, RECORD_END = "<!-- benchmark:start -->", "<!-- benchmark:end -->"


TEST_START, TEST_END = "<!-- benchmark-test:start -->", "<!-- benchmark-test:end -->"
SECTIONS = {"val": (RECORD_START, RECORD_END, "## Measured by `make benchmark` (validation subjects)"),
            "test": (TEST_START, TEST_END, "## Scored once on the test subjects (`make benchmark-test`)")}


def record_benchmark(readme: Path, lines: list[str], split: str = "val") -> Path:
    """Replace (or append) the section of ``readme`` that records ``split``'s benchmark, atomically."""
    start, end, title = SECTIONS[split]
    text = readme.read_text()
    block = "\n".join([start, title, "", *lines, end])
    if start in text and end in text:
        head, rest = text.split(start, 1)
        text = head + block + rest.split(end, 1)[1]
    else:
        text = text.rstrip("\n") + "\n\n" + block + "\n"
    atomic_write(readme, text)
    return readme


def scored_test_sha(readme: Path) -> str | None:
    """The sha256 of the model whose test-subject figures ``readme`` records, or None."""
    text = readme.read_text() if readme.exists() else ""
    if TEST_START not in text:
        return None
    m = re.search(r"model sha256 `([0-9a-f]{64})`", text.split(TEST_START, 1)[1].split(TEST_END, 1)[0])
    return m.group(1) if m else None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--checkpoint", type=Path, default=None, help="a lab checkpoint (default: the shipped model)")
    ap.add_argument("--minutes", type=float, default=10.0, help="rollout length per seed (default 10)")
    ap.add_argument("--max-clips", type=int, default=None, help="only N seeds, evenly spaced (default: all)")
    ap.add_argument("--seed", type=int, default=0, help="noise seed of the first rollout (the k-th uses seed + k)")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (default 1: fastest for this small model)")
    ap.add_argument("--figure-dir", type=Path, default=ROOT / "artifacts" / "benchmark",
                    help="where the timeline figure goes (default artifacts/benchmark/)")
    ap.add_argument("--batch", type=int, default=32, help="samples for the batched-throughput figure")
    ap.add_argument("--no-gravity", action="store_true",
                    help="the model's raw output: rollouts without lab.motion.gravity's constraint "
                         "(default: with it, as rollout())")
    ap.add_argument("--no-progress", action="store_true", help="no progress bars")
    ap.add_argument("--record", action="store_true",
                    help="write the target table into lab/pretrained/README.md "
                         "(its 'Measured by make benchmark' section, or with --split test its test section)")
    ap.add_argument("--split", choices=E.SPLITS, default="val",
                    help="the seeds' subjects: val (default: every choice is made here) or test (scored once per "
                         "shipped model: `make benchmark-test`)")
    args = ap.parse_args(argv)
    if args.minutes <= 0 or (args.max_clips is not None and args.max_clips < 1):
        ap.error("--minutes must be > 0 and --max-clips >= 1")
    checkpoint = args.checkpoint or PRETRAINED_MODEL
    sha = hashlib.sha256(Path(checkpoint).read_bytes()).hexdigest()
    if args.split == "test":  # the test subjects are scored once per model, and the figures kept
        if not args.record or args.max_clips is not None or args.minutes < 10:
            ap.error("--split test scores the full protocol once and records it: use --record, no --max-clips, "
                     "--minutes >= 10 (every choice is made with --split val)")
        if scored_test_sha(PRETRAINED_README) == sha:
            ap.error(f"the test subjects were already scored for this model ({PRETRAINED_README.name} records "
                     f"sha256 {sha[:12]}...): they are scored once per shipped model")
    figure = check_writable(args.figure_dir / "timeline.png", what="timeline figure")
    torch.set_num_threads(args.threads)

    model = load_checkpoint(args.checkpoint) if args.checkpoint else load_pretrained()
    gravity = None if args.no_gravity else GRAVITY
    fps = float(model.checkpoint_info["train_config"]["fps"])
    n_frames = int(round(args.minutes * 60 * fps))
    t = time.perf_counter()
    ref = E.benchmark_reference()
    p, w = ref.plausibility, ref.walking
    print(f"machine: {cpu_name()}, {os.cpu_count()} logical CPUs, torch {torch.__version__}, "
          f"{torch.get_num_threads()} thread(s), Python {platform.python_version()}")
    print(f"model: {args.checkpoint or 'shipped (load_pretrained)'}: {type(model).__name__} {model.config}, "
          f"{model.num_parameters()} parameters, {fps:g} fps")
    print(f"reference: CMU corpus, {p.clips} training clips ({p.frames / p.fps / 60:.0f} min); held-out nearest-pose "
          f"p95 {p.nn_heldout_p95:.3f} m, foot skating {p.skate:.3f} m/s; walking ({w.clips} walk clips >= "
          f"{E.WALK_MIN_S:g} s): speed {w.speed_range[0]:.2f}-{w.speed_range[1]:.2f} m/s, turning "
          f"{w.turning_range[0]:.0f}-{w.turning_range[1]:.0f} deg/min; two random real poses {ref.pose_median:.3f} m "
          f"apart (divergence threshold {ref.divergence_threshold:.3f} m); classifier over "
          f"{len(ref.classifier.labels)} windows of {', '.join(ref.classifier.categories)} "
          f"(built in {time.perf_counter() - t:.1f} s)")
    seeds = E.benchmark_seeds(fps, args.max_clips, split=args.split)
    split_name = {"val": "validation", "test": "test"}[args.split]
    print(f"rollouts: {args.minutes:g} min = {n_frames} frames at batch 1 from the first frame of {len(seeds)} seeds "
          f"({sum(s.source == 'cmu ' + args.split for s in seeds)} CMU {split_name}-subject clips, "
          f"{sum(s.source == 'deepmimic' for s in seeds)} DeepMimic sample(s)), "
          f"noise seed {args.seed} + k for the k-th; "
          f"{'no gravity (the raw model)' if gravity is None else f'with gravity (lab.motion.gravity: {gravity})'}\n")

    # ---- the rollouts, evaluated one by one (a 10-minute motion is not kept)
    t = time.perf_counter()  # compile (or load from numba's cache) the compiled loop before anything is timed
    rollout(model, seeds[0].motion[:1], 2, seed=args.seed, gravity=gravity)
    print(f"generation loop: {generation_path(model, 1)} at batch 1 (first call, with any compilation: "
          f"{time.perf_counter() - t:.1f} s)")
    results, cpu_s, speeds, features = [], [], [], []
    # each rollout draws its own noise (seed + k): with one noise sequence for all, a model that
    # forgets its seed frame makes the same motion from every seed after a minute or so
    for k, s in enumerate(tqdm(seeds, desc="rollouts", disable=args.no_progress)):
        t, c = time.perf_counter(), time.process_time()
        m = rollout(model, s.motion[:1], n_frames, n_samples=1, seed=args.seed + k, gravity=gravity)[0]
        wall = time.perf_counter() - t
        cpu_s.append(time.process_time() - c)
        m.name = s.name
        results.append(E.evaluate_rollout(m, s.category, ref, wall))
        speeds.append(R.window_speeds(m))  # for the gait energy ...
        features.append(R.window_features(m)[::2])  # ... and the classifier (every other window)
        del m

    # ---- real motion and the trivial baselines, through the same evaluation
    split_clips = load_corpus(args.split, fps=fps)
    real = concatenate(split_clips, "real")
    real = real[: n_frames + 1] if len(real) > n_frames + 1 else real
    base_clip = seeds[0].motion
    refs = [E.evaluate_rollout(real, "-", ref), E.evaluate_rollout(E.frozen(base_clip, n_frames + 1), "-", ref),
            E.evaluate_rollout(E.replayed(base_clip, n_frames + 1), "-", ref)]
    ref_names = [f"real ({args.split} split, {real.duration / 60:.3g} min)", f"frozen ({base_clip.name})",
                 f"replayed ({base_clip.name})"]

    # ---- divergence: 3 samples from a few seeds
    n_div = int(round(min(E.DIVERGENCE_ROLLOUT_S, args.minutes * 60) * fps))
    div = []
    for s in tqdm(E.evenly(seeds, E.DIVERGENCE_SEEDS), desc="divergence", disable=args.no_progress):
        samples = rollout(model, s.motion[:1], n_div, n_samples=E.DIVERGENCE_SAMPLES, seed=args.seed, gravity=gravity)
        div.append((s.name, E.divergence_time(samples, ref.divergence_threshold)))

    # ---- one-step prediction on the split's subjects
    windows = E.one_step_windows(model, split_clips)
    errors = E.one_step_errors(model, windows)

    # ---- speed
    B, n_b = args.batch, int(round(60 * fps))
    t = time.perf_counter()
    rollout(model, seeds[0].motion[:1], n_b, n_samples=B, seed=args.seed, gravity=gravity)
    batched_fps = B * n_b / (time.perf_counter() - t)
    # the generation loops side by side, 1 minute at batch 1, alternated (the machine is shared)
    fast = [p for p in ("compiled",) if _runs(model, p)]
    loops = {name: [] for name in ["reference", *fast]} if fast else {}
    for _ in range(3 if loops else 0):
        for name, ts in loops.items():
            t = time.perf_counter()
            rollout(model, seeds[0].motion[:1], n_b, seed=args.seed, path=name, gravity=None)  # the loops alone
            ts.append(time.perf_counter() - t)
    flops = model.flops_per_frame()
    peak = matmul_peak_flops()
    walls = [r.wall_s for r in results]
    single_fps = n_frames / float(np.median(walls))

    # ---- per rollout
    print("| seed | category | s (batch 1) | plausibility fails | median speed m/s | turning deg/min "
          "| categories | timeline |")
    print("|---|---|---|---|---|---|---|---|")
    for r in results:
        fails = [n for n, (_, a, ok) in r.measures.items() if a and not ok]
        print(f"| {r.name} | {r.category} | {r.wall_s:.2f} | {', '.join(fails) or '-'} | {fmt(r.median_speed)} | "
              f"{fmt(r.turning)} | {E.distinct_categories(r.timeline)} | "
              f"{''.join(ABBREV.get(c, '?') for c in r.timeline)} |")
    print("(timeline letters: " + ", ".join(f"{v} {k}" for k, v in ABBREV.items() if k) + ")\n")

    # 1. plausibility
    rows = E.plausibility_summary(results)
    print(f"1. plausibility over {len(results)} rollouts (target: each measure passes in >= {E.PASS_RATE:.0%})\n")
    print("| measure | threshold | rollouts | pass rate | median | target | " + " | ".join(ref_names) + " |")
    print("|---|---|---|---|---|---|" + "---|" * len(ref_names))
    for row in rows:
        cells = []
        for rr in refs:
            v, a, ok = rr.measures[row["measure"]]
            cells.append("n/a" if not a else f"{fmt(v)} {'PASS' if ok else '**FAIL**'}")
        rate = "n/a" if row["applies"] == 0 else f"{row['rate']:.0%} ({row['passed']}/{row['applies']})"
        print(f"| {row['measure']} | {row['threshold']} | {row['applies']} | {rate} | {fmt(row['median'])} | "
              f"{pf(row['target'])} | " + " | ".join(cells) + " |")

    # 2. walking
    ws = E.walking_summary(results, w)
    walk_clips = load_corpus(args.split, fps=fps, categories=["walk"])
    walk_real = concatenate(walk_clips, "walks")
    rw = E.walking_summary([E.walking_figures(walk_real, "walk")], w)
    print(f"\n2. walking: {ws['n']} rollout(s) from walking seeds (corpus range: 10th-90th percentile of the training "
          f"split's {w.clips} walk clips)\n")
    print("| figure | median over walking seeds | corpus range | rollouts in range | target |")
    print("|---|---|---|---|---|")
    print(f"| median pelvis speed (m/s) | {fmt(ws['speed'])} | {w.speed_range[0]:.2f}-{w.speed_range[1]:.2f} | "
          f"{fmt(100 * ws['speed_in'], 3)}% | {pf(ws['speed_target'])} |")
    print(f"| turning (deg/min) | {fmt(ws['turning'], 4)} | {w.turning_range[0]:.0f}-{w.turning_range[1]:.0f} | "
          f"{fmt(100 * ws['turning_in'], 3)}% | {pf(ws['turning_target'])} |")
    print(f"keeps walking: {fmt(100 * ws['minutes_in'], 3)}% of the walking rollouts' minutes have their median speed "
          f"in range")
    print(f"calibration, real walking (the {args.split} split's {len(walk_clips)} walk clips back to back, "
          f"{walk_real.duration / 60:.3g} min): median speed {fmt(rw['speed'])} m/s {pf(rw['speed_target'])}, "
          f"turning {fmt(rw['turning'], 4)} deg/min {pf(rw['turning_target'])}, "
          f"minutes in range {fmt(100 * rw['minutes_in'], 3)}%")

    # 3. activities
    ts = E.timeline_summary(results)
    print(f"\n3. activities: per-minute nearest corpus category over {ts['n']} rollouts of {ts['minutes']} minute(s) "
          f"(target: >= {E.CATEGORY_MIN} categories in >= {E.CATEGORY_FRACTION:.0%} of the rollouts"
          + ("" if ts["target"] is not None else f"; n/a: needs >= {E.CATEGORY_MIN} minutes") + ")\n")
    print(f"distinct categories per rollout: mean {fmt(ts['mean'])}; rollouts with >= {E.CATEGORY_MIN}: "
          f"{fmt(100 * ts['fraction'], 3)}%  {pf(ts['target'])}")
    print("minutes by category: " + ", ".join(f"{c} {n}" for c, n in ts["minutes_by"].most_common()))
    for name, rr in zip(ref_names, refs):
        print(f"calibration, {name}: {E.distinct_categories(rr.timeline)} categories, "
              f"{''.join(ABBREV.get(c, '?') for c in rr.timeline)}")
    E.plot_timeline(results, figure, ref.classifier.categories,
                    title=f"nearest corpus category per minute, {len(results)} rollouts of {args.minutes:g} min")
    print(f"timeline figure: {figure}")

    # 4. divergence
    ds = E.divergence_summary([d for _, d in div])
    print(f"\n4. divergence: {E.DIVERGENCE_SAMPLES} samples from each of {len(div)} seeds, "
          f"{n_div / fps:g} s; first time the mean pairwise pose distance > {ref.divergence_threshold:.3f} m "
          f"(target: median <= {E.DIVERGENCE_LIMIT_S:g} s)\n")
    print("  " + ", ".join(f"{n} {'never' if not math.isfinite(d) else f'{d:.2f} s'}" for n, d in div))
    print(f"median {fmt(ds['median'])} s; diverged within {E.DIVERGENCE_LIMIT_S:g} s: "
          f"{fmt(100 * ds['fraction'], 3)}%  {pf(ds['target'])}")

    # 5. one step
    os_ = E.one_step_summary(errors)
    print(f"\n5. one-step prediction, teacher-forced, on {windows.shape[0]} windows of {windows.shape[1]} "
          f"frames of the {len(split_clips)} {split_name}-subject clips "
          f"(targets: frames 2..{windows.shape[1] - 1} of each window)\n")
    print("| predictor | e_rec (lab.eval.metrics.e_rec) | joint error (m) |")
    print("|---|---|---|")
    for k, v in errors.items():
        print(f"| {k} | {v['e_rec']:.4f} | {v['joint_m']:.4f} |")
    print(f"model below both baselines: e_rec {pf(os_['e_rec'])}, joint error {pf(os_['joint_m'])}")

    # 6. speed
    ss = E.speed_summary(walls, args.minutes)
    print(f"\n6. speed (target: the median rollout of {args.minutes:g} min at batch 1 in <= {ss['limit']:g} s, "
          f"i.e. 10 min in <= {E.SPEED_LIMIT_S:g} s)\n")
    print(f"batch 1 speed:        median {ss['median']:.2f} s, max {ss['max']:.2f} s per {args.minutes:g} min "
          f"({single_fps:.0f} frames/s); within the limit: {100 * ss['fraction']:.0f}%  {pf(ss['target'])}")
    print(f"generation loop:      {generation_path(model, 1)} at batch 1, "
          f"{generation_path(model, B, gravity=gravity is not None)} at batch {B} "
          f"(lab.generate.generation_path); CPU time / wall time of the batch-1 rollouts: "
          f"{sum(cpu_s) / sum(walls):.2f} (1.00 = one core)")
    if loops:
        med = {name: float(np.median(ts)) for name, ts in loops.items()}
        print("the loops:            1 min at batch 1 without gravity, median of 3 alternated: "
              + ", ".join(f"{name} {t:.2f} s" for name, t in med.items()) + "; "
              + ", ".join(f"{name} {med['reference'] / med[name]:.1f}x faster than the reference" for name in fast))
    print(f"batched throughput:   {batched_fps:.0f} frames/s ({B} samples x {n_b} frames)")
    print(f"FLOPs per frame:      {flops / 1e6:.3f} MFLOP (Linear + RNN matmuls, batch 1)")
    print(f"matmul peak:          {peak / 1e9:.1f} GFLOP/s (2048^3 float32, {torch.get_num_threads()} thread(s))")
    print(f"achieved fraction:    batch 1 {100 * single_fps * flops / peak:.2f}%, batch {B} "
          f"{100 * batched_fps * flops / peak:.2f}% of the matmul peak")

    # 7. what a viewer sees (lab.eval.realism)
    full = args.max_clips is None and args.minutes >= 10
    t = time.perf_counter()
    curve = R.corpus_gait_curve(fps)
    gait = R.gait_energy(speeds, curve)
    train_clips = load_corpus("train", fps=fps)
    clf = R.two_sample_test(features[::2], features[1::2], train_clips[::2], split_clips)
    control = R.classifier_controls(train_clips if full else E.evenly(train_clips, 60), split_clips)
    cats = {c["clip"]: c["category"] for c in corpus_manifest()["clips"]}
    response_seeds = E.evenly(R.response_seeds([(m, cats[m.name]) for m in split_clips]), args.max_clips)
    response = R.response_summary(R.seed_response(model, response_seeds, seed=args.seed, progress=not args.no_progress))
    runs = [c for c in split_clips if cats[c.name] == "run" and c.duration >= R.PREFIX_S]
    run_rollouts = [rollout(model, c[: round(R.PREFIX_S * fps)], round(E.RUN_SPEED_S * fps) + 1, seed=args.seed + k,
                            gravity=gravity)[0] for k, c in enumerate(runs)]
    run_speed = E.running_speed(run_rollouts, R.PREFIX_S)
    active = E.activity_fraction(results)
    real_gait = R.gait_energy(split_clips, curve)
    print(f"\n7. what a viewer sees (lab.eval.realism, {time.perf_counter() - t:.0f} s)\n")
    print("| pelvis speed (m/s) | " + " | ".join(curve.labels()) + " |")
    print("|---|" + "---|" * len(curve.labels()))
    print("| corpus limb speed (m/s) | " + " | ".join(fmt(v) for v in curve.limbs) + " |")
    print("| gait energy, rollouts | " + " | ".join(fmt(gait[k]) for k in curve.labels()) + " |")
    print(f"| gait energy, real ({args.split}) | " + " | ".join(fmt(real_gait[k]) for k in curve.labels()) + " |")
    print(f"two-sample classifier, rollouts against real {split_name}-subject windows: {clf} (windows: train "
          f"{clf.train_windows}, scored {clf.test_windows}); controls: real other subjects "
          f"{control['other subjects']}, split halves of the same clips {control['split halves']}")
    print(f"seed response over {len(response_seeds)} seeds (1-s prefix): "
          + ", ".join(f"{q} {h:g} s Spearman {fmt(v)} (median ratio {fmt(response['ratio'][h, q])})"
                      for (h, q), v in response["spearman"].items()))
    for cat, row in response["categories"].items():
        print(f"  {cat} ({row['clips']} clips): " + ", ".join(
            f"{q} {h:g} s real {row[h, q][0]:.2f} / rollout {row[h, q][1]:.2f} m/s" for h in R.HORIZONS_S
            for q in ("pelvis", "limbs")))
    print(f"running seeds ({len(runs)}): median speed over the first {E.RUN_SPEED_S:g} s {fmt(run_speed)} m/s; "
          f"minutes neither walking nor standing ({', '.join(E.ACTIVE_CATEGORIES)}): {fmt(100 * active)}%")

    # ---- verdict
    targets = E.benchmark_targets(rows, ws, w, ts, ds, errors, ss, args.minutes)
    targets += E.realism_targets(gait, clf, control["other subjects"], response, run_speed, active)
    table = ["| target | figure | threshold | verdict |", "|---|---|---|---|"]
    table += [f"| {tg.name} | {tg.figure} | {tg.threshold} | {pf(tg.passed)} |" for tg in targets]
    print("\n" + "\n".join(table))
    ok = E.overall(targets)
    na = [tg.name for tg in targets if tg.passed is None]
    quick = [] if full else ["a quick run (--minutes/--max-clips), not the full protocol"]
    notes = ([f"not measured: {', '.join(na)}"] if na else []) + quick
    verdict = f"OVERALL: {'PASS' if ok else 'FAIL'}" + (f" ({'; '.join(notes)})" if notes else "")
    print("\n" + verdict)
    if args.record:
        command = " ".join(["benchmarks/perpetual_rollout.py", *(argv if argv is not None else sys.argv[1:])])
        how = ("without gravity (the raw model)" if gravity is None
               else "with gravity (lab.motion.gravity, as rollout() generates)")
        header = (f"Measured {time.strftime('%Y-%m-%d %H:%M', time.gmtime())} UTC by `{command}` "
                  f"on {cpu_name()}, {torch.get_num_threads()} torch thread(s): "
                  f"{len(results)} rollouts of {args.minutes:g} min from {split_name}-subject seeds, {how}; "
                  f"model sha256 `{sha}`.")
        path = record_benchmark(PRETRAINED_README, [header, "", *table, "", verdict], args.split)
        print(f"recorded in {path}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
