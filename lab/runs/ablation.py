"""Ablations of the C-model one knob at a time, each from several seeds (notebook 08, ``python -m lab ablations``).

One *configuration* is the four knobs the paper discusses (Sec. 3.2-3.3, 4.3) and the run's sizes:

    alpha       the α-residual, n_{i+1} = α n_i + (1 - α) f_i            (0 = none, paper 0.9)
    lambda_kl   the weight of the KL term in the loss                      (paper 1; the slider spans
                1e-3 .. 1e3, since L_rec, summed over a window's frames and features in lab.train's
                "step" units, runs to thousands)
    kl          "charbonnier" (Ψ(KL) per window, Eq. 7, the paper's), "standard" (plain KL per window)
                or "charbonnier_element" (Ψ of the per-element KL, the first author's later code)
    cell        "gru" or "lstm"

A *run* is one configuration trained from one ``seed``. ``run_config`` trains a small
``TwoStreamVRNN`` for one run on the CMU corpus's training subjects (mirrored, as
``lab.runs.experiments``; a few hundred steps on one CPU thread, with a progress bar) and
evaluates it with ``lab.runs.experiments.evaluate`` on a smaller test set of the held-out subjects
(``ablation_test_config``: 4-s clips, two per activity; 60-s rollouts from four of them, judged
by ``lab.eval.plausibility``), so a row here means what the same figure means in notebook 07. It
returns one *row* of figures, each the mean over the test clips (``ROW_FIGURES``):

    e_rec, e_trec, neg_log_p, kl_nats  Table 2 (-log P and the KL in nats per 32-frame window)
    active_fraction                    posterior units whose mean varies with the data (Burda et al.)
    abs_pser, pskld, diversity, apd_m  Tables 3-4, over the three prefixes
    plausible                          the fraction of the long rollouts that pass every measure

``run_seeds`` runs a configuration from several seeds (at least two: a single run cannot tell a
knob from seed noise), and ``configurations`` groups rows into configurations with the mean and
range of each figure over their seeds; the table and the plot show those.

Runs and the first ``keep_s`` seconds of their rollouts are cached on disk, one JSON + one npz per
run hash, in ``.cache/ablations/`` (git-ignored): moving a slider back to a value already trained
is instant. The hash covers the run, the torch version and every source and data file of the
``lab`` package (so no edit to a model, a loss or an evaluator ever serves stale rows).

Instructors precompute a grid before class: ``python -m lab ablations --grid`` (default grid
4 α × 3 λ_KL × 2 KL × 2 cells = 48 configurations from seeds 0 and 1, 96 runs).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import sys
import time
import warnings
from dataclasses import asdict, dataclass, replace
from functools import lru_cache
from pathlib import Path

import numpy as np
import torch
from matplotlib.figure import Figure
from tqdm.auto import tqdm

from ..io import MotionFormatError
from ..io.amass import read_npz
from ..models import TwoStreamVRNN
from ..motion import Motion
from ..train import TrainConfig, train
from ..utils import (
    COUNT,
    POSITIVE,
    atomic_path,
    atomic_write,
    check_writable,
    number,
    seed_everything,
)
from . import experiments as E

__all__ = [
    "AblationConfig", "CACHE_DIR", "KL_CHOICES", "CELL_CHOICES", "DEFAULT_SEEDS", "ROW_FIGURES", "config_key",
    "ablation_test_config", "run_config", "run_seeds", "load_cached", "load_rollout", "cached_rows", "configurations",
    "grid", "sweep", "save_rows", "load_stored", "stored_markdown", "rows_to_markdown", "plot_rows", "main",
]

ROOT = Path(__file__).resolve().parents[2]
CACHE_DIR = ROOT / ".cache" / "ablations"
# UI name -> (lab.losses.kl mode, lab.losses reduction)
KL_CHOICES = {"charbonnier": ("charbonnier_sequence", "sum"), "standard": ("standard", "sum"),
              "charbonnier_element": ("charbonnier_mean", "mean")}
KL_LABELS = {"charbonnier": "Ψ(KL) per window (paper)", "standard": "standard KL",
             "charbonnier_element": "Ψ(KL) per element"}
CELL_CHOICES = ("gru", "lstm")
DEFAULT_SEEDS = (0, 1)
# the figures of a row -> the lab.runs.experiments (seeds x clips) matrix each averages over the clips
# ("kl_nats": the row's "kl" is the knob)
ROW_FIGURES = {"e_rec": "e_rec", "e_trec": "e_trec", "neg_log_p": "neg_log_p", "kl_nats": "kl",
               "active_fraction": "active_fraction", "abs_pser": "abs_pser", "pser@1-frame": "pser@1-frame",
               "pskld": "pskld", "diversity": "diversity", "apd_m": "apd_m", "plausible": "plausible"}
# the code a cached row depends on, hashed into its key: every .py and .json file of the package (a
# hand-written list once left out the evaluators it calls, and so could serve stale rows)
LAB_DIR = Path(__file__).resolve().parents[1]
_CACHE_FORMAT = 2  # 2: on the corpus with lab.runs.experiments' evaluators (1: the DeepMimic samples)


@dataclass(frozen=True)
class AblationConfig:
    """One ablation run. The four knobs first, then the seed; the rest sizes the run (small
    enough to train while a student moves a slider, on one CPU thread).

    Floats are rounded on construction (α to 2 decimals, λ_KL to 3 significant digits) so that a
    slider's float noise (0.9000000001) maps to the same cache entry as 0.9.
    """

    alpha: float = 0.9
    lambda_kl: float = 1.0
    kl: str = "charbonnier"
    cell: str = "gru"
    seed: int = 0
    # training: the stored experiments' widths, windows, optimiser and full loss, fewer steps
    steps: int = 400
    batch_size: int = E.FAMILY_TRAIN.batch_size
    seq_len: int = E.FAMILY_TRAIN.seq_len
    lr: float = E.FAMILY_TRAIN.lr
    lambda_vp: float = E.FAMILY_TRAIN.lambda_vp
    fps: float = E.FAMILY_TRAIN.fps
    embed: tuple[int, int] = (E.C_MODEL.trans_embed, E.C_MODEL.pose_embed)  # translation, pose
    hidden: tuple[int, int] = (E.C_MODEL.trans_hidden, E.C_MODEL.pose_hidden)
    latent: tuple[int, int] = (E.C_MODEL.trans_latent, E.C_MODEL.pose_latent)
    # evaluation (``ablation_test_config``)
    n_samples: int = 3
    clips_per_category: int = 2
    long_s: float = 60.0  # seconds of rollout judged by lab.eval.plausibility (60 s: every measure but speed_w1)
    long_clips: int = 4
    keep_s: float = 8.0  # seconds of it kept in the cache for the player
    eval_seed: int = 1

    def __post_init__(self):
        if not (isinstance(self.alpha, (int, float)) and 0.0 <= self.alpha < 1.0):
            raise ValueError(f"AblationConfig.alpha must be in [0, 1), got {self.alpha!r}")
        if not (isinstance(self.lambda_kl, (int, float)) and self.lambda_kl > 0 and math.isfinite(self.lambda_kl)):
            raise ValueError(f"AblationConfig.lambda_kl must be a positive number, got {self.lambda_kl!r}")
        if self.kl not in KL_CHOICES:
            raise ValueError(f"AblationConfig.kl must be one of {list(KL_CHOICES)}, got {self.kl!r}")
        if self.cell not in CELL_CHOICES:
            raise ValueError(f"AblationConfig.cell must be one of {list(CELL_CHOICES)}, got {self.cell!r}")
        if not (isinstance(self.seed, int) and self.seed >= 0):
            raise ValueError(f"AblationConfig.seed must be an integer >= 0, got {self.seed!r}")
        if self.steps < 1 or self.n_samples < 2 or self.long_s < 1.0 or self.keep_s <= 0 or self.long_clips < 1:
            raise ValueError("AblationConfig: need steps >= 1, n_samples >= 2, long_clips >= 1, keep_s > 0 "
                             "and long_s >= 1 s")
        object.__setattr__(self, "alpha", round(float(self.alpha), 2))
        object.__setattr__(self, "lambda_kl", float(f"{float(self.lambda_kl):.3g}"))
        for f in ("embed", "hidden", "latent"):
            object.__setattr__(self, f, tuple(int(v) for v in getattr(self, f)))

    @property
    def label(self) -> str:
        """The configuration's knobs (without the seed)."""
        return f"α={self.alpha:g} λ_KL={self.lambda_kl:g} {self.kl} {self.cell.upper()}"


