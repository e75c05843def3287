"""What each of the shipped recipe's departures from the paper buys: ``python -m lab.pretrained.recipe_ablation``.

The shipped C-model (``lab.pretrained.train_shipped``) differs from the paper's recipe in a few
documented options. This script trains one row per option, adding them one at a time to the
paper's recipe on the same corpus, with the same seed and a short schedule (``--steps``), and
measures every row with ``lab.runs.recipe.measure`` (definitions there) on the same data:

    rec, KL pose       on 256 windows drawn from the validation subjects (``sampled_windows``)
    plausible          fraction of ``--minutes``-long rollouts (batch 1, from the first frame of
                       ``--seeds`` evenly spaced validation-subject clips, the model's raw output: no
                       gravity, since the rows measure what training buys) that pass every measure
                       of ``lab.eval.plausibility.assess``
    most failed        the measures that fail most often, with their counts
    speed m/s          median horizontal pelvis speed over all rollouts
    diverge 3 s (m)    mean distance between two samples' heading-free poses 3 s after the seed
                       frame (0 = deterministic: samples from one seed never differ)

The rows are written to ``lab/pretrained/ABLATION.md`` (atomically), and kept beside it as JSON
(``ABLATION.json``, with the one-step errors too), from which the Markdown is rendered. They are
a short-schedule comparison, not the shipped model's figures (those are in ``README.md`` and
``make benchmark``). ``--rows 7 8`` trains only those rows (0-based, in table order) and takes
the others from the JSON, which must hold them, measured with the same ``--steps``, ``--seeds``
and ``--minutes`` (``--rows`` alone renders the Markdown from the JSON); without ``--rows``
every row is trained. The recipe versions the rows name (r1, r2; r3 is the shipped one) are
described in ``docs/history/RECIPES.md``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import torch
from tqdm.auto import tqdm

from ..data import corpus_manifest, load_corpus
from ..data.corpus import SPLIT_SUBJECTS
from ..eval.benchmark import benchmark_reference
from ..models.pose_prior import load_pose_prior
from ..runs.recipe import RecipeFigures, corpus_seeds, measure, recipe_configs, sampled_windows, train_recipe
from ..utils import atomic_write, check_writable
from . import PRETRAINED_DIR
from .train_shipped import FPS, MODEL_CONFIG, SEED, TRAIN_CONFIG

# The rows up to r2's were measured on recipe r2 (the alpha-residual 0.9 about the last frame, no
# forecast or joint-position term, the prior process at the codes' own timescale). These fields
# turn the shipped recipe (r3) back into r2; the last three rows set them as shipped, one change a row.
R2_MODEL = dict(alpha=0.9, residual="alpha", prior_timescale=1.0)
R2_TRAIN = dict(lambda_forecast=0.0, lambda_joint=0.0)

# the paper's recipe on the corpus (world-frame velocity input, decoder sees z only, posterior
# sees the past only, lambda_KL = 1, teacher forcing), then the shipped options one at a time
PAPER_MODEL = dict(trans_input="velocity", decoder_sees_frame=False, posterior_sees_next=False, residual="alpha",
                   prior_process="white")
PAPER_TRAIN = dict(lambda_kl=1.0, own_rollout=0.0, lambda_contact=0.0)
_FITTED = dict(trans_input="heading", decoder_sees_frame=True, posterior_sees_next=True, prior_process="fitted")
_FITTED_TRAIN = dict(lambda_kl=TRAIN_CONFIG.lambda_kl, own_rollout=TRAIN_CONFIG.own_rollout,
                     lambda_contact=TRAIN_CONFIG.lambda_contact)
ROWS: list[tuple[str, dict, dict]] = [
    ("paper recipe (velocity input)", {}, {}),
    ("+ heading-frame input", dict(trans_input="heading"), {}),
    ("+ decoder sees the frame", dict(trans_input="heading", decoder_sees_frame=True), {}),
    ("+ posterior sees the next frame", dict(trans_input="heading", decoder_sees_frame=True, posterior_sees_next=True),
     {}),
    ("+ lambda_KL as shipped", dict(trans_input="heading", decoder_sees_frame=True, posterior_sees_next=True),
     dict(lambda_kl=TRAIN_CONFIG.lambda_kl)),
    ("+ own rollouts", dict(trans_input="heading", decoder_sees_frame=True, posterior_sees_next=True),
     dict(lambda_kl=TRAIN_CONFIG.lambda_kl, own_rollout=TRAIN_CONFIG.own_rollout)),
    # the next two rows each add one option to "+ own rollouts": the contact term (recipe r1), or
    # the fitted prior process instead (recipe r2)
    ("+ foot-contact term (recipe r1)",
     dict(trans_input="heading", decoder_sees_frame=True, posterior_sees_next=True),
     dict(lambda_kl=TRAIN_CONFIG.lambda_kl, own_rollout=TRAIN_CONFIG.own_rollout, lambda_contact=5.0)),
    ("+ fitted prior process, no contact term (recipe r2)", _FITTED, _FITTED_TRAIN),
    # then the changes from r2 to r3, one at a time on that row; the last row is the shipped recipe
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


def row_figures(f: RecipeFigures) -> dict:
    """One row's stored figures (``ABLATION.json``) from what ``lab.runs.recipe.measure`` found."""
    return {"rec": f.rec, "kl_pose": f.kl_pose, "plausible": f.plausible, "failing": f.failing(3), "speed": f.speed,
            "diverge_3s": f.diverge_3s, "one_step": f.one_step}


