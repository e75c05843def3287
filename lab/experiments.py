"""The paper's experiments (Sec. 4.3-4.4) on the lab's samples: ``python -m lab experiments``.

Trains the model family on the training split with fixed seeds and evaluates on the test split:

- Table 2 (representation power, Sec. 4.3): teacher-forced ``e_rec``, ``e_trec``, ``-log P``
  on each test clip (canonicalised at its first frame), averaged over clips (and over 3 draws of
  the posterior noise).
- Table 3 (motion frequency, Sec. 4.4.1): from the first frame, the first 10 % and the first
  50 % of each test clip (``lab.study.prefix_frames``), generate the rest of the clip 3 times;
  PSER / PSKLD of each generated continuation against the real one (``lab.metrics``, 135-D
  features), averaged over samples and clips.
- Table 4 (diversity, Sec. 4.4.2): std across the 3 samples, averaged over frames and features;
  and APD of the joint positions (metres).
- Beyond the paper: ``--long-s`` seconds (10 minutes by default) from the first frame of every
  test clip: foot skating, freeze score, loop score, and whether the rollout stays finite.
- Posterior collapse: active units (Burda et al.) of each stochastic model's posterior means on
  the test clips.

The results (JSON + Markdown, with the command, seeds, versions and timings) go to
``results/experiments{_quick}.{json,md}``; ``results/rollouts{_quick}.npz`` keeps the first
seconds of every model's long rollout from each test clip's first frame (for notebook 07).

Scale. The stored run is CPU-sized (widths in ``ExperimentConfig.full``: about 0.1-0.3 M
parameters per model, 2400 Adam steps on batches of 16 one-second windows, one torch thread;
about 15 minutes for the whole family on a shared 2-core CPU). The paper's scale (GRU width 1000, noise 32, AMASS ACCAD/CMU, many epochs) is
documented in ``PAPER_SCALE`` and not run here.
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm.auto import tqdm

from . import metrics as M
from .motion import Motion
from .utils import atomic_path, atomic_write

__all__ = [
    "ExperimentConfig", "MODEL_NAMES", "PAPER", "PAPER_SCALE", "build_model", "evaluate_representation",
    "evaluate_generation", "evaluate_long", "run", "check_claims", "to_markdown", "main", "RESULTS_DIR",
    "load_results", "load_rollouts", "markdown_sections", "test_features", "mean_spectrum", "plot_comparison",
    "plot_spectra", "plot_samples",
]

RESULTS_DIR = Path(__file__).resolve().parents[1] / "results"
PREFIXES = ("1-frame", "10%", "50%")
SAMPLE_CLIP = "dance_b"  # the test clip whose 3 generated continuations (1-frame prefix) are stored

# name -> (model family, short description). α in the Markdown, "a" in names you can type.
MODEL_NAMES: dict[str, str] = {
    "C-aRes-GRU": "two-stream VRNN, α-residual (α = 0.9), GRU, Charbonnier KL (the paper's model)",
    "C-aRes-LSTM": "same with LSTM cells",
    "C-LSTM": "LSTM cells without the α-residual",
    "C-aRes-GRU-stdKL": "C-αRes-GRU trained with the standard KL to N(0, I) instead of Ψ(KL) (posterior-collapse check)",
    "VQ-aRes": "QuaterNet-style 2-layer GRU + sampling layer (noise 32), α-residual, C-model loss",
    "VQ": "same without the α-residual",
    "Q": "QuaterNet-style 2-layer GRU, deterministic, α-residual, L_rec only",
    "S": "STCN-style dilated causal conv (128-frame receptive field), 3 latent layers, learned prior",
}

PAPER_SCALE = {
    "data": "AMASS ACCAD (252 seqs) or CMU (2061 seqs) at 120 Hz; test HumanEva (28) and MPI-Mosh (77)",
    "C": "VRNNConfig.paper_scale(): hidden 1000 per stream, latent 32 (the paper gives widths only for QuaterNet)",
    "Q/VQ": "QuaterNetConfig.paper_scale(): 2-layer GRU, hidden 1000, noise 32 (A.1)",
    "S": "STCNConfig(levels=7) receptive field 128 (A.1); widths not given in the paper",
    "loss": "λ_ts = 5, λ_vp = 1e-4 (VPoser), λ_KL = 1, no annealing (Sec. 3.3)",
}


def _pt(a, b):  # (PSER, PSKLD x 1e-3)
    return {"pser": a, "pskld_1e3": b}


# The paper's numbers, transcribed from Tables 2-4 (H = HumanEva, M = MPI-Mosh test sets).
PAPER: dict = {
    "table2": {  # e_rec, e_trec, -log P (None: not given; S's -log P is not comparable, "*")
        "H": {
            "Q-ACCAD": (0.013, 0.002, None), "VQ-ACCAD": (0.301, 0.005, 0.325), "VQ-aRes-ACCAD": (0.023, 0.002, 0.047),
            "VQ-CMU": (0.302, 0.005, 0.326), "VQ-aRes-CMU": (0.031, 0.002, 0.041), "S-ACCAD": (0.091, 0.005, 0.130),
            "S-CMU": (0.063, 0.003, 0.108), "C-LSTM-ACCAD": (0.256, 0.005, 0.283), "C-aRes-LSTM-ACCAD": (0.040, 0.002, 0.053),
            "C-aRes-GRU-ACCAD": (0.031, 0.002, 0.043), "C-LSTM-CMU": (0.071, 0.003, 0.091),
            "C-aRes-LSTM-CMU": (0.010, 0.002, 0.022), "C-aRes-GRU-CMU": (0.009, 0.002, 0.021),
        },
        "M": {
            "Q-ACCAD": (0.013, 0.001, None), "VQ-ACCAD": (0.171, 0.004, 0.190), "VQ-aRes-ACCAD": (0.015, 0.001, 0.034),
            "VQ-CMU": (0.173, 0.004, 0.192), "VQ-aRes-CMU": (0.019, 0.001, 0.024), "S-ACCAD": (0.088, 0.005, 0.126),
            "S-CMU": (0.056, 0.003, 0.099), "C-LSTM-ACCAD": (0.155, 0.004, 0.178), "C-aRes-LSTM-ACCAD": (0.017, 0.001, 0.024),
            "C-aRes-GRU-ACCAD": (0.016, 0.001, 0.023), "C-LSTM-CMU": (0.060, 0.003, 0.078),
            "C-aRes-LSTM-CMU": (0.008, 0.001, 0.015), "C-aRes-GRU-CMU": (0.007, 0.001, 0.015),
        },
    },
    "table3": {  # per prefix (1-frame, 10%, 50%): PSER / PSKLD (x 1e-3)
        "H": {
            "VQ-aRes-ACCAD": [_pt(-0.57, 0.91), _pt(-0.53, 1.00), _pt(-0.51, 1.70)],
            "VQ-aRes-CMU": [_pt(-0.74, 0.95), _pt(-0.72, 1.01), _pt(-0.63, 1.62)],
            "S-ACCAD": [_pt(-0.72, 0.91), _pt(-0.72, 0.96), _pt(-0.67, 1.50)],
            "C-aRes-LSTM-ACCAD": [_pt(-0.44, 0.82), _pt(-0.36, 0.89), _pt(-0.41, 1.53)],
            "C-aRes-GRU-ACCAD": [_pt(-0.31, 0.82), _pt(-0.30, 0.86), _pt(-0.29, 1.45)],
            "C-aRes-LSTM-CMU": [_pt(0.05, 0.92), _pt(0.01, 1.00), _pt(-0.07, 1.64)],
            "C-aRes-GRU-CMU": [_pt(-0.16, 0.88), _pt(-0.16, 0.91), _pt(-0.22, 1.48)],
        },
        "M": {
            "VQ-aRes-ACCAD": [_pt(-0.61, 1.37), _pt(-0.59, 1.50), _pt(-0.54, 2.31)],
            "VQ-aRes-CMU": [_pt(-0.78, 1.60), _pt(-0.70, 1.63), _pt(-0.59, 2.53)],
            "S-ACCAD": [_pt(-0.87, 1.98), _pt(-0.76, 1.82), _pt(-0.69, 2.83)],
            "C-aRes-LSTM-ACCAD": [_pt(-0.68, 1.44), _pt(-0.54, 1.48), _pt(-0.42, 2.34)],
            "C-aRes-GRU-ACCAD": [_pt(-0.34, 1.24), _pt(-0.33, 1.38), _pt(-0.36, 2.28)],
            "C-aRes-LSTM-CMU": [_pt(-0.11, 1.25), _pt(-0.13, 1.36), _pt(-0.14, 2.17)],
            "C-aRes-GRU-CMU": [_pt(-0.28, 1.23), _pt(-0.29, 1.33), _pt(-0.28, 2.10)],
        },
    },
    "table4": {  # diversity (std of 3 samples) per prefix
        "H": {
            "VQ-aRes-ACCAD": [0.10, 0.12, 0.10], "VQ-aRes-CMU": [0.007, 0.008, 0.01], "S-ACCAD": [0.03, 0.04, 0.05],
            "C-aRes-LSTM-ACCAD": [0.09, 0.10, 0.08], "C-aRes-GRU-ACCAD": [0.12, 0.11, 0.10],
            "C-aRes-LSTM-CMU": [0.22, 0.20, 0.16], "C-aRes-GRU-CMU": [0.15, 0.15, 0.13],
        },
        "M": {
            "VQ-aRes-ACCAD": [0.09, 0.09, 0.07], "VQ-aRes-CMU": [0.008, 0.01, 0.02], "S-ACCAD": [0.02, 0.04, 0.05],
            "C-aRes-LSTM-ACCAD": [0.06, 0.10, 0.10], "C-aRes-GRU-ACCAD": [0.12, 0.12, 0.11],
            "C-aRes-LSTM-CMU": [0.21, 0.20, 0.17], "C-aRes-GRU-CMU": [0.17, 0.17, 0.15],
        },
    },
}


@dataclass
class ExperimentConfig:
    """What ``run`` trains and evaluates. ``full()`` is the stored run, ``quick()`` the CI one."""

    name: str = "full"
    models: tuple[str, ...] = tuple(MODEL_NAMES)
    steps: int = 2400
    batch_size: int = 16
    seq_len: int = 32  # ~1 s windows: with 60, 5 of the 12 training clips (< 60 frames at 30 fps) were never sampled
    lr: float = 2e-3
    lambda_vp: float = 0.0  # the lab's pose prior is optional; -log P excludes it anyway (Sec. 4.3)
    train_seed: int = 0
    eval_seed: int = 1
    n_samples: int = 3  # samples per initial condition (the paper: 3)
    n_draws: int = 3  # posterior noise draws averaged in Table 2
    long_s: float = 600.0  # length of the beyond-paper rollouts (seconds)
    keep_s: float = 6.0  # seconds of each long rollout stored for the notebooks (keeps rollouts.npz < 5 MB)
    fps: float = 30.0
    threads: int = 1  # torch threads: on a shared 2-core machine 1 is many times faster than 2
    # widths
    c_embed: tuple[int, int] = (16, 64)  # translation, pose embedding
    c_hidden: tuple[int, int] = (32, 128)
    c_latent: tuple[int, int] = (8, 16)
    q_hidden: int = 128
    q_noise: int = 32
    s_channels: int = 64
    s_latent: int = 8
    s_hidden: int = 128

    @classmethod
    def full(cls, **kw) -> "ExperimentConfig":
        return cls(**kw)

    @classmethod
    def quick(cls, **kw) -> "ExperimentConfig":
        base = dict(name="quick", steps=30, batch_size=8, seq_len=24, long_s=20.0, keep_s=2.0, n_draws=1,
                    c_embed=(8, 16), c_hidden=(8, 32), c_latent=(4, 8), q_hidden=32, q_noise=8,
                    s_channels=16, s_latent=4, s_hidden=32)
        base.update(kw)
        return cls(**base)

    def __post_init__(self):
        unknown = [m for m in self.models if m not in MODEL_NAMES]
        if unknown:
            raise ValueError(f"unknown model(s) {unknown}; choose from {list(MODEL_NAMES)}")


def build_model(name: str, cfg: ExperimentConfig):
    """(model, TrainConfig) for one of ``MODEL_NAMES`` at the widths of ``cfg``."""
    from .models import TwoStreamVRNN, VRNNConfig
    from .models.baselines import STCN, QuaterNetConfig, QuaterNetRNN, STCNConfig
    from .train import TrainConfig

    kl = "charbonnier_sequence"
    lambda_kl = 1.0
    if name.startswith("C-"):
        rnn = "lstm" if "LSTM" in name else "gru"
        alpha = 0.9 if "aRes" in name else 0.0
        (te, pe), (th, ph), (tl, pl) = cfg.c_embed, cfg.c_hidden, cfg.c_latent
        model = TwoStreamVRNN(VRNNConfig(rnn=rnn, alpha=alpha, trans_embed=te, pose_embed=pe, trans_hidden=th,
                                         pose_hidden=ph, trans_latent=tl, pose_latent=pl))
        if name.endswith("stdKL"):
            kl = "standard"
    elif name in ("VQ-aRes", "VQ", "Q"):
        model = QuaterNetRNN(QuaterNetConfig(hidden=cfg.q_hidden, noise=cfg.q_noise, stochastic=name != "Q",
                                             alpha=0.0 if name == "VQ" else 0.9))
        if name == "Q":
            lambda_kl = 0.0  # L_rec only (A.1); Q has no KL anyway
    elif name == "S":
        model = STCN(STCNConfig(channels=cfg.s_channels, latent=cfg.s_latent, latent_hidden=cfg.s_hidden,
                                dec_hidden=2 * cfg.s_hidden))
        kl = "standard"  # STCN's own KL(q || p) to its learned prior
    else:
        raise ValueError(f"unknown model {name!r}; choose from {list(MODEL_NAMES)}")
    tc = TrainConfig(steps=cfg.steps, batch_size=cfg.batch_size, seq_len=cfg.seq_len, lr=cfg.lr,
                     lr_final=cfg.lr / 10, seed=cfg.train_seed, fps=cfg.fps, lambda_kl=lambda_kl,
                     lambda_vp=cfg.lambda_vp if name != "Q" else 0.0, kl_mode=kl)
    return model, tc


# ------------------------------------------------------------------------------ evaluation
def test_features(fps: float = 30.0) -> list[tuple[str, torch.Tensor]]:
    """[(name, (T, 135) canonical features)] of the test split, each clip canonicalised at its first frame."""
    from .canonical import canonicalize
    from .data import load_split

    out = []
    for m in load_split("test", fps=fps):
        c, _ = canonicalize(m.to(torch.float32))
        out.append((m.name, c.to_features().float()))
    return out


_test_features = test_features


def _per_element_kl(posteriors) -> float:
    """KL(q || N(0, I)) per latent element, averaged over streams (0 without streams)."""
    from .kl import kl_normal

    if not posteriors:
        return 0.0
    return float(torch.stack([kl_normal(mu, lv).mean() for mu, lv in posteriors]).mean())


@torch.no_grad()
def evaluate_representation(model, clips, n_draws: int = 3, generator: torch.Generator | None = None,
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
def evaluate_generation(model, clips, n_samples: int = 3, fps: float = 30.0,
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
def evaluate_long(model, clips, seconds: float, fps: float = 30.0, keep_s: float = 8.0,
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


def data_reference(clips, fps: float = 30.0) -> dict:
    """The beyond-paper metrics on the real test clips (what 'good' looks like on this data)."""
    rows = []
    for name, x in clips:
        p = _joints(x, fps)
        rows.append({"clip": name, "foot_skating_mps": M.foot_skating(p, fps),
                     "freeze": M.freeze_score(p, fps) if len(x) > fps + 1 else None, "frames": len(x)})
    return {"foot_skating_mps": float(np.mean([r["foot_skating_mps"] for r in rows])), "per_clip": rows}


# ----------------------------------------------------------------------------- the runner
def _versions() -> dict:
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=Path(__file__).parent, capture_output=True,
                                text=True, timeout=10).stdout.strip() or None
    except Exception:  # not a git checkout
        commit = None
    import lab

    return {"python": platform.python_version(), "torch": torch.__version__, "numpy": np.__version__,
            "lab": lab.__version__, "git_commit": commit, "platform": platform.platform()}


def run(cfg: ExperimentConfig, out_dir: Path | str | None = RESULTS_DIR, progress: bool = True,
        command: str | None = None) -> dict:
    """Train and evaluate every model of ``cfg``; write JSON/Markdown/npz to ``out_dir`` (None:
    write nothing) and return the results dict."""
    from .data import load_split
    from .train import prepare_clips, train
    from .utils import seed_everything

    old_threads = torch.get_num_threads()
    torch.set_num_threads(cfg.threads)
    t_all = time.time()
    try:
        seed_everything(cfg.train_seed)
        train_clips = prepare_clips(load_split("train", fps=cfg.fps), cfg.fps, mirror=True)
        test = _test_features(cfg.fps)
        results = {
            "command": command or "python -m lab experiments" + (" --quick" if cfg.name == "quick" else ""),
            "config": asdict(cfg), "versions": _versions(), "paper_scale": PAPER_SCALE,
            "seeds": {"train": cfg.train_seed, "eval": cfg.eval_seed},
            "data": {"train": [n for n in load_split_names("train")], "test": [n for n, _ in test],
                     "test_frames": {n: len(x) for n, x in test}, "fps": cfg.fps,
                     "reference": data_reference(test, cfg.fps)},
            "paper": PAPER, "models": {}, "timings_s": {},
        }
        excerpts = {}
        for name in tqdm(cfg.models, desc="experiments", disable=not progress):
            model, tc = build_model(name, cfg)
            t0 = time.time()
            res = train(model, train_clips, tc, progress=progress)
            t1 = time.time()
            g = torch.Generator().manual_seed(cfg.eval_seed)
            rep = evaluate_representation(model, test, cfg.n_draws, g, tc.lambda_ts, tc.lambda_kl)
            samples = {}
            gen = evaluate_generation(model, test, cfg.n_samples, cfg.fps, g, samples=samples)
            t2 = time.time()
            long, excerpt = evaluate_long(model, test, cfg.long_s, cfg.fps, cfg.keep_s, g)
            t3 = time.time()
            excerpts[name] = excerpt
            if ("1-frame", SAMPLE_CLIP) in samples:
                excerpts[f"gen__{name}"] = samples[("1-frame", SAMPLE_CLIP)]
            hist = res.history
            results["models"][name] = {
                "description": MODEL_NAMES[name], "class": type(model).__name__,
                "model_config": asdict(model.config), "parameters": model.num_parameters(),
                "train": {"steps": tc.steps, "kl_mode": tc.kl_mode, "lambda_kl": tc.lambda_kl,
                          "final_loss": float(np.mean(hist["loss"][-20:])), "final_rec": float(np.mean(hist["rec"][-20:]))},
                "table2": rep, "table3_4": gen, "long": long,
            }
            results["timings_s"][name] = {"train": round(t1 - t0, 1), "eval": round(t2 - t1, 1), "long": round(t3 - t2, 1)}
        results["timings_s"]["total"] = round(time.time() - t_all, 1)
        results["claims"] = check_claims(results)
    finally:
        torch.set_num_threads(old_threads)
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        suffix = "" if cfg.name == "full" else f"_{cfg.name}"
        atomic_write(out / f"experiments{suffix}.json", json.dumps(results, indent=1, default=_json_default) + "\n")
        atomic_write(out / f"experiments{suffix}.md", to_markdown(results))
        with atomic_path(out / f"rollouts{suffix}.npz") as tmp:
            np.savez_compressed(tmp, fps=np.float32(cfg.fps),
                                clips=np.array([n for n, _ in test]), sample_clip=np.array(SAMPLE_CLIP),
                                real=dict(test)[SAMPLE_CLIP].numpy().astype(np.float32), **excerpts)
    return results


def load_results(path: Path | str | None = None) -> dict:
    """The stored results (default ``results/experiments.json``) as a dict."""
    path = Path(path) if path is not None else RESULTS_DIR / "experiments.json"
    if not path.exists():
        raise FileNotFoundError(f"{path} not found: run `python -m lab experiments` (or --quick) first")
    try:
        res = json.loads(path.read_text())
    except ValueError as e:
        raise ValueError(f"{path}: not valid JSON ({e})") from e
    missing = [k for k in ("command", "config", "models", "claims") if k not in res]
    if missing:
        raise ValueError(f"{path}: not an experiments file (missing {missing})")
    return res


def load_rollouts(path: Path | str | None = None) -> dict:
    """The stored rollouts (default ``results/rollouts.npz``) as Motions.

    Returns {"fps", "clips": [test clip names], "long": {model: [Motion per clip]} (the first
    ``keep_s`` seconds of each long rollout from the clip's first frame, canonical frame; frame 0
    is real), "samples": {model: (S, T, 135) array} (the continuations of ``sample_clip`` from its
    first frame), "sample_clip", "real": (T, 135) that clip's real features}.
    """
    path = Path(path) if path is not None else RESULTS_DIR / "rollouts.npz"
    if not path.exists():
        raise FileNotFoundError(f"{path} not found: run `python -m lab experiments` (or --quick) first")
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    for k in ("fps", "clips", "sample_clip", "real"):
        if k not in arrays:
            raise ValueError(f"{path}: not a rollouts file (no {k!r} array)")
    fps, clips = float(arrays.pop("fps")), [str(c) for c in arrays.pop("clips")]
    out = {"fps": fps, "clips": clips, "sample_clip": str(arrays.pop("sample_clip")),
           "real": arrays.pop("real"), "long": {}, "samples": {}}
    for k, v in arrays.items():
        if k.startswith("gen__"):
            out["samples"][k[5:]] = v
        else:
            out["long"][k] = [Motion.from_features(torch.from_numpy(f), fps, name=f"{_disp(k)} · {c}")
                              for f, c in zip(v, clips)]
    return out


def markdown_sections(results: dict) -> dict[str, str]:
    """``to_markdown`` split at its "## " headings: {"header", "Table 2", "Table 3", "Table 4",
    "Beyond the paper", "claims"} -> Markdown text, for showing one table at a time."""
    parts = to_markdown(results).split("\n## ")
    out = {"header": parts[0]}
    for p in parts[1:]:
        title = p.split("\n", 1)[0]
        key = next((k for k in ("Table 2", "Table 3", "Table 4", "Beyond the paper") if title.startswith(k)), "claims")
        out[key] = "## " + p
    return out


def load_split_names(split: str) -> list[str]:
    from .data import splits

    return list(splits.TRAIN if split == "train" else splits.TEST)


def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, tuple):
        return list(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


# -------------------------------------------------------------------------------- claims
def _get(results, name, *path):
    d = results["models"].get(name)
    for p in path:
        if d is None:
            return None
        d = d.get(p) if isinstance(d, dict) else None
    return d


def _mean_over_prefixes(results, name, key, fn=lambda v: v):
    vals = [_get(results, name, "table3_4", p, key) for p in PREFIXES]
    return None if any(v is None for v in vals) else float(np.mean([fn(v) for v in vals]))


def check_claims(results: dict) -> list[dict]:
    """The paper's claims, each judged on our numbers: {"claim", "reproduced": bool|None, "evidence"}.

    None means a model needed for the comparison was not run (or diverged).
    """
    claims = []

    def add(claim, pairs, better):
        """pairs: [(a, b, value_a, value_b)]; reproduced if better(value_a, value_b) for all."""
        if not pairs or any(va is None or vb is None for _, _, va, vb in pairs):
            claims.append({"claim": claim, "reproduced": None, "evidence": "models missing or diverged"})
            return
        ok = [better(va, vb) for _, _, va, vb in pairs]
        ev = "; ".join(f"{a} {va:.4g} vs {b} {vb:.4g}" for a, b, va, vb in pairs)
        claims.append({"claim": claim, "reproduced": all(ok), "partly": any(ok) and not all(ok), "evidence": ev})

    er = lambda n: _get(results, n, "table2", "e_rec")  # noqa: E731
    add("α-residual lowers e_rec (Tab. 2)",
        [(a, b, er(a), er(b)) for a, b in (("C-aRes-LSTM", "C-LSTM"), ("VQ-aRes", "VQ"))
         if a in results["models"] and b in results["models"]], lambda x, y: x < y)
    c_models = [n for n in ("C-aRes-GRU", "C-aRes-LSTM") if n in results["models"]]
    baselines = [n for n in ("VQ-aRes", "S") if n in results["models"]]
    ps = lambda n: _mean_over_prefixes(results, n, "pser", abs)  # noqa: E731
    add("C-models have PSER nearer 0 than VQ and S (Tab. 3; |PSER| averaged over the 3 prefixes)",
        [(c, b, ps(c), ps(b)) for c in c_models for b in baselines], lambda x, y: x < y)
    dv = lambda n: _mean_over_prefixes(results, n, "diversity")  # noqa: E731
    add("C-models are more diverse than VQ and S (Tab. 4; std averaged over the 3 prefixes)",
        [(c, b, dv(c), dv(b)) for c in c_models for b in baselines], lambda x, y: x > y)
    au = lambda n: (None if _get(results, n, "table2", "active_units") is None  # noqa: E731
                    else _get(results, n, "table2", "active_units") / _get(results, n, "table2", "latent_dim"))
    if "C-aRes-GRU" in results["models"] and "C-aRes-GRU-stdKL" in results["models"]:
        add("Charbonnier KL avoids posterior collapse (Sec. 3.3; fraction of active latent units, "
            "Ψ(KL) vs standard KL)", [("C-aRes-GRU", "C-aRes-GRU-stdKL", au("C-aRes-GRU"), au("C-aRes-GRU-stdKL"))],
            lambda x, y: x > y)
        kls = [_get(results, n, "table2", "kl") for n in ("C-aRes-GRU", "C-aRes-GRU-stdKL")]
        if claims[-1]["reproduced"] is not None and None not in kls:
            claims[-1]["evidence"] += f" (KL per latent element {kls[0]:.2g} vs {kls[1]:.2g} nats)"
            if au("C-aRes-GRU") == 0 and au("C-aRes-GRU-stdKL") == 0:
                claims[-1]["evidence"] += "; both posteriors collapsed"
    return claims


# ------------------------------------------------------------------------------ markdown
def _disp(name: str) -> str:
    return name.replace("aRes", "αRes")


def _f(v, nd=3):
    if v is None:
        return "–"
    if isinstance(v, float) and (abs(v) >= 1e3 or (0 < abs(v) < 10 ** -nd)):
        return f"{v:.2e}"
    return f"{v:.{nd}f}"


def _paper_key(name: str) -> str | None:
    """Our model name -> the paper's ACCAD-trained row (ACCAD is the smaller training set)."""
    if name == "C-aRes-GRU-stdKL":
        return None
    return f"{name}-ACCAD"


def to_markdown(results: dict) -> str:
    """Tables 2-4 and the beyond-paper metrics, ours beside the paper's, plus the claims."""
    cfg = results["config"]
    models = results["models"]
    L = [f"# Experiments ({cfg['name']})", "",
         f"Command: `{results['command']}`  ",
         f"Seeds: train {results['seeds']['train']}, eval {results['seeds']['eval']}. "
         f"Versions: python {results['versions']['python']}, torch {results['versions']['torch']}, "
         f"numpy {results['versions']['numpy']}, lab {results['versions']['lab']} "
         f"(commit {str(results['versions']['git_commit'])[:10]}).  ",
         f"Data: train {', '.join(results['data']['train'])} (+ mirrored); test "
         + ", ".join(f"{n} ({k} frames)" for n, k in results['data']['test_frames'].items())
         + f" at {cfg['fps']:g} fps.  ",
         f"Training: {cfg['steps']} Adam steps, batch {cfg['batch_size']} × {cfg['seq_len']} frames, lr {cfg['lr']:g} "
         f"(cosine to 1/10), λ_ts = 5, λ_KL = 1, λ_vp = {cfg['lambda_vp']:g}, {cfg['threads']} torch thread(s). "
         f"Total time {results['timings_s']['total']:.0f} s.", "",
         "Ours: the lab's 15 retargeted DeepMimic clips (12 train, 3 test), CPU-sized models. Paper: AMASS, "
         "models trained on ACCAD, tested on HumanEva (H) — the paper's CMU-trained and MPI-Mosh numbers are in the "
         "JSON (`paper`). The scales differ by orders of magnitude in data and compute: compare the *orderings*, "
         "not the values.", ""]

    # Table 2
    L += ["## Table 2: representation power (teacher-forced, test clips)", "",
          "e_rec = mean|T̂−T| + mean|Θ̂−Θ|, e_trec the same on frame differences, −log P = e_rec + 5 e_trec + KL "
          "(KL per latent element; for S to its learned prior, not comparable: *). AU = active latent units "
          "(posterior-mean variance > 0.01).", "",
          "| model | e_rec | e_trec | −log P | AU | paper e_rec | paper e_trec | paper −log P |",
          "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    p2 = PAPER["table2"]["H"]
    for n, r in models.items():
        t = r["table2"]
        pk = _paper_key(n)
        pv = p2.get(pk) if pk else None
        au = f"{t['active_units']}/{t['latent_dim']}" if "active_units" in t else "–"
        star = "*" if n == "S" else ""
        L.append(f"| {_disp(n)} | {_f(t['e_rec'])} | {_f(t['e_trec'])} | {_f(t['neg_log_p'])}{star if t['neg_log_p'] is not None else ''} | {au} | "
                 + (" | ".join(_f(v) + (star if i == 2 and v is not None else "") for i, v in enumerate(pv)) if pv else "– | – | –") + " |")

    # Table 3
    L += ["", "## Table 3: motion frequency, PSER / PSKLD (×10⁻³) from the 1-frame, 10 % and 50 % prefixes", "",
          "PSKLD = KL(generated ‖ real) per feature, averaged (the reverse direction is in the JSON as "
          "`pskld_reverse`). Spectra of the 135-D features, DC included (as MotionGAN's `compute_ent_metrics`).", "",
          "| model | 1-frame | 10 % | 50 % | paper 1-frame | paper 10 % | paper 50 % |", "| --- | --- | --- | --- | --- | --- | --- |"]
    p3 = PAPER["table3"]["H"]
    for n, r in models.items():
        g = r["table3_4"]
        cells = [f"{_f(g[p]['pser'], 2)} / {_f(g[p]['pskld'] * 1e3 if g[p]['pskld'] is not None else None, 2)}" for p in PREFIXES]
        pv = p3.get(_paper_key(n) or "")
        pc = [f"{v['pser']:.2f} / {v['pskld_1e3']:.2f}" for v in pv] if pv else ["–"] * 3
        L.append(f"| {_disp(n)} | " + " | ".join(cells + pc) + " |")

    # Table 4
    L += ["", "## Table 4: diversity (std of 3 samples from the same prefix) and APD (joint positions, m)", "",
          "| model | std 1-frame | std 10 % | std 50 % | APD 1-frame | APD 10 % | APD 50 % | paper std 1-frame | 10 % | 50 % |",
          "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    p4 = PAPER["table4"]["H"]
    for n, r in models.items():
        g = r["table3_4"]
        pv = p4.get(_paper_key(n) or "")
        L.append(f"| {_disp(n)} | " + " | ".join([_f(g[p]["diversity"]) for p in PREFIXES] + [_f(g[p]["apd_m"]) for p in PREFIXES]
                                              + ([f"{v:g}" for v in pv] if pv else ["–"] * 3)) + " |")

    # long rollouts
    ref = results["data"]["reference"]
    L += ["", f"## Beyond the paper: {cfg['long_s']:g}-second rollouts from each test clip's first frame", "",
          "foot skating = mean horizontal speed of feet in ground contact (m/s; the real test clips: "
          f"{ref['foot_skating_mps']:.3f}); freeze = fraction of 1-s windows with mean joint speed < 5 cm/s; "
          "loop = peak autocorrelation of the pose velocity at lags ≥ 3 s (1 = exact repetition).", "",
          "| model | finite | foot skating (m/s) | freeze | loop | loop lag (s) | train (s) | eval (s) | long (s) |",
          "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for n, r in models.items():
        lg, tm = r["long"], results["timings_s"][n]
        lags = [x["loop_lag_s"] for x in lg["per_rollout"] if x["finite"]]
        L.append(f"| {_disp(n)} | {lg['finite']}/{lg['rollouts']} | {_f(lg['foot_skating_mps'])} | {_f(lg['freeze'], 2)} | "
                 f"{_f(lg['loop'], 2)} | {', '.join(f'{v:.1f}' for v in lags) or '–'} | {tm['train']:.0f} | {tm['eval']:.0f} | {tm['long']:.0f} |")

    # claims
    L += ["", "## The paper's claims on these samples", ""]
    for c in results["claims"]:
        verdict = {True: "**reproduces**", False: "**does not reproduce**", None: "not tested"}[c["reproduced"]]
        if c.get("partly"):
            verdict = "**partly** (not in every pair)"
        L.append(f"- {c['claim']}: {verdict}. {c['evidence']}.")
    L.append("")
    return "\n".join(L)


# -------------------------------------------------------------------------------- plots
def mean_spectrum(x, fps: float = 30.0, reference=None) -> tuple[np.ndarray, np.ndarray]:
    """(frequencies in Hz, mean over features of the normalised power spectrum) for the
    non-negative frequencies of a (T, D) clip, as ``lab.metrics.power_spectrum`` computes it
    (DC included). Features inactive in ``reference`` (default: ``x``) are left out."""
    x = M.as_float64(x)
    mask = M.active_features(x if reference is None else reference)
    p = M.power_spectrum(x[:, mask]).mean(axis=1)
    f = np.fft.fftfreq(len(x), d=1.0 / fps)
    keep = f >= 0
    return f[keep], p[keep]


def plot_spectra(clips: dict, fps: float = 30.0, reference=None, ax=None, styles: dict | None = None):
    """Mean normalised power spectrum of each (T, D) clip in ``clips`` ({label: array}), log scale."""
    import matplotlib.pyplot as plt

    ax = ax or plt.subplots(figsize=(6, 3.5))[1]
    for label, x in clips.items():
        f, p = mean_spectrum(x, fps, reference)
        ax.semilogy(f, p, **({"marker": ".", "label": label} | (styles or {}).get(label, {})))
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("mean normalised power")
    ax.legend(fontsize=8)
    return ax


def _paper_values(metric: str, name: str):
    pk = _paper_key(name)
    if metric == "e_rec":
        v = PAPER["table2"]["H"].get(pk or "")
        return None if v is None else [v[0]]
    if metric == "pser":
        v = PAPER["table3"]["H"].get(pk or "")
        return None if v is None else [x["pser"] for x in v]
    v = PAPER["table4"]["H"].get(pk or "")
    return None if v is None else list(v)


def plot_comparison(results: dict, metric: str, ax=None, log: bool = False):
    """Ours (solid) next to the paper's ACCAD/HumanEva numbers (hatched) for every model.

    metric: "e_rec" (Table 2), "pser" (Table 3, 3 prefixes) or "diversity" (Table 4, 3 prefixes).
    """
    import matplotlib.pyplot as plt

    if metric not in ("e_rec", "pser", "diversity"):
        raise ValueError(f"metric must be 'e_rec', 'pser' or 'diversity', got {metric!r}")
    names = list(results["models"])
    ax = ax or plt.subplots(figsize=(9, 3.2))[1]
    groups = ["teacher-forced"] if metric == "e_rec" else list(PREFIXES)
    w = 0.8 / (2 * len(groups))
    for i, n in enumerate(names):
        r = results["models"][n]
        ours = [r["table2"]["e_rec"]] if metric == "e_rec" else [r["table3_4"][p][metric] for p in PREFIXES]
        paper = _paper_values(metric, n)
        for k, g in enumerate(groups):
            x0 = i - 0.4 + w * (2 * k + 0.5)
            ax.bar(x0, ours[k] if ours[k] is not None else np.nan, w, color=f"C{k}", label=f"ours {g}" if i == 0 else None)
            if paper is not None:
                ax.bar(x0 + w, paper[k], w, color=f"C{k}", alpha=0.35, hatch="//", edgecolor=f"C{k}",
                       label=f"paper {g}" if n == "C-aRes-GRU" else None)
    ax.set_xticks(range(len(names)), [_disp(n) for n in names], rotation=30, ha="right", fontsize=8)
    ax.set_ylabel({"e_rec": "e_rec", "pser": "PSER (0 best)", "diversity": "diversity (std)"}[metric])
    if log:
        ax.set_yscale("log")
    if metric == "pser":
        ax.axhline(0, color="grey", lw=0.8)
    ax.legend(fontsize=7, ncol=2)
    return ax


def plot_samples(samples: dict, real: np.ndarray, feature: int = 2, fps: float = 30.0, axes=None,
                 ylabel: str = "pelvis z, canonical frame (m)"):
    """One feature over time of each model's generated samples (colours) against the real clip (black).

    samples: {model: (S, T-1, 135)} continuations from the first frame of ``real`` (T, 135).
    """
    import matplotlib.pyplot as plt

    names = list(samples)
    if axes is None:
        cols = min(4, len(names))
        _, axes = plt.subplots(-(-len(names) // cols), cols, figsize=(3 * cols, 2.2 * -(-len(names) // cols)),
                               sharex=True, sharey=True, squeeze=False)
    axes = np.asarray(axes).reshape(-1)
    t = np.arange(len(real)) / fps
    for ax, n in zip(axes, names):
        ax.plot(t, real[:, feature], color="k", lw=2, label="real")
        for s in samples[n]:
            ax.plot(t, np.concatenate([real[:1, feature], s[:, feature]]), lw=1)
        ax.set_title(_disp(n), fontsize=9)
    for ax in axes[len(names):]:
        ax.axis("off")
    for ax in axes[: len(names)]:  # the time axis, under the bottom row of panels
        spec = ax.get_subplotspec()
        if spec is None or spec.is_last_row():
            ax.set_xlabel("time (s)")
    axes[0].set_ylabel(ylabel)
    axes[0].legend(fontsize=7)
    axes[0].figure.tight_layout()
    return axes


# -------------------------------------------------------------------------------- CLI
def add_arguments(p: argparse.ArgumentParser) -> None:
    from .cli import COUNT, POSITIVE

    p.add_argument("--quick", action="store_true", help="small CI configuration (a few minutes)")
    p.add_argument("--out", default=str(RESULTS_DIR), help="output folder (default: results/)")
    p.add_argument("--models", nargs="+", default=None, choices=list(MODEL_NAMES), help="subset of models")
    p.add_argument("--steps", type=COUNT, default=None, help="override the training steps")
    p.add_argument("--long-s", type=POSITIVE, default=None, help="override the long-rollout length (seconds)")
    p.add_argument("--no-progress", action="store_true")


def run_from_args(args: argparse.Namespace, argv: list[str] | None = None) -> int:
    kw = {}
    if args.models:
        kw["models"] = tuple(args.models)
    if args.steps is not None:
        kw["steps"] = args.steps
    if args.long_s is not None:
        kw["long_s"] = args.long_s
    cfg = ExperimentConfig.quick(**kw) if args.quick else ExperimentConfig.full(**kw)
    cmd = "python -m lab experiments" + ("" if argv is None else " " + " ".join(argv))
    from .utils import check_writable

    try:  # the results are written after minutes of training: find an unwritable --out now
        check_writable(Path(args.out) / "experiments.json", what="--out folder")
    except OSError as e:
        print(f"python -m lab experiments: error: {e}", file=sys.stderr)
        return 2
    res = run(cfg, args.out, progress=not args.no_progress, command=cmd.strip())
    for c in res["claims"]:
        mark = "partly" if c.get("partly") else {True: "yes", False: "no", None: "--"}[c["reproduced"]]
        print(f"[{mark}] {c['claim']}")
    print(f"wrote {args.out}/experiments{'' if cfg.name == 'full' else '_' + cfg.name}.{{json,md}} in {res['timings_s']['total']:.0f} s")
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m lab experiments", description=__doc__.split("\n")[0])
    add_arguments(p)
    argv = sys.argv[1:] if argv is None else argv
    return run_from_args(p.parse_args(argv), argv)


if __name__ == "__main__":
    sys.exit(main())