@lru_cache(maxsize=1)
def _code_fingerprint() -> str:
    h = hashlib.sha256(torch.__version__.encode())
    for path in sorted(p for p in LAB_DIR.rglob("*") if p.suffix in (".py", ".json") and "__pycache__" not in p.parts):
        h.update(path.relative_to(LAB_DIR).as_posix().encode() + b"\0" + path.read_bytes())
    return h.hexdigest()[:16]


def config_key(cfg: AblationConfig) -> str:
    """16 hex digits identifying the run ``cfg`` and the code that would train it (the cache file stem)."""
    blob = json.dumps({"config": asdict(cfg), "code": _code_fingerprint(), "format": _CACHE_FORMAT}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def _configuration(config: dict) -> str:
    """A run's configuration without its seed, as a string: the rows of one configuration share it."""
    return json.dumps({k: v for k, v in config.items() if k != "seed"}, sort_keys=True)


def ablation_test_config(cfg: AblationConfig) -> E.ExperimentConfig:
    """The ``lab.runs.experiments`` configuration a run is evaluated with: its widths and loss, and a
    smaller test set (4-s test-subject clips, ``clips_per_category`` per activity; ``long_s``
    seconds from ``long_clips`` of them), so a run stays quick enough for a slider."""
    (te, pe), (th, ph), (tl, pl) = cfg.embed, cfg.hidden, cfg.latent
    return E.ExperimentConfig(
        name="ablation", models=("C-aRes-GRU",), baselines=(), seeds=(cfg.seed,), eval_seed=cfg.eval_seed,
        n_samples=cfg.n_samples, n_draws=1, clip_s=4.0, clips_per_category=cfg.clips_per_category, long_s=cfg.long_s,
        long_clips=cfg.long_clips, keep_s=cfg.keep_s, keep_clips=cfg.long_clips, threads=1, workers=1,
        train=replace(E.FAMILY_TRAIN, steps=cfg.steps, batch_size=cfg.batch_size, seq_len=cfg.seq_len, lr=cfg.lr,
                      lr_final=cfg.lr / 10, lambda_vp=cfg.lambda_vp, fps=cfg.fps),
        c_model=replace(E.C_MODEL, trans_embed=te, pose_embed=pe, trans_hidden=th, pose_hidden=ph, trans_latent=tl,
                        pose_latent=pl))


def _build(cfg: AblationConfig) -> tuple[TwoStreamVRNN, TrainConfig]:
    """The run's C-model and TrainConfig, built as the experiments build theirs (``build_model``)."""
    kl_mode, reduction = KL_CHOICES[cfg.kl]
    spec = E.ModelSpec(f"C-model, {cfg.cell}, α = {cfg.alpha:g}, {cfg.kl} KL", "C", rnn=cfg.cell, alpha=cfg.alpha,
                       kl_mode=kl_mode, lambda_kl=cfg.lambda_kl, reduction=reduction)
    return E.build_model(spec, ablation_test_config(cfg), seed=cfg.seed)


def _paths(key: str, cache_dir: Path) -> tuple[Path, Path]:
    return cache_dir / f"{key}.json", cache_dir / f"{key}.npz"


def load_cached(cfg: AblationConfig, cache_dir: Path | str = CACHE_DIR) -> dict | None:
    """The cached row of the run ``cfg`` (with ``"cached": True``), or None if there is none.

    An unreadable or inconsistent cache entry is reported with a warning naming the file and
    treated as missing (it is recomputed and overwritten).
    """
    key = config_key(cfg)
    js, nz = _paths(key, Path(cache_dir))
    if not js.exists():
        return None
    try:
        row = _read_row(js)
        if row.get("key") != key or row.get("config") != json.loads(json.dumps(asdict(cfg))):
            raise ValueError("its key/config does not match the file name")
        if not nz.exists():
            raise ValueError(f"the rollout file {nz.name} is missing")
        _read_rollout(nz)
    except (ValueError, OSError) as e:  # json.JSONDecodeError and MotionFormatError are ValueErrors
        warnings.warn(f"ablation cache entry {js} is unusable ({e}); recomputing it", stacklevel=2)
        return None
    row["cached"] = True
    return row


def _read_row(js: Path) -> dict:
    """A cached row: a JSON object whose figures are numbers or None (``_mean`` never stores NaN,
    so a NaN there is damage, not a result). ValueError saying what is wrong otherwise."""
    try:
        row = json.loads(js.read_text())
    except RecursionError:
        raise ValueError("JSON nested too deeply") from None
    if not isinstance(row, dict):
        raise ValueError(f"holds a JSON {type(row).__name__}, not an object")
    for name in ROW_FIGURES:
        v = row.get(name)
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)):
            raise ValueError(f"its {name} is {v!r}, not a finite number")
    return row


