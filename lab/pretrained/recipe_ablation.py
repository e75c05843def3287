"""What each of the shipped recipe's departures from the paper buys: ``python -m lab.pretrained.recipe_ablation``.

The shipped C-model (``lab.pretrained.train_shipped``) differs from the paper's recipe in a few
documented options. This script trains one row per option, adding them one at a time to the
paper's recipe on the same corpus, with the same seed and a short schedule (``--steps``, default
2500, ~6 min per row on one core), and measures each row the same way:

    rec                teacher-forced L_rec of the one-step prediction from the past only
                       (``model.predict`` at eps = 0) on validation-subject windows (step units,
                       per sequence; lower is better)
    KL pose            raw KL of the pose stream (nats per 32-frame sequence) on the same windows
    plausible          fraction of ``--minutes``-long rollouts (batch 1, from the first frame of
                       ``--seeds`` test-subject clips, one sample each) that pass every measure of
                       ``lab.eval.plausibility.assess``
    failing            the measures that fail most often, with their counts
    speed m/s          median horizontal pelvis speed over all rollouts
    diverge 3 s (m)    mean distance between two samples' heading-free poses 3 s after the seed
                       frame (0 = deterministic: samples from one seed never differ)

The rows are written to ``lab/pretrained/ABLATION.md`` (atomically). They are a short-schedule
comparison, not the shipped model's figures (those are in ``README.md`` and ``make benchmark``).

``--table options`` trains instead the options the lab offers but does not ship, each added
alone to the shipped recipe (``OPTION_ROWS``), with one more column,

    one-step e_rec     ``lab.eval.metrics.e_rec`` of the one-step forecast (``model.predict`` at
                       eps = 0) on the same validation windows, beside copy-the-last-frame and
                       constant velocity on the same targets (``lab.eval.benchmark.one_step_errors``)

and writes ``lab/pretrained/OPTIONS.md``: what each would buy, and what it breaks.

Each table's measured rows are kept beside it as JSON (``ABLATION.json``, ``OPTIONS.json``), and
the Markdown is rendered from them. ``--rows 7 8`` trains only those rows (0-based, in table
order) and takes the others from the JSON, which must hold them, measured with the same
``--steps``, ``--seeds`` and ``--minutes`` (``--rows`` alone renders the Markdown from the JSON);
without ``--rows`` every row is trained.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np
import torch
from tqdm.auto import tqdm

from ..data import load_corpus
from ..eval.benchmark import one_step_errors
from ..eval.plausibility import assess, corpus_reference, heading_free_pose, pelvis_speed
from ..generate import rollout
from ..losses import step_scale, total_loss
from ..losses.kl import kl_normal
from ..models import ModelOutput, TwoStreamVRNN
from ..models.pose_prior import load_pose_prior
from ..train import prepare_clips, sample_batch, train
from ..utils import atomic_write, check_writable
from . import PRETRAINED_DIR
from .train_shipped import FPS, MODEL_CONFIG, SEED, TRAIN_CONFIG

# The rows up to "shipped until 2026-12-18" (and the whole options table) were measured on the
# recipe shipped until 2026-12-18: the alpha-residual 0.9 about the last frame, no forecast or
# joint-position term, the prior process at the codes' own timescale. These fields turn the
# shipped recipe back into that one; the last three rows set them as shipped, one change a row.
BASE_UNTIL_1218_MODEL = dict(alpha=0.9, residual="alpha", prior_timescale=1.0)
BASE_UNTIL_1218_TRAIN = dict(lambda_forecast=0.0, lambda_joint=0.0)

# the paper's recipe on the corpus (world-frame velocity input, decoder sees z only, posterior
# sees the past only, lambda_KL = 1, teacher forcing), then the shipped options one at a time
PAPER_MODEL = dict(trans_input="velocity", decoder_sees_frame=False, posterior_sees_next=False, learned_prior=False,
                   residual="alpha", prior_process="white")
PAPER_TRAIN = dict(lambda_kl=1.0, own_rollout=0.0, lambda_contact=0.0, contact_labels="real", contact_windows="all")
_FITTED = dict(trans_input="heading", decoder_sees_frame=True, posterior_sees_next=True, prior_process="fitted")
_FITTED_TRAIN = dict(lambda_kl=TRAIN_CONFIG.lambda_kl, own_rollout=TRAIN_CONFIG.own_rollout,
                     lambda_contact=TRAIN_CONFIG.lambda_contact)
ROWS: list[tuple[str, dict, dict]] = [
    ("paper recipe (velocity input)", {}, {}),
    ("+ heading-frame input", dict(trans_input="heading"), {}),
    ("+ decoder sees the frame", dict(trans_input="heading", decoder_sees_frame=True), {}),
    ("+ posterior sees the next frame", dict(trans_input="heading", decoder_sees_frame=True, posterior_sees_next=True), {}),
    ("+ lambda_KL as shipped", dict(trans_input="heading", decoder_sees_frame=True, posterior_sees_next=True),
     dict(lambda_kl=TRAIN_CONFIG.lambda_kl)),
    ("+ own rollouts", dict(trans_input="heading", decoder_sees_frame=True, posterior_sees_next=True),
     dict(lambda_kl=TRAIN_CONFIG.lambda_kl, own_rollout=TRAIN_CONFIG.own_rollout)),
    # the two last rows each add one option to "+ own rollouts": the contact term (the recipe
    # shipped until 2026-12-17), or the fitted prior process instead (shipped until 2026-12-18)
    ("+ foot-contact term (shipped until 2026-12-17)",
     dict(trans_input="heading", decoder_sees_frame=True, posterior_sees_next=True),
     dict(lambda_kl=TRAIN_CONFIG.lambda_kl, own_rollout=TRAIN_CONFIG.own_rollout, lambda_contact=5.0)),
    ("+ fitted prior process, no contact term (shipped until 2026-12-18)", _FITTED, _FITTED_TRAIN),
    # then the changes shipped since, one at a time on that row; the last row is the shipped recipe
    ("+ residual about a fitted linear forecast, alpha = 0.97",
     {**_FITTED, "residual": MODEL_CONFIG.residual, "alpha": MODEL_CONFIG.alpha}, _FITTED_TRAIN),
    ("+ forecast and joint-position terms",
     {**_FITTED, "residual": MODEL_CONFIG.residual, "alpha": MODEL_CONFIG.alpha},
     {**_FITTED_TRAIN, "lambda_forecast": TRAIN_CONFIG.lambda_forecast, "lambda_joint": TRAIN_CONFIG.lambda_joint}),
    (f"+ prior process {MODEL_CONFIG.prior_timescale:g}x slower (shipped)",
     {**_FITTED, "residual": MODEL_CONFIG.residual, "alpha": MODEL_CONFIG.alpha,
      "prior_timescale": MODEL_CONFIG.prior_timescale},
     {**_FITTED_TRAIN, "lambda_forecast": TRAIN_CONFIG.lambda_forecast, "lambda_joint": TRAIN_CONFIG.lambda_joint}),
]

# The options table was measured on the recipe shipped until 2026-12-17: the shipped one with
# the N(0, I) prior drawn white and the foot-contact term (lambda_contact = 5). Its rows are
# that recipe with one change each.
OPTIONS_BASE_MODEL = dict(prior_process="white")
OPTIONS_BASE_TRAIN = dict(lambda_contact=5.0)


# options the lab offers, each added alone to the shipped recipe (--table options); none is shipped
OPTION_ROWS: list[tuple[str, dict, dict]] = [
    ("shipped recipe", {}, {}),
    ("+ learned prior", dict(learned_prior=True), {}),
    ("+ learned prior, velocity residual", dict(learned_prior=True, residual="velocity"), {}),
    ("+ learned prior, velocity residual, lambda_KL = 1", dict(learned_prior=True, residual="velocity"),
     dict(lambda_kl=1.0)),
    ("lambda_contact = 2", {}, dict(lambda_contact=2.0)),
    ("contact labels from the model's own feet", {}, dict(contact_labels="own")),
    ("contact term on teacher-forced windows only", {}, dict(contact_windows="teacher_forced")),
    ("floor term, lambda_floor = 5", {}, dict(lambda_floor=5.0)),
    ("forecast term, lambda_forecast = 1", {}, dict(lambda_forecast=1.0)),
    ("+ learned prior, velocity residual, lambda_KL = 1, floor term", dict(learned_prior=True, residual="velocity"),
     dict(lambda_kl=1.0, lambda_floor=5.0)),
    ("vertical feature = the lowest joint's height", dict(height="lowest_joint"), {}),
    ("+ learned prior, grounded velocity residual, lowest joint's height, lambda_KL = 1",
     dict(height="lowest_joint", learned_prior=True, residual="velocity_grounded"), dict(lambda_kl=1.0)),
    # not an option: the first row again with another training seed (TrainConfig.seed: batches,
    # rotations and noise; the initial weights stay seed 0), for how far one seed decides a row
    ("shipped recipe, training seed 1", {}, dict(seed=1)),
    ("vertical feature = the lowest joint's height, training seed 1", dict(height="lowest_joint"), dict(seed=1)),
]


@torch.no_grad()
def teacher_forced(model, windows: torch.Tensor, tc, scale: torch.Tensor) -> tuple[float, float]:
    """(L_rec per sequence in step units of the one-step prediction from the past only,
    ``model.predict`` at eps = 0; raw pose-stream KL in nats per sequence) on (N, T, 135) windows."""
    eps = torch.zeros(windows.shape[0], windows.shape[1] - 1, model.noise_dim)
    out = model(windows, eps=eps)
    pred = ModelOutput(model.predict(windows, eps=eps))
    parts = total_loss(pred, windows[:, 1:], tc.loss_config(), None, scale=scale)
    mu, lv = out.posteriors[1]
    return float(parts["rec"]), float(kl_normal(mu, lv).sum((1, 2)).mean())


def evaluate(model, tc, windows, scale, seeds, minutes: float, ref) -> dict:
    rec, kl = teacher_forced(model, windows, tc, scale)
    n_frames = int(round(minutes * 60 * FPS))
    passed, fails, speeds, gaps = 0, Counter(), [], []
    for k, clip in enumerate(seeds):
        # gravity=None: these rows measure what training buys, on the model's raw output
        a, b = rollout(model, clip[:1], n_frames, n_samples=2, seed=SEED + k, gravity=None)
        v = assess(a, ref)
        passed += v.ok
        fails.update(v.failed())
        speeds.append(pelvis_speed(a))
        i = int(3 * FPS)
        gaps.append(float(np.linalg.norm(heading_free_pose(a[i:i + 1]) - heading_free_pose(b[i:i + 1]), axis=-1).mean()))
    return {"rec": rec, "kl_pose": kl, "plausible": passed / len(seeds), "failing": fails.most_common(3),
            "speed": float(np.median(np.concatenate(speeds))), "diverge_3s": float(np.median(gaps)),
            "one_step": one_step_errors(model, windows)}


def _table(rows: list[dict], one_step: bool) -> list[str]:
    """The Markdown table of ``rows``; ``one_step``: with the one-step e_rec column (--table options)."""
    head = ["recipe"] + (["one-step e_rec (val)"] if one_step else []) + [
        "rec (val)", "KL pose (nats/seq)", "plausible", "most failed", "speed m/s", "diverge 3 s (m)", "train s"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        failing = ", ".join(f"{n} {c}" for n, c in r["failing"]) or "-"
        cells = [r["name"]] + ([f"{r['one_step']['model']['e_rec']:.4f}"] if one_step else []) + [
            f"{r['rec']:.0f}", f"{r['kl_pose']:.1f}", f"{r['plausible']:.0%}", failing, f"{r['speed']:.2f}",
            f"{r['diverge_3s']:.3f}", f"{r['seconds']:.0f}"]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def options_markdown(rows: list[dict], args) -> str:
    base = rows[0]["one_step"]
    return "\n".join([
        "# Options the lab offers but does not ship",
        "",
        f"Written by `python -m lab.pretrained.recipe_ablation --table options --steps {args.steps} --seeds "
        f"{args.seeds} --minutes {args.minutes:g}`; do not edit by hand. Each row trains the recipe shipped until 2026-12-17 "
        "(`lab.pretrained.train_shipped` with the N(0, I) prior drawn white, `prior_process=\"white\"`, and the "
        "foot-contact term, `lambda_contact = 5`: `recipe_ablation.OPTIONS_BASE_MODEL`, `OPTIONS_BASE_TRAIN`) "
        f"with one change, for {args.steps} steps (training seed {SEED} unless the "
        "row names another: one seed per row, so a row's verdict may be its seed's; compare the rows that differ only in their training seed); "
        "measures as in "
        "`ABLATION.md` (module docstring of `lab.pretrained.recipe_ablation`), plus the one-step e_rec of the "
        "forecast from the past only on the same validation windows, where copy-the-last-frame scores "
        f"{base['copy last frame']['e_rec']:.4f} and constant velocity {base['constant velocity']['e_rec']:.4f}.",
        "",
        *_table(rows, one_step=True),
    ]) + "\n"


def to_markdown(rows: list[dict], args) -> str:
    return "\n".join([
        "# What each option of the shipped recipe buys",
        "",
        f"Written by `python -m lab.pretrained.recipe_ablation --steps {args.steps} --seeds {args.seeds} "
        f"--minutes {args.minutes:g}`; do not edit by hand. Each row trains `TwoStreamVRNN` "
        f"({MODEL_CONFIG.trans_hidden}/{MODEL_CONFIG.pose_hidden} hidden) for {args.steps} steps on the corpus's "
        f"training subjects (seed {SEED}), adding one option to the row above (the foot-contact and the "
        "fitted-prior rows each add theirs to '+ own rollouts'); the last row is the shipped recipe. "
        f"Rollouts: {args.minutes:g} min "
        f"from the first frame of {args.seeds} test-subject clips; definitions in the module docstring. "
        "A short schedule: compare rows with each other, not with the shipped model's figures.",
        "",
        *_table(rows, one_step=False),
    ]) + "\n"


def read_rows(path: Path, settings: dict) -> tuple[dict[str, dict], str | None]:
    """The stored rows of ``path`` (a table's JSON) by name, and its note on them (None if it has
    none); ({}, None) if there is no file. Raises ValueError naming the file if it is unreadable
    or was measured with other ``settings``."""
    if not path.exists():
        return {}, None
    try:
        stored = json.loads(path.read_text())
        rows, was = stored["rows"], stored["settings"]
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise ValueError(f"{path}: not a stored ablation table ({e})") from None
    if was != settings:
        raise ValueError(f"{path}: its rows were measured with {was}, this run uses {settings}; "
                         "run every row (no --rows) or use the stored settings")
    return {r["name"]: r for r in rows}, stored.get("note")


def row_configs(model_kw: dict, train_kw: dict, paper: bool, steps: int) -> tuple:
    """(VRNNConfig, TrainConfig) of one row: the shipped recipe turned back into the one of
    2026-12-18 (``BASE_UNTIL_1218_*``), then into the paper's (``PAPER_*``) or the options
    table's base (``OPTIONS_BASE_*``), then the row's own options, each overriding the one before."""
    model = {**BASE_UNTIL_1218_MODEL, **(PAPER_MODEL if paper else OPTIONS_BASE_MODEL), **model_kw}
    training = {**BASE_UNTIL_1218_TRAIN, **(PAPER_TRAIN if paper else OPTIONS_BASE_TRAIN), **train_kw}
    return (dataclasses.replace(MODEL_CONFIG, **model),
            dataclasses.replace(TRAIN_CONFIG, **{**training, "steps": steps}))


def measure_rows(rows: list[tuple[str, dict, dict]], paper: bool, args) -> dict[str, dict]:
    """Train and measure each (name, model options, train options) row; {name: row}."""
    done = {}
    train_clips = load_corpus("train", fps=FPS)
    test = load_corpus("test", fps=FPS)
    seeds = [test[i] for i in np.linspace(0, len(test) - 1, args.seeds).round().astype(int)]
    val = prepare_clips(load_corpus("val", fps=FPS), FPS, mirror=False, floor_height=MODEL_CONFIG.floor_height)
    windows = sample_batch(val, 256, TRAIN_CONFIG.seq_len, torch.Generator().manual_seed(SEED), MODEL_CONFIG.rotate_z)
    scale = step_scale(windows)
    prior = load_pose_prior(args.pose_prior)
    ref = corpus_reference()
    for name, model_kw, train_kw in tqdm(rows, desc="recipe ablation"):
        mc, tc = row_configs(model_kw, train_kw, paper, args.steps)
        torch.manual_seed(SEED)  # the same initial weights in every row; TrainConfig.seed draws the batches and noise
        model = TwoStreamVRNN(mc)
        t = time.perf_counter()
        train(model, train_clips, tc, pose_prior=prior, progress=False)
        row = {"name": name, "seconds": time.perf_counter() - t,
               **evaluate(model, tc, windows, scale, seeds, args.minutes, ref)}
        done[name] = row
        print({k: v for k, v in row.items() if k != "one_step"}, "one-step e_rec", row["one_step"]["model"]["e_rec"],
              flush=True)
    return done


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=2500)
    ap.add_argument("--seeds", type=int, default=12, help="test-subject clips to roll out from (spread evenly)")
    ap.add_argument("--minutes", type=float, default=3.0)
    ap.add_argument("--table", choices=("paper", "options"), default="paper",
                    help="paper: from the paper's recipe to the shipped one (ABLATION.md); options: the unshipped "
                         "options on top of the shipped recipe (OPTIONS.md)")
    ap.add_argument("--out", type=Path, default=None, help="default lab/pretrained/ABLATION.md or OPTIONS.md")
    ap.add_argument("--rows", type=int, nargs="*", default=None,
                    help="train only these rows (0-based, table order); the others come from the table's JSON "
                         "(--rows alone: train nothing, render the Markdown from the JSON)")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--pose-prior", type=Path, default=None, help="PosePrior file for L_vp (default: the shipped one)")
    args = ap.parse_args(argv)
    out = args.out or PRETRAINED_DIR / ("ABLATION.md" if args.table == "paper" else "OPTIONS.md")
    store = out.with_suffix(".json")
    check_writable(out, what="ablation table")
    check_writable(store, what="ablation rows")
    paper = args.table == "paper"
    table = ROWS if paper else OPTION_ROWS
    settings = {"steps": args.steps, "seeds": args.seeds, "minutes": args.minutes}
    todo = list(range(len(table))) if args.rows is None else sorted(set(args.rows))
    if any(not 0 <= i < len(table) for i in todo):
        ap.error(f"--rows: the table has rows 0..{len(table) - 1}")
    try:
        done, note = ({}, None) if args.rows is None else read_rows(store, settings)
    except ValueError as e:
        ap.error(str(e))
    missing = [name for i, (name, _, _) in enumerate(table) if i not in todo and name not in done]
    if missing:
        ap.error(f"{store} holds no row {missing}: run them too (add their numbers to --rows)")
    torch.set_num_threads(args.threads)
    if todo:
        done.update(measure_rows([table[i] for i in todo], paper, args))
    rows = [done[name] for name, _, _ in table]
    kept = {"note": note} if note and len(todo) < len(table) else {}  # a note on the rows not re-run
    atomic_write(store, json.dumps({"settings": settings, "rows": rows, **kept}, indent=1) + "\n")
    atomic_write(out, (to_markdown if paper else options_markdown)(rows, args))
    print(f"wrote {out} and {store}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
