"""Ablations of the C-model one configuration at a time (notebook 08, ``python -m lab ablations``).

One *configuration* is the four knobs the paper discusses (Sec. 3.2-3.3, 4.3):

    alpha       the α-residual, n_{i+1} = α n_i + (1 - α) f_i            (0 = none, paper 0.9)
    lambda_kl   the weight of the KL term in the loss                      (paper 1; the slider spans
                1e-3 .. 1e3, since L_rec, summed over a window in lab.train's "step" units, is ~1e4)
    kl          "charbonnier" (Ψ(KL) per sequence, Eq. 7, the paper's) or "standard" (plain KL)
    cell        "gru" or "lstm"

``run_config`` trains a small ``TwoStreamVRNN`` for one configuration on the training split
(about a minute on one CPU thread, with a progress bar), evaluates it on the test split with the
functions of ``lab.experiments`` / ``lab.metrics``, and returns one *row*:

    e_rec, e_trec       teacher-forced reconstruction errors (Table 2)
    kl                  KL per latent element on the test clips (nats)
    active_units        posterior units whose mean varies with the data (Burda et al.), of latent_dim
    pser, pskld         spectra of the continuation generated from each test clip's first frame
                        vs the real clip (Table 3, 1-frame column; PSKLD in nats)
    diversity, apd_m    std across 3 samples from the same first frame (Table 4) and their APD (m)
    foot_skating_mps, freeze, loop   on ``long_s``-second rollouts (Sec. 5 limitations)

Rows and the first ``keep_s`` seconds of each rollout are cached on disk, one JSON + one npz per
configuration hash, in ``.cache/ablations/`` (git-ignored): moving a slider back to a value
already trained is instant. The hash covers the configuration, the torch version and every
source and data file of the ``lab`` package (so no edit to a model, a loss or an evaluator ever
serves stale rows).

Instructors precompute a grid before class: ``python -m lab ablations --grid`` (default grid
4 α × 3 λ_KL × 2 KL × 2 cells = 48 configurations, 30-60 s each).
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

from . import metrics as M
from .experiments import PREFIXES, test_features
from .motion import Motion
from .utils import atomic_path, atomic_write

__all__ = [
    "AblationConfig", "CACHE_DIR", "KL_CHOICES", "CELL_CHOICES", "config_key", "run_config", "load_cached",
    "load_rollout", "cached_rows", "grid", "rows_to_markdown", "plot_rows", "AblationApp", "main",
]

ROOT = Path(__file__).resolve().parents[1]
CACHE_DIR = ROOT / ".cache" / "ablations"
KL_CHOICES = {"charbonnier": "charbonnier_sequence", "standard": "standard"}  # UI name -> lab.kl mode
CELL_CHOICES = ("gru", "lstm")
# the code a cached row depends on, hashed into its key: every .py and .json file of the package (a
# hand-written list once left out the evaluators it calls, and so could serve stale rows)
LAB_DIR = Path(__file__).resolve().parent
_CACHE_FORMAT = 1


@dataclass(frozen=True)
class AblationConfig:
    """One ablation run. The four knobs first; the rest sizes the run (≤ 60 s on one CPU thread).

    Floats are rounded on construction (α to 2 decimals, λ_KL to 3 significant digits) so that a
    slider's float noise (0.9000000001) maps to the same cache entry as 0.9.
    """

    alpha: float = 0.9
    lambda_kl: float = 1.0
    kl: str = "charbonnier"
    cell: str = "gru"
    # training (a smaller ``ExperimentConfig.full``: same widths, fewer steps, shorter windows)
    steps: int = 400
    batch_size: int = 16
    seq_len: int = 32  # ~1 s windows: every training clip is longer (walk, the shortest, has 39 frames)
    lr: float = 2e-3
    seed: int = 0
    fps: float = 30.0
    embed: tuple[int, int] = (16, 64)  # translation, pose
    hidden: tuple[int, int] = (32, 128)
    latent: tuple[int, int] = (8, 16)
    # evaluation
    n_samples: int = 3
    long_s: float = 20.0  # seconds of rollout for foot skating / freeze / loop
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
        if self.steps < 1 or self.n_samples < 2 or self.long_s < 7.0 or self.keep_s <= 0:
            raise ValueError("AblationConfig: need steps >= 1, n_samples >= 2, keep_s > 0 and long_s >= 7 s "
                             "(the loop score looks at lags from 3 s to half the rollout)")
        object.__setattr__(self, "alpha", round(float(self.alpha), 2))
        object.__setattr__(self, "lambda_kl", float(f"{float(self.lambda_kl):.3g}"))
        for f in ("embed", "hidden", "latent"):
            object.__setattr__(self, f, tuple(int(v) for v in getattr(self, f)))

    @property
    def label(self) -> str:
        return f"α={self.alpha:g} λ_KL={self.lambda_kl:g} {self.kl} {self.cell.upper()}"


@lru_cache(maxsize=1)
def _code_fingerprint() -> str:
    h = hashlib.sha256(torch.__version__.encode())
    for path in sorted(p for p in LAB_DIR.rglob("*") if p.suffix in (".py", ".json") and "__pycache__" not in p.parts):
        h.update(path.relative_to(LAB_DIR).as_posix().encode() + b"\0" + path.read_bytes())
    return h.hexdigest()[:16]


def config_key(cfg: AblationConfig) -> str:
    """16 hex digits identifying ``cfg`` and the code that would train it (the cache file stem)."""
    blob = json.dumps({"config": asdict(cfg), "code": _code_fingerprint(), "format": _CACHE_FORMAT}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


# ------------------------------------------------------- evaluation on the three test samples
# The paper's figures on the DeepMimic test samples (clips of different lengths, one at a time),
# as lab.experiments computed them until it moved onto the corpus (2026-12-23): notebook 08's
# cached rows and figures are these. Issue 12, item 6 moves the ablations onto the corpus and
# lab.experiments' evaluators, and these go.
def _per_element_kl(posteriors) -> float:
    """KL(q || N(0, I)) per latent element, averaged over streams (0 without streams)."""
    from .kl import kl_normal

    if not posteriors:
        return 0.0
    return float(torch.stack([kl_normal(mu, lv).mean() for mu, lv in posteriors]).mean())


@torch.no_grad()
def _evaluate_representation(model, clips, n_draws: int = 3, generator: torch.Generator | None = None,
                            lambda_ts: float = 5.0, lambda_kl: float = 1.0) -> dict:
    """Table 2 for one model: teacher-forced e_rec, e_trec, -log P, KL and active units.

    clips: [(name, (T, 135))]. -log P = e_rec + λ_ts e_trec + λ_KL KL, with the KL per latent
    element (``_per_element_kl``; for S, to its learned prior) so that every term is a
    per-element average like e_rec (the paper's numbers satisfy -log P ≈ e_rec + 5 e_trec + KL).
    """
    from .kl import active_units

    g = generator or torch.Generator().manual_seed(0)
    model.eval()
    rows, mus = [], []
    for name, x in clips:
        x = x[None]
        er, et, kl = [], [], []
        for _ in range(n_draws if model.noise_dim else 1):
            eps = torch.randn(1, x.shape[1] - 1, model.noise_dim, generator=g) if model.noise_dim else None
            out = model(x, eps=eps)
            er.append(M.e_rec(out.pred, x[:, 1:]))
            et.append(M.e_trec(out.pred, x[:, 1:]))
            kl.append(_per_element_kl(out.posteriors))
        if out.posteriors:
            mus.append(torch.cat([mu[0] for mu, _ in out.posteriors], -1))
        r = {"clip": name, "e_rec": float(np.mean(er)), "e_trec": float(np.mean(et)), "kl": float(np.mean(kl))}
        r["neg_log_p"] = M.neg_log_p(r["e_rec"], r["e_trec"], r["kl"], lambda_ts, lambda_kl) if model.noise_dim else None
        rows.append(r)
    res = {k: float(np.mean([r[k] for r in rows])) for k in ("e_rec", "e_trec", "kl")}
    res["neg_log_p"] = float(np.mean([r["neg_log_p"] for r in rows])) if model.noise_dim else None
    res["per_clip"] = rows
    if mus:
        mu = torch.cat(mus, 0)
        res["active_units"], res["latent_dim"] = active_units(mu), int(mu.shape[-1])
    return res


def _joints(feats: torch.Tensor, fps: float) -> np.ndarray:
    """(T, 135) canonical features -> (T, 22, 3) joint positions (metres)."""
    return Motion.from_features(feats.float(), fps).joint_positions().numpy()


@torch.no_grad()
def _evaluate_generation(model, clips, n_samples: int = 3, fps: float = 30.0,
                        generator: torch.Generator | None = None, prefixes: tuple[str, ...] = PREFIXES,
                        samples: dict | None = None) -> dict:
    """Tables 3 and 4 for one model: per prefix, PSER / PSKLD (both directions) of the generated
    rest of each clip against the real rest, and the diversity (std) and APD (joint positions,
    metres) of ``n_samples`` continuations; averaged over samples and clips.

    prefixes: a subset of ``PREFIXES`` ("1-frame", "10%", "50%") to evaluate.
    samples: if a dict, ``samples[(prefix, clip)]`` receives the generated continuations,
        (n_samples, T - P, 135) float32 NumPy arrays (for the notebooks' plots)."""
    from .generate import rollout_features
    from .study import prefix_frames

    g = generator or torch.Generator().manual_seed(0)
    res = {}
    for pre in prefixes:
        rows = []
        for name, x in clips:
            P = prefix_frames(len(x), pre)
            prefix = x[:P][None].expand(n_samples, -1, -1).contiguous()
            gen = rollout_features(model, prefix, len(x) - P, g)
            real = x[P:]
            if samples is not None:
                samples[(pre, name)] = gen.numpy().astype(np.float32)
            if not torch.isfinite(gen).all():
                rows.append({"clip": name, "diverged": True})
                continue
            f = [M.frequency_metrics(s, real) for s in gen]
            rows.append({
                "clip": name, "given": P, "generated": len(x) - P,
                **{k: float(np.mean([fi[k] for fi in f])) for k in f[0]},
                "diversity": M.diversity(gen),
                "apd_m": M.apd(np.stack([_joints(s, fps).reshape(len(s), -1) for s in gen])),
            })
        ok = [r for r in rows if not r.get("diverged")]
        keys = ("pser", "pskld", "pskld_reverse", "diversity", "apd_m")
        res[pre] = {k: (float(np.mean([r[k] for r in ok])) if ok else None) for k in keys}
        res[pre]["per_clip"] = rows
    return res


@torch.no_grad()
def _evaluate_long(model, clips, seconds: float, fps: float = 30.0, keep_s: float = 8.0,
                  generator: torch.Generator | None = None, progress: bool = False) -> tuple[dict, np.ndarray]:
    """Beyond-paper metrics on ``seconds``-long rollouts from the first frame of every clip.

    Returns (metrics averaged over the rollouts, plus per rollout; (n_clips, keep_s * fps, 135)
    float32 features of the first ``keep_s`` seconds, for the notebooks).
    """
    from .generate import rollout_features

    g = generator or torch.Generator().manual_seed(0)
    n = int(round(seconds * fps))
    first = torch.stack([x[:1] for _, x in clips])  # (B, 1, 135): every clip's first frame
    gen = rollout_features(model, first, n, g, progress=progress)
    rows = []
    for (name, _), feats in zip(clips, gen):
        feats = torch.cat([first[len(rows)], feats], 0)
        if not torch.isfinite(feats).all():
            rows.append({"clip": name, "finite": False})
            continue
        p = _joints(feats, fps)
        loop = M.loop_score(feats[:, 3:].numpy(), fps)
        rows.append({
            "clip": name, "finite": True,
            "foot_skating_mps": M.foot_skating(p, fps),
            "freeze": M.freeze_score(p, fps),
            "loop": loop["score"], "loop_lag_s": loop["lag_s"],
            "pelvis_height_m": [float(feats[:, 2].min()), float(feats[:, 2].max())],
            "distance_m": float(np.linalg.norm(np.diff(feats[:, :2].numpy(), axis=0), axis=1).sum()),
        })
    ok = [r for r in rows if r["finite"]]
    res = {"seconds": seconds, "finite": len(ok), "rollouts": len(rows), "per_rollout": rows}
    for k in ("foot_skating_mps", "freeze", "loop"):
        res[k] = float(np.mean([r[k] for r in ok])) if ok else None
    keep = min(int(round(keep_s * fps)), n + 1)
    excerpt = torch.cat([first, gen[:, : keep - 1]], 1).numpy().astype(np.float32)
    return res, excerpt


# ------------------------------------------------------------------------------ data (once)
@lru_cache(maxsize=2)
def _data(fps: float):
    """(training feature clips incl. mirrors, [(name, (T, 135))] canonical test clips)."""
    from .data import load_split
    from .train import prepare_clips

    return prepare_clips(load_split("train", fps=fps), fps, mirror=True), test_features(fps)


# ------------------------------------------------------------------------------- one run
def _build(cfg: AblationConfig):
    from .models import TwoStreamVRNN, VRNNConfig
    from .train import TrainConfig

    (te, pe), (th, ph), (tl, pl) = cfg.embed, cfg.hidden, cfg.latent
    model = TwoStreamVRNN(VRNNConfig(rnn=cfg.cell, alpha=cfg.alpha, trans_embed=te, pose_embed=pe, trans_hidden=th,
                                     pose_hidden=ph, trans_latent=tl, pose_latent=pl))
    tc = TrainConfig(steps=cfg.steps, batch_size=cfg.batch_size, seq_len=cfg.seq_len, lr=cfg.lr, lr_final=cfg.lr / 10,
                     seed=cfg.seed, fps=cfg.fps, lambda_kl=cfg.lambda_kl, lambda_vp=0.0, kl_mode=KL_CHOICES[cfg.kl])
    return model, tc


def _paths(key: str, cache_dir: Path) -> tuple[Path, Path]:
    return cache_dir / f"{key}.json", cache_dir / f"{key}.npz"


def load_cached(cfg: AblationConfig, cache_dir: Path | str = CACHE_DIR) -> dict | None:
    """The cached row of ``cfg`` (with ``"cached": True``), or None if there is none.

    An unreadable or inconsistent cache entry is reported with a warning naming the file and
    treated as missing (it is recomputed and overwritten).
    """
    key = config_key(cfg)
    js, nz = _paths(key, Path(cache_dir))
    if not js.exists():
        return None
    try:
        row = json.loads(js.read_text())
        if row.get("key") != key or row.get("config") != json.loads(json.dumps(asdict(cfg))):
            raise ValueError("its key/config does not match the file name")
        if not nz.exists():
            raise ValueError(f"the rollout file {nz.name} is missing")
    except (ValueError, OSError) as e:  # json.JSONDecodeError is a ValueError
        warnings.warn(f"ablation cache entry {js} is unusable ({e}); recomputing it", stacklevel=2)
        return None
    row["cached"] = True
    return row


def run_config(cfg: AblationConfig | None = None, cache_dir: Path | str | None = CACHE_DIR, progress: bool = True,
               threads: int = 1) -> dict:
    """Train and evaluate one configuration, or return its cached row.

    Args:
        cfg: the configuration (default ``AblationConfig()``: the paper's choices).
        cache_dir: where rows and rollouts are cached (None: no cache, always train).
        progress: show tqdm bars (training steps).
        threads: torch threads while training (1 is fastest for these small models on a shared CPU).
    Returns:
        dict with the configuration (``config``, and its four knobs at the top level), the metrics
        listed in the module docstring, ``train_s`` (seconds), ``key`` and ``cached`` (bool).
    """
    from .train import train
    from .utils import seed_everything

    cfg = cfg or AblationConfig()
    if cache_dir is not None:
        row = load_cached(cfg, cache_dir)
        if row is not None:
            return row
    old = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        seed_everything(cfg.seed)
        train_clips, test = _data(cfg.fps)
        model, tc = _build(cfg)
        t0 = time.time()
        res = train(model, train_clips, tc, progress=progress)
        t1 = time.time()
        g = torch.Generator().manual_seed(cfg.eval_seed)
        rep = _evaluate_representation(model, test, 1, g, tc.lambda_ts, tc.lambda_kl)
        gen = _evaluate_generation(model, test, cfg.n_samples, cfg.fps, g, prefixes=("1-frame",))["1-frame"]
        long, excerpt = _evaluate_long(model, test, cfg.long_s, cfg.fps, cfg.keep_s, g)
    finally:
        torch.set_num_threads(old)
    key = config_key(cfg)
    row = {
        "key": key, "label": cfg.label, "alpha": cfg.alpha, "lambda_kl": cfg.lambda_kl, "kl": cfg.kl, "cell": cfg.cell,
        "e_rec": rep["e_rec"], "e_trec": rep["e_trec"], "kl_per_element": rep["kl"],
        "active_units": rep["active_units"], "latent_dim": rep["latent_dim"],
        "pser": gen["pser"], "pskld": gen["pskld"], "pskld_reverse": gen["pskld_reverse"],
        "diversity": gen["diversity"], "apd_m": gen["apd_m"],
        "foot_skating_mps": long["foot_skating_mps"], "freeze": long["freeze"], "loop": long["loop"],
        "finite": long["finite"], "rollouts": long["rollouts"],
        "final_loss": float(np.mean(res.history["loss"][-20:])), "train_s": round(t1 - t0, 1),
        "config": json.loads(json.dumps(asdict(cfg))), "code": _code_fingerprint(), "torch": torch.__version__,
    }
    if cache_dir is not None:
        js, nz = _paths(key, Path(cache_dir))
        js.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(nz) as tmp:
            np.savez_compressed(tmp, features=excerpt, clips=np.array([n for n, _ in test]), fps=np.float32(cfg.fps))
        atomic_write(js, json.dumps(row, indent=1) + "\n")  # written last: a row on disk means a complete entry
    row["cached"] = False
    row["_rollout"] = excerpt  # in memory only, so an uncached run can still be played
    row["_clips"] = [n for n, _ in test]  # ... and labelled by its clips' names, as a cached one is
    return row


def load_rollout(row: dict, cache_dir: Path | str = CACHE_DIR):
    """The cached rollouts of a row as ``Motion``s (one per test clip, canonical frame of its first
    frame; frame 0 is the real first frame, the rest is generated)."""
    from .motion import Motion

    if "_rollout" in row:
        feats, fps = row["_rollout"], row["config"]["fps"]
        names = row.get("_clips") or [f"rollout {i}" for i in range(len(feats))]
    else:
        path = _paths(row["key"], Path(cache_dir))[1]
        if not path.exists():
            raise FileNotFoundError(f"{path}: no cached rollout for {row.get('label', row['key'])}")
        with np.load(path, allow_pickle=False) as z:
            feats, names, fps = z["features"], [str(n) for n in z["clips"]], float(z["fps"])
    return [Motion.from_features(torch.from_numpy(np.asarray(f)), fps, name=n) for f, n in zip(feats, names)]


def cached_rows(cache_dir: Path | str = CACHE_DIR, current_code_only: bool = True) -> list[dict]:
    """Every row in the cache (by default only those computed with the current code)."""
    rows = []
    for js in sorted(Path(cache_dir).glob("*.json")):
        try:
            row = json.loads(js.read_text())
        except ValueError:
            continue
        if current_code_only and row.get("code") != _code_fingerprint():
            continue
        row["cached"] = True
        rows.append(row)
    return rows


def grid(alphas=(0.0, 0.5, 0.9, 0.99), lambdas=(0.01, 1.0, 100.0), kls=tuple(KL_CHOICES), cells=CELL_CHOICES,
         base: AblationConfig | None = None) -> list[AblationConfig]:
    """The product of the knob values, on top of ``base``'s run sizes."""
    base = base or AblationConfig()
    return [replace(base, alpha=a, lambda_kl=lk, kl=k, cell=c) for a in alphas for lk in lambdas for k in kls for c in cells]


# --------------------------------------------------------------------------- presentation
COLUMNS = (("α", "alpha", "{:g}"), ("λ_KL", "lambda_kl", "{:g}"), ("KL", "kl", "{}"), ("cell", "cell", "{}"),
           ("e_rec", "e_rec", "{:.3f}"), ("AU", None, None), ("PSER", "pser", "{:.2f}"),
           ("PSKLD", "pskld", "{:.2f}"), ("diversity", "diversity", "{:.2g}"), ("APD (m)", "apd_m", "{:.2g}"),
           ("foot skate (m/s)", "foot_skating_mps", "{:.2f}"), ("freeze", "freeze", "{:.2f}"))


def rows_to_markdown(rows: list[dict]) -> str:
    """A Markdown table of rows (3 significant digits or fewer)."""
    head = "| " + " | ".join(c for c, _, _ in COLUMNS) + " |"
    out = [head, "| " + " | ".join("---" for _ in COLUMNS) + " |"]
    for r in rows:
        cells = []
        for _, k, fmt in COLUMNS:
            if k is None:
                cells.append(f"{r['active_units']}/{r['latent_dim']}")
            else:
                v = r.get(k)
                cells.append("–" if v is None else fmt.format(v))
        out.append("| " + " | ".join(cells) + " |")
    return "\n".join(out)


def plot_rows(rows: list[dict], metrics=("e_rec", "pser", "diversity", "active_frac"), axes=None,
              at: AblationConfig | None = None):
    """Each metric against α (top row) and λ_KL (bottom row, log axis); marker = KL mode, colour = cell.

    A panel varies one knob only: the α row shows the runs at ``at``'s λ_KL, the λ_KL row those at
    ``at``'s α (default ``AblationConfig()``, the paper's α = 0.9, λ_KL = 1), so a point never mixes in
    another setting of the knob that the panel does not plot. "active_frac" is active_units / latent_dim.
    Without ``axes`` it draws on a new bare ``matplotlib.figure.Figure`` (no pyplot state, so it is safe
    in a widget callback). Returns the (2, len(metrics)) array of axes.
    """
    at = at or AblationConfig()
    if axes is None:
        from matplotlib.figure import Figure

        axes = Figure(figsize=(3.2 * len(metrics), 5.6)).subplots(2, len(metrics), squeeze=False)
    held = {"alpha": ("lambda_kl", at.lambda_kl, "λ_KL"), "lambda_kl": ("alpha", at.alpha, "α")}
    names = {"e_rec": "e_rec", "pser": "PSER (0 best)", "diversity": "diversity (std)", "active_frac": "active units (fraction)",
             "pskld": "PSKLD", "foot_skating_mps": "foot skating (m/s)", "apd_m": "APD (m)", "freeze": "freeze"}
    marker = {"charbonnier": "o", "standard": "x"}
    color = {"gru": "C0", "lstm": "C3"}
    for j, m in enumerate(metrics):
        for i, (x, xl) in enumerate((("alpha", "α"), ("lambda_kl", "λ_KL"))):
            ax = axes[i, j]
            for kl in marker:
                for cell in color:
                    other, value, _ = held[x]
                    sel = [r for r in rows if r["kl"] == kl and r["cell"] == cell and r[other] == value]
                    if not sel:
                        continue
                    ys = [r["active_units"] / r["latent_dim"] if m == "active_frac" else r[m] for r in sel]
                    ys = [np.nan if y is None else y for y in ys]  # None: every rollout diverged
                    ax.scatter([r[x] for r in sel], ys, marker=marker[kl], color=color[cell],
                               label=f"{kl}, {cell.upper()}")
            if x == "lambda_kl":  # the slider ranges, so points land where the knobs are
                ax.set_xscale("log")
                ax.set_xlim(10 ** -3.3, 10 ** 3.3)
            else:
                ax.set_xlim(-0.04, 1.03)
            if m == "active_frac":
                ax.set_ylim(-0.05, 1.05)
            other, value, oname = held[x]
            ax.set_xlabel(f"{xl}   (runs at {oname} = {value:g})")
            ax.set_ylabel(names.get(m, m))
            if m == "pser":
                ax.axhline(0, color="grey", lw=0.8)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    if handles:
        axes[0, 0].legend(fontsize=7)
    n = len(rows)
    axes[0, 0].figure.suptitle(f"{n} trained configuration{'' if n == 1 else 's'}; each panel varies one knob, "
                               "the other held at the value in its axis label", fontsize=9)
    axes[0, 0].figure.tight_layout()
    return axes


def figure_image(fig, dpi: int = 100):
    """``fig`` rendered to PNG as an ``IPython.display.Image`` (a bare Figure has no inline display of
    its own, and rendering it here keeps pyplot out of widget callbacks)."""
    import io

    from IPython.display import Image

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    return Image(data=buf.getvalue(), format="png")


class AblationApp:
    """Sliders + dropdowns + a Train button; each run is played and added to a running table/plot.

    ``app.widget`` is the ipywidgets box to display; ``app.train()`` is what the button calls
    (it also returns the row, so a notebook can call it directly). ``base`` sets the run sizes.
    """

    def __init__(self, base: AblationConfig | None = None, cache_dir: Path | str | None = CACHE_DIR):
        import ipywidgets as W

        self.base = base or AblationConfig()
        self.cache_dir = cache_dir
        self.rows: list[dict] = []
        b = self.base
        self.alpha = W.FloatSlider(value=b.alpha, min=0.0, max=0.99, step=0.01, description="α", readout_format=".2f")
        self.lambda_kl = W.FloatLogSlider(value=b.lambda_kl, base=10, min=-3, max=3, step=0.5, description="λ_KL",
                                          readout_format=".3g")
        self.kl = W.Dropdown(options=[("Charbonnier Ψ(KL) (paper)", "charbonnier"), ("standard KL", "standard")],
                             value=b.kl, description="KL")
        self.cell = W.Dropdown(options=[("GRU", "gru"), ("LSTM", "lstm")], value=b.cell, description="cell")
        self.button = W.Button(description="Train", button_style="primary", icon="play")
        self.button.on_click(self._on_click)
        self.log = W.Output()
        self.player = W.Output()
        self.table = W.Output()
        self.plot = W.Output()
        self.widget = W.VBox([W.HBox([W.VBox([self.alpha, self.lambda_kl]), W.VBox([self.kl, self.cell]), self.button]),
                              self.log, self.player, self.table, self.plot])

    def _on_click(self, _button) -> None:
        try:
            self.train()
        except Exception as e:  # a widget callback has nowhere to raise to: say it in the log
            with self.log:
                print(f"training failed: {type(e).__name__}: {e}")

    def config(self) -> AblationConfig:
        return replace(self.base, alpha=self.alpha.value, lambda_kl=self.lambda_kl.value, kl=self.kl.value,
                       cell=self.cell.value)

    def train(self) -> dict:
        """Train (or fetch from the cache) the configuration the widgets show; update the views."""
        from IPython.display import Markdown, display

        from .viz import MotionPlayer

        cfg = self.config()
        self.button.disabled = True
        try:
            self.log.clear_output()
            with self.log:
                row = load_cached(cfg, self.cache_dir) if self.cache_dir is not None else None
                print(f"{cfg.label}: " + ("from the cache" if row else "training ..."))
                row = row or run_config(cfg, self.cache_dir, progress=True)
            self.log.clear_output()
            with self.log:
                print(f"{cfg.label}: " + ("from the cache" if row["cached"] else f"trained in {row['train_s']:.0f} s"))
        finally:
            self.button.disabled = False
        self.rows = [r for r in self.rows if r["key"] != row["key"]] + [row]
        motions = [m for m in load_rollout(row, self.cache_dir or CACHE_DIR) if torch.isfinite(m.trans).all()]
        self.player.clear_output()
        with self.player:
            if motions:
                display(MotionPlayer(motions, labels=[m.name for m in motions], given_frames=1, width=640, height=300))
            else:
                print("every rollout of this configuration diverged (non-finite): nothing to play")
        self.table.clear_output()
        with self.table:
            display(Markdown(rows_to_markdown(self.rows)))
        # a bare Figure shown as an image: pyplot's figure manager (and its automatic redraw, which raced
        # with this callback and showed a log-axis ValueError in a browser) is not involved
        axes = plot_rows(self.rows, at=cfg)
        self.plot.clear_output(wait=True)
        with self.plot:
            display(figure_image(axes[0, 0].figure))
        return row


# -------------------------------------------------------------------------------- CLI
def main(argv: list[str] | None = None) -> int:
    """``python -m lab ablations``: one configuration, or ``--grid`` to precompute many."""
    from .cli import COUNT, NONNEG, POSITIVE, number

    p = argparse.ArgumentParser(prog="python -m lab ablations", description=__doc__.split("\n")[0])
    p.add_argument("--grid", action="store_true", help="precompute the product of --alphas, --lambdas, --kl, --cells")
    p.add_argument("--alphas", type=number(float, 0, 1, hi_open=True), nargs="+", default=None, help="α values (grid default: 0 0.5 0.9 0.99)")
    p.add_argument("--lambdas", type=NONNEG, nargs="+", default=None, help="λ_KL values (grid default: 0.01 1 100)")
    p.add_argument("--kl", nargs="+", choices=list(KL_CHOICES), default=None, help="KL modes (grid default: both)")
    p.add_argument("--cells", nargs="+", choices=list(CELL_CHOICES), default=None, help="cells (grid default: both)")
    p.add_argument("--steps", type=COUNT, default=None, help=f"training steps (default {AblationConfig.steps})")
    p.add_argument("--long-s", type=POSITIVE, default=None, help=f"rollout seconds (default {AblationConfig.long_s:g})")
    p.add_argument("--cache-dir", default=str(CACHE_DIR), help="cache folder (default .cache/ablations/)")
    p.add_argument("--list", action="store_true", help="print the cached rows (current code) and exit")
    p.add_argument("--no-progress", action="store_true")
    a = p.parse_args(sys.argv[1:] if argv is None else argv)
    if a.list:
        rows = cached_rows(a.cache_dir)
        print(rows_to_markdown(rows) if rows else f"no cached ablation rows in {a.cache_dir}")
        return 0
    base_kw = {k: v for k, v in (("steps", a.steps), ("long_s", a.long_s)) if v is not None}
    base = AblationConfig(**base_kw)
    if a.grid:
        cfgs = grid(a.alphas or (0.0, 0.5, 0.9, 0.99), a.lambdas or (0.01, 1.0, 100.0), a.kl or tuple(KL_CHOICES),
                    a.cells or CELL_CHOICES, base)
    else:  # one configuration: the first value of each option, else the default
        cfgs = [replace(base, alpha=(a.alphas or [base.alpha])[0], lambda_kl=(a.lambdas or [base.lambda_kl])[0],
                        kl=(a.kl or [base.kl])[0], cell=(a.cells or [base.cell])[0])]
    from tqdm.auto import tqdm

    rows, t0 = [], time.time()
    for cfg in tqdm(cfgs, desc="ablations", disable=a.no_progress or len(cfgs) == 1):
        rows.append(run_config(cfg, a.cache_dir, progress=not a.no_progress))
    print(rows_to_markdown(rows))
    n_new = sum(not r["cached"] for r in rows)
    print(f"{len(rows)} configurations ({n_new} trained, {len(rows) - n_new} from the cache) in {time.time() - t0:.0f} s; "
          f"cache: {a.cache_dir}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