def _read_rollout(path: Path) -> tuple[np.ndarray, list[str], float]:
    """(features, clip names, fps) of a cached rollout file; MotionFormatError naming it otherwise."""
    z = read_npz(path)
    missing = [k for k in ("features", "clips", "fps") if k not in z]
    if missing:
        raise MotionFormatError(path, f"not a cached rollout (no {', '.join(missing)})")
    return z["features"], [str(n) for n in z["clips"]], float(z["fps"])


def _mean(m) -> float | None:
    """The mean of a (1, clips) figure matrix over its finite entries (None if there are none:
    every continuation diverged, or a measure applied to no rollout)."""
    a = np.asarray(m, dtype=np.float64)
    a = a[np.isfinite(a)]
    return float(a.mean()) if a.size else None


def run_config(cfg: AblationConfig | None = None, cache_dir: Path | str | None = CACHE_DIR, progress: bool = True,
               threads: int = 1) -> dict:
    """Train and evaluate one run (one configuration, one seed), or return its cached row.

    Args:
        cfg: the run (default ``AblationConfig()``: the paper's choices, seed 0).
        cache_dir: where rows and rollouts are cached (None: no cache, always train).
        progress: show tqdm bars (training steps).
        threads: torch threads while training (1 is fastest for these small models on a shared CPU).
    Returns:
        dict with the run (``config``, its four knobs and seed at the top level), the ``ROW_FIGURES``
        (None where no clip gave a finite value), ``long_measures`` {measure: mean over the long
        rollouts where it applies}, ``failed_long`` (the measures each long rollout failed),
        ``train_s`` (seconds), ``key``, ``configuration`` (shared by the seeds of one configuration)
        and ``cached`` (bool).
    """
    cfg = cfg or AblationConfig()
    if cache_dir is not None:
        row = load_cached(cfg, cache_dir)
        if row is not None:
            return row
    ecfg = ablation_test_config(cfg)
    old = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        d = E.prepared_data(ecfg)
        seed_everything(cfg.seed)  # the initial weights
        model, tc = _build(cfg)
        t0 = time.time()
        res = train(model, d["train"], tc, progress=progress)
        t1 = time.time()
        out, arrays = E.evaluate(model, d["test"], d["windows"], tc.loss_config(), d["scale"], ecfg, cfg.seed)
    finally:
        torch.set_num_threads(old)
    values = E.figure_values([out])
    key = config_key(cfg)
    config = json.loads(json.dumps(asdict(cfg)))
    row = {
        "key": key, "label": cfg.label, "configuration": _configuration(config), "alpha": cfg.alpha,
        "lambda_kl": cfg.lambda_kl, "kl": cfg.kl, "cell": cfg.cell, "seed": cfg.seed,
        **{k: _mean(values[v]) for k, v in ROW_FIGURES.items()},
        "active_units": out["table2"]["active_units"], "latent_dim": out["table2"]["latent_dim"],
        "long_measures": {k[5:]: _mean(v) for k, v in values.items() if k.startswith("long:")},
        "failed_long": out["long"]["failed"], "long_clips": out["long"]["clips"],
        "final_loss": float(np.mean(res.history["loss"][-20:])), "train_s": round(t1 - t0, 1),
        "config": config, "code": _code_fingerprint(), "torch": torch.__version__,
    }
    if cache_dir is not None:
        js, nz = _paths(key, Path(cache_dir))
        js.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(nz) as tmp:
            np.savez_compressed(tmp, features=arrays["long"], clips=np.array(row["long_clips"]),
                                fps=np.float32(cfg.fps))
        atomic_write(js, json.dumps(row, indent=1) + "\n")  # written last: a row on disk means a complete entry
    row["cached"] = False
    row["_rollout"] = arrays["long"]  # in memory only, so an uncached run can still be played
    return row