def _table(rows: list[dict]) -> list[str]:
    """The Markdown table of ``rows``."""
    head = ["recipe", "rec (val)", "KL pose (nats/seq)", "plausible", "most failed", "speed m/s", "diverge 3 s (m)",
            "train s"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        failing = ", ".join(f"{n} {c}" for n, c in r["failing"]) or "-"
        cells = [r["name"], f"{r['rec']:.0f}", f"{r['kl_pose']:.1f}", f"{r['plausible']:.0%}", failing,
                 f"{r['speed']:.2f}", f"{r['diverge_3s']:.3f}", f"{r['seconds']:.0f}"]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def to_markdown(rows: list[dict], args, split: str = "val", corpus: str | None = None) -> str:
    """The table of ``rows``; ``split``: the subjects the rollouts' seeds came from; ``corpus``: the
    first hex digits of the sha256 of the corpus they were measured on (said when not today's)."""
    shipped = corpus_manifest()["motion_sha256"]
    return "\n".join([
        "# What each option of the shipped recipe buys",
        "",
        f"Written by `python -m lab.pretrained.recipe_ablation --steps {args.steps} --seeds {args.seeds} "
        f"--minutes {args.minutes:g}`; do not edit by hand. Each row trains `TwoStreamVRNN` "
        f"({MODEL_CONFIG.trans_hidden}/{MODEL_CONFIG.pose_hidden} hidden) for {args.steps} steps on the corpus's "
        f"training subjects (seed {SEED}), adding one option to the row above (the foot-contact and the "
        "fitted-prior rows each add theirs to '+ own rollouts'); the last row is the shipped recipe. "
        f"Rollouts: {args.minutes:g} min "
        f"from the first frame of {args.seeds} {SPLIT_NAMES[split]}-subject clips; definitions in the module "
        "docstring. "
        "A short schedule: compare rows with each other, not with the shipped model's figures. "
        "Recipes r1 and r2 were shipped before the current one (`docs/history/RECIPES.md`).",
        *(["", f"Measured on an earlier corpus (`motion.npz` sha256 `{corpus}...`), not the one that ships "
               "now, and judged by the plausibility thresholds of that time; run every row again to measure "
               "them on today's."] if corpus and not shipped.startswith(corpus) else []),
        "",
        *_table(rows),
    ]) + "\n"


def read_rows(path: Path, settings: dict, any_split: bool = False) -> tuple[dict[str, dict], str | None, dict]:
    """The stored rows of ``path`` (a table's JSON) by name, its note on them (None if it has
    none) and the settings they were measured with (their split filled in); ({}, None,
    ``settings``) if there is no file. Raises ValueError naming the file if it is unreadable or was measured with other
    ``settings`` (``any_split``: whatever its split and corpus, for rendering a stored table)."""
    if not path.exists():
        return {}, None, settings
    try:
        stored = json.loads(path.read_text())
        rows, was = stored["rows"], dict(stored["settings"])
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise ValueError(f"{path}: not a stored ablation table ({e})") from None
    split = was.get("split", "test")  # tables stored before the seeds moved to validation
    loose = ("split", "corpus", "window_subjects") if any_split else ()
    if {k: v for k, v in {**was, "split": split}.items() if k not in loose} != {
            k: v for k, v in settings.items() if k not in loose}:
        raise ValueError(f"{path}: its rows were measured with {was}, this run uses {settings}; "
                         "run every row (no --rows) or use the stored settings")
    return {r["name"]: r for r in rows}, stored.get("note"), {**was, "split": split}


SEED_SPLIT = "val"  # the rows' rollouts start from these subjects' clips: choices are made on validation


def window_subjects() -> list[int]:
    """The subjects whose clips the rows' one-step windows come from: the validation subjects."""
    return sorted(SPLIT_SUBJECTS["val"])
SPLIT_NAMES = {"val": "validation", "test": "test"}


def row_configs(model_kw: dict, train_kw: dict, steps: int) -> tuple:
    """(VRNNConfig, TrainConfig) of one row: the shipped recipe turned back into r2 (``R2_*``),
    then into the paper's (``PAPER_*``), then the row's own options, each overriding the one
    before, trained for ``steps``."""
    return recipe_configs({**R2_MODEL, **PAPER_MODEL, **model_kw},
                          {**R2_TRAIN, **PAPER_TRAIN, **train_kw, "steps": steps})


def measure_rows(rows: list[tuple[str, dict, dict]], args) -> dict[str, dict]:
    """Train and measure each (name, model options, train options) row; {name: row}."""
    done = {}
    train_clips = load_corpus("train", fps=FPS)
    windows = sampled_windows("val", subjects=window_subjects())
    seeds = corpus_seeds(SEED_SPLIT, args.seeds)
    prior = load_pose_prior(args.pose_prior)
    reference = benchmark_reference(FPS)
    for name, model_kw, train_kw in tqdm(rows, desc="recipe ablation"):
        model, _, seconds = train_recipe(*row_configs(model_kw, train_kw, args.steps), train_clips, prior)
        row = {"name": name, "seconds": seconds,
               **row_figures(measure(model, windows, seeds, args.minutes, reference, gravity=None, samples=2))}
        done[name] = row
        print({k: v for k, v in row.items() if k != "one_step"}, "one-step e_rec", row["one_step"]["model"]["e_rec"],
              flush=True)
    return done


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=2500)
    ap.add_argument("--seeds", type=int, default=12, help="validation-subject clips to roll out from (spread evenly)")
    ap.add_argument("--minutes", type=float, default=3.0)
    ap.add_argument("--out", type=Path, default=PRETRAINED_DIR / "ABLATION.md",
                    help="default lab/pretrained/ABLATION.md")
    ap.add_argument("--rows", type=int, nargs="*", default=None,
                    help="train only these rows (0-based, table order); the others come from the table's JSON "
                         "(--rows alone: train nothing, render the Markdown from the JSON)")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--pose-prior", type=Path, default=None, help="PosePrior file for L_vp (default: the shipped one)")
    args = ap.parse_args(argv)
    out = args.out
    store = out.with_suffix(".json")
    check_writable(out, what="ablation table")
    check_writable(store, what="ablation rows")
    settings = {"steps": args.steps, "seeds": args.seeds, "minutes": args.minutes, "split": SEED_SPLIT,
                "corpus": corpus_manifest()["motion_sha256"][:16], "window_subjects": window_subjects()}
    todo = list(range(len(ROWS))) if args.rows is None else sorted(set(args.rows))
    if any(not 0 <= i < len(ROWS) for i in todo):
        ap.error(f"--rows: the table has rows 0..{len(ROWS) - 1}")
    try:
        done, note, was = ({}, None, settings) if args.rows is None else read_rows(store, settings, not todo)
    except ValueError as e:
        ap.error(str(e))
    missing = [name for i, (name, _, _) in enumerate(ROWS) if i not in todo and name not in done]
    if missing:
        ap.error(f"{store} holds no row {missing}: run them too (add their numbers to --rows)")
    torch.set_num_threads(args.threads)
    if todo:
        done.update(measure_rows([ROWS[i] for i in todo], args))
    rows = [done[name] for name, _, _ in ROWS]
    kept = {"note": note} if note and len(todo) < len(ROWS) else {}  # a note on the rows not re-run
    measured = was if not todo else settings  # rendering alone keeps what the rows were measured with
    atomic_write(store, json.dumps({"settings": measured, "rows": rows, **kept}, indent=1) + "\n")
    atomic_write(out, to_markdown(rows, args, measured["split"], measured.get("corpus")))
    print(f"wrote {out} and {store}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