def run_seeds(cfg: AblationConfig | None = None, seeds: tuple[int, ...] = DEFAULT_SEEDS,
              cache_dir: Path | str | None = CACHE_DIR, progress: bool = True, threads: int = 1,
              log=print) -> list[dict]:
    """``run_config`` for the configuration ``cfg`` from each of ``seeds`` (at least two distinct
    ones: one run cannot tell the effect of a knob from seed noise); one row per seed.
    ``log(str)`` is told where each row came from."""
    cfg = cfg or AblationConfig()
    seeds = tuple(int(s) for s in seeds)
    if len(set(seeds)) < 2 or len(set(seeds)) != len(seeds):
        raise ValueError(f"run_seeds: need at least two distinct seeds, got {seeds}")
    rows = []
    for s in seeds:
        run = replace(cfg, seed=s)
        row = load_cached(run, cache_dir) if cache_dir is not None else None
        if row is None:
            log(f"{cfg.label}, seed {s}: training ...")
            row = run_config(run, cache_dir, progress=progress, threads=threads)
            log(f"{cfg.label}, seed {s}: trained in {row['train_s']:.0f} s")
        else:
            log(f"{cfg.label}, seed {s}: from the cache")
        rows.append(row)
    return rows


def load_rollout(row: dict, cache_dir: Path | str = CACHE_DIR) -> list[Motion]:
    """The cached rollouts of a row as ``Motion``s in the world (one per long-rollout clip; frame
    0 is that clip's real first frame, the rest is generated)."""
    if "_rollout" in row:
        feats, fps, names = row["_rollout"], row["config"]["fps"], row["long_clips"]
    else:
        path = _paths(row["key"], Path(cache_dir))[1]
        if not path.exists():
            raise FileNotFoundError(f"{path}: no cached rollout for {row.get('label', row['key'])}")
        feats, names, fps = _read_rollout(path)
    return [Motion.from_features(torch.from_numpy(np.asarray(f)), fps, name=n) for f, n in zip(feats, names)]


def cached_rows(cache_dir: Path | str = CACHE_DIR, current_code_only: bool = True) -> list[dict]:
    """Every row in the cache (by default only those computed with the current code and format)."""
    rows = []
    for js in sorted(Path(cache_dir).glob("*.json")):
        try:
            row = _read_row(js)
        except (ValueError, OSError):
            continue
        if current_code_only and (row.get("code") != _code_fingerprint() or "configuration" not in row):
            continue
        row["cached"] = True
        rows.append(row)
    return rows


def configurations(rows: list[dict]) -> list[dict]:
    """Rows grouped by configuration (everything but the seed), in order of first appearance:
    [{"label", "alpha", "lambda_kl", "kl", "cell", "seeds", "rows", and per figure of
    ``ROW_FIGURES`` {"mean", "min", "max"} over the seeds (None if a seed has none)}]."""
    groups: dict[str, list[dict]] = {}
    for r in rows:
        groups.setdefault(r["configuration"], []).append(r)
    out = []
    for rs in groups.values():
        rs = sorted({r["seed"]: r for r in rs}.values(), key=lambda r: r["seed"])  # one row per seed
        g = {k: rs[0][k] for k in ("label", "alpha", "lambda_kl", "kl", "cell")}
        g.update(seeds=[r["seed"] for r in rs], rows=rs)
        for k in ROW_FIGURES:
            v = [r[k] for r in rs]
            g[k] = None if any(x is None for x in v) else {"mean": float(np.mean(v)), "min": min(v), "max": max(v)}
        out.append(g)
    return out


def sweep(base: AblationConfig | None = None) -> list[AblationConfig]:
    """One knob at a time around the paper's configuration (α 0.9, λ_KL 1, Ψ per window, GRU):
    α over 0, 0.5, 0.9, 0.99 and λ_KL over 0.01, 1, 100, each with Ψ(KL) and with the plain KL;
    the per-element Ψ and the LSTM at the paper's setting (14 configurations; the stored
    ``results/ablations.json``)."""
    base = base or AblationConfig()
    alphas = [replace(base, alpha=a, kl=k) for k in ("charbonnier", "standard") for a in (0.0, 0.5, 0.9, 0.99)]
    lambdas = [replace(base, lambda_kl=lk, kl=k) for k in ("charbonnier", "standard") for lk in (0.01, 100.0)]
    return alphas + lambdas + [replace(base, kl="charbonnier_element"), replace(base, cell="lstm")]


def grid(alphas=(0.0, 0.5, 0.9, 0.99), lambdas=(0.01, 1.0, 100.0), kls=("charbonnier", "standard"),
         cells=CELL_CHOICES, base: AblationConfig | None = None) -> list[AblationConfig]:
    """The product of the knob values, on top of ``base``'s run sizes (the seeds are ``run_seeds``')."""
    base = base or AblationConfig()
    return [replace(base, alpha=a, lambda_kl=lk, kl=k, cell=c)
            for a in alphas for lk in lambdas for k in kls for c in cells]


def save_rows(rows: list[dict], path: Path | str, command: str) -> None:
    """Write ``rows`` (with the command and versions) to ``path`` (JSON) and its Markdown table
    beside it (``.md``), each atomically."""
    path = Path(path)
    keep = [{k: v for k, v in r.items() if not k.startswith("_") and k != "cached"} for r in rows]
    doc = {"command": command, "versions": E.versions(), "seeds": sorted({r["seed"] for r in rows}), "rows": keep}
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, json.dumps(doc, indent=1) + "\n")
    atomic_write(path.with_suffix(".md"), stored_markdown(doc))


def stored_markdown(doc: dict) -> str:
    """The Markdown beside a stored ablation file: how it was made, and its table."""
    v = doc["versions"]
    return "\n".join([f"# Ablations, one knob at a time ({len(configurations(doc['rows']))} configurations)", "",
                      f"Command: `{doc['command']}`  ",
                      f"Code: lab {v['lab']}, commit {v['git_commit']}, torch {v['torch']}.", "",
                      "Each figure: the mean over the training seeds, and in brackets its range (lowest–highest seed); "
                      "each seed's figure is the mean over the test clips.", "", rows_to_markdown(doc["rows"]), ""])


def load_stored(path: Path | str | None = None) -> list[dict]:
    """The rows of a stored ablation file (default ``results/ablations.json``, written by
    ``python -m lab ablations --sweep --save results/ablations.json``); a clear error naming the
    file if it is missing or not one."""
    path = Path(path) if path is not None else E.RESULTS_DIR / "ablations.json"
    doc = E.read_results(path, f"python -m lab ablations --sweep --save {path}", ("rows",), "a stored ablation file")
    rows = doc["rows"]
    if not isinstance(rows, list) or any(not isinstance(r, dict) or "configuration" not in r for r in rows):
        raise ValueError(f"{path}: not a stored ablation file (no list of rows)")
    return rows


# --------------------------------------------------------------------------- presentation
COLUMNS = (("α", "alpha", "{:g}"), ("λ_KL", "lambda_kl", "{:g}"), ("KL", "kl", "{}"), ("cell", "cell", "{}"),
           ("seeds", "seeds", None), ("e_rec", "e_rec", "{:.3f}"), ("active units", "active_fraction", "{:.2f}"),
           ("KL (nats)", "kl_nats", "{:.3g}"), ("abs(PSER)", "abs_pser", "{:.2f}"), ("PSKLD", "pskld", "{:.2f}"),
           ("diversity", "diversity", "{:.2g}"), ("APD (m)", "apd_m", "{:.2g}"), ("plausible", "plausible", "{:.2f}"))
FIGURE_NAMES = {"e_rec": "e_rec", "e_trec": "e_trec", "abs_pser": "|PSER| (0 best)", "pser@1-frame": "PSER, 1-frame",
                "diversity": "diversity (std)", "active_fraction": "active units (fraction)", "pskld": "PSKLD",
                "apd_m": "APD (m)", "kl_nats": "KL (nats / window)", "neg_log_p": "−log P (nats / window)",
                "plausible": "plausible rollouts (fraction)"}


def rows_to_markdown(rows: list[dict]) -> str:
    """A Markdown table with one line per configuration: each figure's mean over the seeds and,
    in brackets, its range (lowest–highest seed)."""
    head = "| " + " | ".join(c for c, _, _ in COLUMNS) + " |"
    out = [head, "| " + " | ".join("---" for _ in COLUMNS) + " |"]
    for g in configurations(rows):
        cells = []
        for i, (_, k, fmt) in enumerate(COLUMNS):
            if k == "seeds":
                cells.append(",".join(map(str, g["seeds"])))
            elif i < 4:  # the knobs
                cells.append(fmt.format(g[k]))
            elif g[k] is None:
                cells.append("–")
            else:
                e = g[k]
                cells.append(f"{fmt.format(e['mean'])} ({fmt.format(e['min'])}–{fmt.format(e['max'])})")
        out.append("| " + " | ".join(cells) + " |")
    return "\n".join(out)


def plot_rows(rows: list[dict], metrics=("e_rec", "abs_pser", "diversity", "active_fraction"), axes=None,
              at: AblationConfig | None = None):
    """Each figure against α (top row) and λ_KL (bottom row, log axis), one configuration per
    point: the mean over its seeds, a bar from the lowest to the highest seed, and each seed as a
    small hollow dot just right of the bar. Marker = KL term, colour = cell.

    A panel varies one knob only: the α row shows the configurations at ``at``'s λ_KL, the λ_KL
    row those at ``at``'s α (default ``AblationConfig()``, the paper's α = 0.9, λ_KL = 1), so a
    point never mixes in another setting of the knob that the panel does not plot. Without
    ``axes`` it draws on a new bare ``matplotlib.figure.Figure`` (no pyplot state, so it is safe
    in a widget callback). Returns the (2, len(metrics)) array of axes.
    """
    at = at or AblationConfig()
    if axes is None:
        axes = Figure(figsize=(3.2 * len(metrics), 5.6)).subplots(2, len(metrics), squeeze=False)
    held = {"alpha": ("lambda_kl", at.lambda_kl, "λ_KL"), "lambda_kl": ("alpha", at.alpha, "α")}
    marker = {"charbonnier": "o", "standard": "x", "charbonnier_element": "^"}
    color = {"gru": "C0", "lstm": "C3"}
    groups = configurations(rows)
    for j, m in enumerate(metrics):
        for i, (x, xl) in enumerate((("alpha", "α"), ("lambda_kl", "λ_KL"))):
            ax = axes[i, j]
            other, value, oname = held[x]
            for kl in marker:
                for cell in color:
                    sel = [g for g in groups if g["kl"] == kl and g["cell"] == cell and g[other] == value and g[m]]
                    if not sel:
                        continue
                    xs = np.array([g[x] for g in sel], dtype=float)
                    mean = np.array([g[m]["mean"] for g in sel])
                    err = np.array([[g[m]["mean"] - g[m]["min"] for g in sel],
                                    [g[m]["max"] - g[m]["mean"] for g in sel]])
                    ax.errorbar(xs, mean, yerr=err, fmt=marker[kl], color=color[cell], capsize=3,
                                label=f"{KL_LABELS[kl]}, {cell.upper()}")
                    # each seed a hollow dot just right of its bar, where the bar's caps cannot hide it
                    shift = (lambda v: v * 1.35) if x == "lambda_kl" else (lambda v: v + 0.02)
                    dots = [(shift(g[x]), r[m]) for g in sel for r in g["rows"]]
                    ax.scatter(*zip(*dots), s=14, facecolors="none", edgecolors=color[cell], linewidths=0.8)
            if x == "lambda_kl":  # the slider ranges, so points land where the knobs are
                ax.set_xscale("log")
                ax.set_xlim(10 ** -3.3, 10 ** 3.3)
            else:
                ax.set_xlim(-0.04, 1.03)
            if m in ("active_fraction", "plausible"):
                ax.set_ylim(-0.05, 1.05)
            ax.set_xlabel(f"{xl}   (runs at {oname} = {value:g})")
            ax.set_ylabel(FIGURE_NAMES.get(m, m))
    fig = axes[0, 0].figure
    legend = {}  # every marker and colour drawn, once, below the panels (over a panel it hides points)
    for ax in axes.flat:
        legend.update(zip(*reversed(ax.get_legend_handles_labels())))
    if legend:
        fig.legend(list(legend.values()), list(legend), loc="lower center", ncol=min(4, len(legend)), fontsize=7)
    n, s = len(groups), sum(len(g["rows"]) for g in groups)
    fig.suptitle(f"{n} configuration{'' if n == 1 else 's'} ({s} runs): mean over seeds, bar = lowest to highest "
                 "seed, hollow dots (beside it) = seeds; each panel varies one knob, the other held at the value in "
                 "its axis label", fontsize=9)
    fig.tight_layout(rect=(0, 0.06 if legend else 0, 1, 1))
    return axes


# -------------------------------------------------------------------------------- CLI
def main(argv: list[str] | None = None) -> int:
    """``python -m lab ablations``: one configuration, or ``--grid`` to precompute many, each from ``--seeds``."""

    p = argparse.ArgumentParser(prog="python -m lab ablations", description=__doc__.split("\n")[0])
    p.add_argument("--grid", action="store_true", help="precompute the product of --alphas, --lambdas, --kl, --cells")
    p.add_argument("--sweep", action="store_true",
                   help="one knob at a time around the paper's configuration (14 configurations)")
    p.add_argument("--save", default=None, metavar="FILE",
                   help="also write the rows to FILE (.json) and its table (.md)")
    p.add_argument("--alphas", type=number(float, 0, 1, hi_open=True), nargs="+", default=None,
                   help="α values (grid default: 0 0.5 0.9 0.99)")
    p.add_argument("--lambdas", type=POSITIVE, nargs="+", default=None, help="λ_KL values (grid default: 0.01 1 100)")
    p.add_argument("--kl", nargs="+", choices=list(KL_CHOICES), default=None,
                   help="KL terms (grid default: charbonnier standard)")
    p.add_argument("--cells", nargs="+", choices=list(CELL_CHOICES), default=None, help="cells (grid default: both)")
    p.add_argument("--seeds", nargs="+", type=number(int, 0), default=list(DEFAULT_SEEDS),
                   help="training seeds of every configuration, at least two (default: 0 1)")
    p.add_argument("--steps", type=COUNT, default=None, help=f"training steps (default {AblationConfig.steps})")
    p.add_argument("--long-s", type=POSITIVE, default=None, help=f"rollout seconds (default {AblationConfig.long_s:g})")
    p.add_argument("--cache-dir", default=str(CACHE_DIR), help="cache folder (default .cache/ablations/)")
    p.add_argument("--list", action="store_true", help="print the cached configurations (current code) and exit")
    p.add_argument("--no-progress", action="store_true")
    a = p.parse_args(sys.argv[1:] if argv is None else argv)
    if a.list:
        rows = cached_rows(a.cache_dir)
        print(rows_to_markdown(rows) if rows else f"no cached ablation rows in {a.cache_dir}")
        return 0
    if len(set(a.seeds)) < 2 or len(set(a.seeds)) != len(a.seeds):
        p.error(f"--seeds: need at least two distinct seeds, got {' '.join(map(str, a.seeds))}")
    if a.save:  # the rows are written after minutes of training: find an unwritable --save now
        try:
            check_writable(Path(a.save), what="--save file")
        except OSError as e:
            p.error(str(e))
    base_kw = {k: v for k, v in (("steps", a.steps), ("long_s", a.long_s)) if v is not None}
    try:
        base = AblationConfig(**base_kw)
    except ValueError as e:
        p.error(str(e))
    if a.sweep:
        cfgs = sweep(base)
    elif a.grid:
        cfgs = grid(a.alphas or (0.0, 0.5, 0.9, 0.99), a.lambdas or (0.01, 1.0, 100.0),
                    a.kl or ("charbonnier", "standard"), a.cells or CELL_CHOICES, base)
    else:  # one configuration: the first value of each option, else the default
        cfgs = [replace(base, alpha=(a.alphas or [base.alpha])[0], lambda_kl=(a.lambdas or [base.lambda_kl])[0],
                        kl=(a.kl or [base.kl])[0], cell=(a.cells or [base.cell])[0])]
    rows, t0 = [], time.time()
    quiet = lambda line: None  # noqa: E731  (the bar and the summary say it)
    for cfg in tqdm(cfgs, desc="ablations", disable=a.no_progress or len(cfgs) == 1):
        rows += run_seeds(cfg, tuple(a.seeds), a.cache_dir, progress=not a.no_progress, log=quiet)
    print(rows_to_markdown(rows))
    n_new = sum(not r["cached"] for r in rows)
    if a.save:
        save_rows(rows, a.save, "python -m lab ablations " + " ".join(sys.argv[1:] if argv is None else argv))
        print(f"wrote {a.save} and {Path(a.save).with_suffix('.md')}")
    print(f"{len(cfgs)} configurations x {len(a.seeds)} seeds ({n_new} runs trained, "
          f"{len(rows) - n_new} from the cache) in {time.time() - t0:.0f} s; cache: {a.cache_dir}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
