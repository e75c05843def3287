"""The paper's experiments (Sec. 4.3-4.4) on the CMU corpus, with seeds, intervals and trivial rows.

``python -m lab experiments`` trains the model family (``MODEL_NAMES``) on the corpus's training
subjects (``lab.data.load_corpus("train")``, mirrored), each from ``ExperimentConfig.seeds``
(3 training seeds), scores the three trivial predictors (``lab.models.extrapolate``:
zero velocity, constant velocity, a line through the last frames) beside them, and evaluates
everything on the same clips of the held-out **test subjects**:

- test clips (``test_set``): every test clip at least ``clip_s`` seconds long, cropped to its
  first ``clip_s`` seconds, at most ``clips_per_category`` per activity (evenly spaced), each in
  its canonical frame at its first frame;
- Table 2 (representation power, Sec. 4.3): teacher-forced ``e_rec``, ``e_trec`` (the paper's
  per-element figures, raw units) and ``-log P`` as the paper defines it, the training loss
  without the VPoser term, *with the KL term the model was trained with* (Psi of each window's
  KL for the C-models and VQ, the plain KL for the standard-KL C-model, STCN's KL to its learned
  prior for S): nats per window of ``seq_len`` frames, L1 in step units (``lab.losses``), each
  test clip cut into such windows. A deterministic predictor (Q, the trivial rows) has a
  point-mass latent: its -log P is its reconstruction term. Active latent units (Burda et al.)
  of each seed's posterior means over all test windows;
- Table 3 (motion frequency, Sec. 4.4.1): from the first frame, the first 10 % and the first
  50 % of each test clip (``lab.eval.metrics.prefix_frames``), ``n_samples`` continuations to the
  clip's length; PSER / PSKLD (both directions) of each against the real rest, 135-D features;
- Table 4 (diversity, Sec. 4.4.2): std across the samples (features), APD (joints, metres);
- beyond the paper: ``long_s`` seconds (10 minutes) from the first frame of ``long_clips`` test
  clips (one per activity first), judged by ``lab.eval.plausibility.assess`` (every calibrated
  measure; "plausible" = all pass), the models' raw output (no gravity).

Every figure is a (seeds x clips) matrix; ``lab.intervals`` gives its mean and a 95 % two-level
bootstrap interval, and judges each of the paper's claims (``CLAIMS``) from the interval of the
difference: reproduced, contradicted or undecided.

The results (JSON + Markdown, with the command, seeds, versions and timings) go to
``results/experiments{_quick}.{json,md}``; ``results/rollouts{_quick}.npz`` keeps the first
``keep_s`` seconds of seed 0's long rollouts (world frame) and its continuations of one dance
clip (for notebook 07). Two regime studies train one model under several KL terms
(``STUDIES``, ``--part kl`` / ``vq``): the paper's model where Ψ and the KL can differ
(``kl_study``), and VQ-αRes, whose posterior collapses under the paper's recipe, under weaker
KL terms (``vq_study``).

Scale. The stored run is CPU-sized (widths in ``ExperimentConfig``: about 0.2-0.3 M parameters
per model, 2400 Adam steps on batches of 16 one-second windows, one torch thread per model, two
models at a time; the family and the regime studies each take under an hour on a 2-core CPU,
and record their times in their results). The paper's scale (GRU width 1000,
noise 32, AMASS ACCAD/CMU, many epochs) is documented in ``PAPER_SCALE`` and not run here.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import platform
import subprocess
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import torch
from IPython.display import Markdown, display
from tqdm.auto import tqdm

import lab

from .. import intervals as I
from ..data import corpus_manifest, load_corpus, load_split
from ..eval import metrics as M
from ..eval.benchmark import evenly
from ..eval.metrics import prefix_frames
from ..eval.plausibility import assess
from ..generate import rollout_features, to_world
from ..losses import LossConfig, kl_term, total_loss
from ..losses.kl import active_units, charbonnier_grad, kl_normal
from ..models import TwoStreamVRNN, VRNNConfig
from ..models.baselines import STCN, QuaterNetConfig, QuaterNetRNN, STCNConfig
from ..models.extrapolate import EXTRAPOLATORS, Extrapolator
from ..motion import Motion
from ..motion.canonical import canonicalize
from ..train import TrainConfig, fit_statistics, prepare_clips, train
from ..utils import COUNT, POSITIVE, atomic_path, atomic_write, check_writable, seed_everything

__all__ = [
    "ExperimentConfig", "ModelSpec", "MODELS", "MODEL_NAMES", "BASELINE_NAMES", "CLAIMS", "PAPER", "PAPER_SCALE", "PREFIXES", "TestSet",
    "build_model", "test_set", "evaluate", "run", "summarize", "check_claims", "to_markdown", "main",
    "RESULTS_DIR", "load_results", "load_rollouts", "markdown_sections", "test_features", "mean_spectrum",
    "plot_comparison", "plot_spectra", "plot_samples", "plot_plausibility", "plot_claims", "plot_kl_study",
    "KL_REGIMES", "KL_CLAIMS", "VQ_REGIMES", "VQ_CLAIMS", "REGIMES", "STUDIES", "study_markdown", "kl_table",
    "load_kl_study", "load_study", "claims_against_study", "prepared_data", "figure_values", "test_windows", "versions", "read_results", "show_study",
]

RESULTS_DIR = Path(__file__).resolve().parents[2] / "results"
PREFIXES = ("1-frame", "10%", "50%")
SAMPLE_CATEGORY = "dance"  # the continuations of the first test clip of this activity are stored

@dataclass(frozen=True)
class ModelSpec:
    """One learned row of the family: what it is, how ``build_model`` builds it and trains it.

    family: "C" (``TwoStreamVRNN``), "Q" (``QuaterNetRNN``: Q when not ``stochastic``, else VQ)
    or "S" (``STCN``); rnn and alpha: the C-model's cell and α-residual (alpha also Q's/VQ's);
    kl_mode, lambda_kl, reduction: the KL term; vpose: trained with L_vp; paper_row: the key of
    the paper's ACCAD-trained row in ``PAPER`` (None: the paper has none)."""

    description: str
    family: str
    rnn: str = "gru"
    alpha: float = 0.9
    stochastic: bool = True
    kl_mode: str = "charbonnier_sequence"
    lambda_kl: float = 1.0
    reduction: str = "sum"
    vpose: bool = True
    paper_row: str | None = None


# name -> its spec, the one place a model variant is added. α in the Markdown, "a" in names you can type.
MODELS: dict[str, ModelSpec] = {
    "C-aRes-GRU": ModelSpec("two-stream VRNN, α-residual (α = 0.9), GRU, Charbonnier KL (the paper's model)", "C",
                            paper_row="C-aRes-GRU-ACCAD"),
    "C-aRes-LSTM": ModelSpec("same with LSTM cells", "C", rnn="lstm", paper_row="C-aRes-LSTM-ACCAD"),
    "C-LSTM": ModelSpec("LSTM cells without the α-residual", "C", rnn="lstm", alpha=0.0, paper_row="C-LSTM-ACCAD"),
    "C-aRes-GRU-stdKL": ModelSpec("C-αRes-GRU trained with the standard KL to N(0, I) instead of Ψ(KL) "
                                  "(posterior-collapse check)", "C", kl_mode="standard"),
    "VQ-aRes": ModelSpec("QuaterNet-style 2-layer GRU + sampling layer (noise 32), α-residual, C-model loss", "Q",
                         paper_row="VQ-aRes-ACCAD"),
    "VQ": ModelSpec("same without the α-residual", "Q", alpha=0.0, paper_row="VQ-ACCAD"),
    # L_rec only (A.1): no KL, and no VPoser term
    "Q": ModelSpec("QuaterNet-style 2-layer GRU, deterministic, α-residual, L_rec only", "Q", stochastic=False,
                   lambda_kl=0.0, vpose=False, paper_row="Q-ACCAD"),
    # STCN's own KL(q || p) to its learned prior, no Charbonnier
    "S": ModelSpec("STCN-style dilated causal conv (128-frame receptive field), 3 latent layers, learned prior", "S",
                   kl_mode="standard", paper_row="S-ACCAD"),
}
MODEL_NAMES: dict[str, str] = {n: m.description for n, m in MODELS.items()}
BASELINE_NAMES: dict[str, str] = {
    "zero-velocity": "hold the last frame (trivial; no training)",
    "constant-velocity": "x_{t+1} = 2 x_t - x_{t-1} on the features (trivial; no training)",
    "linear": "least-squares line through the last 8 frames, one frame on (trivial; no training)",
}
assert tuple(BASELINE_NAMES) == EXTRAPOLATORS

# The KL regime study (issue 12): the paper's model trained with Ψ(KL) and with the plain KL where
# Ψ can make a difference. Ψ'(s) = s / sqrt(1 + s²) is within 1 % of 1 once s > 7, so Eq. 7's
# Ψ of a window's KL (hundreds of nats at λ_KL = 1) trains like the KL itself; a large λ_KL
# squeezes the KL towards the few nats where Ψ' falls, and the per-element variant (the first
# author's later code) applies Ψ to a KL of ~0.1 nats, where Ψ' ≈ s.
# id -> (kl_mode, lambda_kl, reduction): every KL regime a study trains
REGIMES: dict[str, tuple[str, float, str]] = {
    "psi-seq-1": ("charbonnier_sequence", 1.0, "sum"), "kl-seq-1": ("standard", 1.0, "sum"),
    "psi-seq-100": ("charbonnier_sequence", 100.0, "sum"), "kl-seq-100": ("standard", 100.0, "sum"),
    "psi-seq-1000": ("charbonnier_sequence", 1000.0, "sum"), "kl-seq-1000": ("standard", 1000.0, "sum"),
    "psi-elem-1": ("charbonnier_mean", 1.0, "mean"), "kl-elem-1": ("standard_mean", 1.0, "mean"),
    "psi-seq-0.1": ("charbonnier_sequence", 0.1, "sum"), "psi-seq-0.01": ("charbonnier_sequence", 0.01, "sum"),
}
REGIME_NAMES = {r: f"{'Ψ(KL)' if r.startswith('psi') else 'KL'} per {'window (Eq. 7)' if '-seq-' in r else 'element'}, "
                   f"λ_KL = {REGIMES[r][1]:g}" for r in REGIMES}
KL_STUDY_MODEL = "C-aRes-GRU"
KL_REGIMES = {r: REGIMES[r] for r in ("psi-seq-1", "kl-seq-1", "psi-seq-100", "kl-seq-100", "psi-seq-1000",
                                      "kl-seq-1000", "psi-elem-1", "kl-elem-1")}
# The VQ study (issue 12, item 4): VQ-αRes's posterior collapses under the paper's recipe (its
# "posterior" sees only the past, and with the α-residual the decoder does well without it), so
# the KL term is weakened three ways: a smaller λ_KL in Eq. 7, and the later code's per-element Ψ.
VQ_STUDY_MODEL = "VQ-aRes"
VQ_REGIMES = {r: REGIMES[r] for r in ("psi-seq-1", "psi-seq-0.1", "psi-seq-0.01", "psi-elem-1")}
PARTS = ("family", "kl", "vq")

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
    baselines: tuple[str, ...] = tuple(BASELINE_NAMES)
    seeds: tuple[int, ...] = (0, 1, 2)  # training seeds of every learned model
    steps: int = 2400
    batch_size: int = 16
    seq_len: int = 32  # ~1 s windows
    lr: float = 2e-3
    lambda_vp: float = 1e-4  # the paper's full loss (Sec. 3.3), with the lab's stand-in VPoser; -log P excludes it
    eval_seed: int = 1
    n_samples: int = 3  # samples per initial condition (the paper: 3)
    n_draws: int = 3  # posterior noise draws averaged in Table 2
    clip_s: float = 4.0  # test clips at least this long, cropped to it
    clips_per_category: int = 8  # at most this many test clips per activity (walking is 2/3 of the test subjects')
    long_s: float = 600.0  # length of the beyond-paper rollouts (seconds)
    long_clips: int = 8  # rollouts from the first frame of this many test clips
    keep_s: float = 4.0  # seconds of each long rollout stored for the notebooks ...
    keep_clips: int = 4  # ... from the first this many long-rollout clips (keeps rollouts.npz near 3 MB)
    fps: float = 30.0
    threads: int = 1  # torch threads per model: on a shared 2-core machine 1 is many times faster than 2
    workers: int = 2  # models trained at once, one process each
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
        base = dict(name="quick", seeds=(0, 1), steps=30, batch_size=8, seq_len=24, n_draws=1, clip_s=3.0,
                    clips_per_category=1, long_s=20.0, long_clips=3, keep_s=2.0, keep_clips=3, workers=1,
                    c_embed=(8, 16), c_hidden=(8, 32), c_latent=(4, 8), q_hidden=32, q_noise=8,
                    s_channels=16, s_latent=4, s_hidden=32)
        base.update(kw)
        return cls(**base)

    def __post_init__(self):
        for field_name, known in (("models", MODEL_NAMES), ("baselines", BASELINE_NAMES)):
            unknown = [m for m in getattr(self, field_name) if m not in known]
            if unknown:
                raise ValueError(f"ExperimentConfig.{field_name}: unknown {unknown}; choose from {list(known)}")
        if not self.seeds or len(set(self.seeds)) != len(self.seeds):
            raise ValueError(f"ExperimentConfig.seeds must be distinct and at least one, got {self.seeds}")
        if self.clip_s * self.fps < 2 * self.seq_len:
            raise ValueError(f"ExperimentConfig: clip_s = {self.clip_s} s holds fewer than two {self.seq_len}-frame windows")


def build_model(name: str | ModelSpec, cfg: ExperimentConfig, seed: int = 0):
    """(model, TrainConfig) for one of ``MODELS`` (or a ``ModelSpec`` of one's own, as the
    ablations build theirs) at the widths of ``cfg``, trained from ``seed``."""
    spec = name if isinstance(name, ModelSpec) else MODELS.get(name)
    if spec is None:
        raise ValueError(f"unknown model {name!r}; choose from {list(MODELS)}")
    if spec.family == "C":
        (te, pe), (th, ph), (tl, pl) = cfg.c_embed, cfg.c_hidden, cfg.c_latent
        model = TwoStreamVRNN(VRNNConfig(rnn=spec.rnn, alpha=spec.alpha, trans_embed=te, pose_embed=pe, trans_hidden=th,
                                         pose_hidden=ph, trans_latent=tl, pose_latent=pl))
    elif spec.family == "Q":
        model = QuaterNetRNN(QuaterNetConfig(hidden=cfg.q_hidden, noise=cfg.q_noise, stochastic=spec.stochastic,
                                             alpha=spec.alpha))
    else:
        model = STCN(STCNConfig(channels=cfg.s_channels, latent=cfg.s_latent, latent_hidden=cfg.s_hidden,
                                dec_hidden=2 * cfg.s_hidden))
    tc = TrainConfig(steps=cfg.steps, batch_size=cfg.batch_size, seq_len=cfg.seq_len, lr=cfg.lr,
                     lr_final=cfg.lr / 10, seed=seed, fps=cfg.fps, lambda_kl=spec.lambda_kl,
                     lambda_vp=cfg.lambda_vp if spec.vpose else 0.0, kl_mode=spec.kl_mode, reduction=spec.reduction)
    return model, tc


# --------------------------------------------------------------------------------- data
def test_features(fps: float = 30.0) -> list[tuple[str, torch.Tensor]]:
    """[(name, (T, 135) canonical features)] of the lab's three DeepMimic test samples, each
    canonicalised at its first frame (the worked examples of notebook 07 and the ablations)."""

    out = []
    for m in load_split("test", fps=fps):
        c, _ = canonicalize(m.to(torch.float32))
        out.append((m.name, c.to_features().float()))
    return out


@dataclass
class TestSet:
    """The evaluation clips. feats (C, N, 135) canonical features of each clip's first N frames
    (its canonical frame at frame 0); clips, categories, subjects (C,); long (K,) indices of the
    clips the long rollouts start from; seeds [Motion] the first frame of each clip in the world
    (for ``lab.generate.to_world``); frames [CanonicalFrame]."""

    feats: torch.Tensor
    clips: list[str]
    categories: list[str]
    subjects: list[int]
    long: list[int]
    seeds: list[Motion]
    frames: list
    fps: float

    @property
    def sample(self) -> int:
        """The clip whose continuations are stored: the first of ``SAMPLE_CATEGORY`` (else the first)."""
        return next((i for i, c in enumerate(self.categories) if c == SAMPLE_CATEGORY), 0)


def test_set(cfg: ExperimentConfig) -> TestSet:
    """The test subjects' clips of at least ``clip_s`` seconds, cropped to it, at most
    ``clips_per_category`` per activity (evenly spaced in the corpus's order), activities in
    alphabetical order; ``long_clips`` of them (the first of each activity, then the second,
    ...) seed the long rollouts."""
    info = {c["clip"]: c for c in corpus_manifest()["clips"]}
    n = int(round(cfg.clip_s * cfg.fps))
    by_cat: dict[str, list[Motion]] = {}
    for m in load_corpus("test", fps=cfg.fps):
        if len(m) >= n:
            by_cat.setdefault(info[m.name]["category"], []).append(m)
    if not by_cat:
        raise ValueError(f"test_set: no test clip has {n} frames (clip_s = {cfg.clip_s} s)")
    chosen = [m for cat in sorted(by_cat) for m in evenly(by_cat[cat], cfg.clips_per_category)]
    feats, frames, seeds = [], [], []
    for m in chosen:
        m = m[:n].to(torch.float32)
        canon, frame = canonicalize(m)
        feats.append(canon.to_features().float())
        frames.append(frame)
        seeds.append(m[:1])
    cats = [info[m.name]["category"] for m in chosen]
    rank = [sum(c == cats[i] for c in cats[:i]) for i in range(len(cats))]  # 0 for each activity's first clip
    long = sorted(range(len(chosen)), key=lambda i: (rank[i], i))[: cfg.long_clips]
    return TestSet(torch.stack(feats), [m.name for m in chosen], cats, [int(info[m.name]["subject"]) for m in chosen],
                   sorted(long), seeds, frames, cfg.fps)


def test_windows(test: TestSet, seq_len: int) -> torch.Tensor:
    """(C, W, seq_len, 135): each test clip's canonical features cut into W non-overlapping
    windows, as ``lab.train.sample_batch`` cuts its training windows from canonical clips."""
    N = test.feats.shape[1]
    return torch.stack([test.feats[:, a:a + seq_len] for a in range(0, N - seq_len + 1, seq_len)], 1)


# ---------------------------------------------------------------------------- evaluation
def _generate(model, prefix: torch.Tensor, n: int, g: torch.Generator) -> torch.Tensor:
    if isinstance(model, Extrapolator):
        return model.continue_features(prefix, n)
    return rollout_features(model, prefix, n, g, path="auto")


def _joints(feats: torch.Tensor, fps: float) -> np.ndarray:
    """(T, 135) features -> (T, 22, 3) joint positions (metres)."""
    return Motion.from_features(feats.float(), fps).joint_positions().numpy()


@torch.no_grad()
def evaluate_representation(model, windows: torch.Tensor, loss_config: LossConfig, rec_scale: torch.Tensor,
                            n_draws: int, g: torch.Generator) -> dict:
    """Table 2 per clip from (C, W, L, 135) ``windows``: {"e_rec", "e_trec", "neg_log_p", "kl"}
    each (C,) (means over the clip's windows and ``n_draws`` posterior draws), and
    "active_units", "latent_dim" over all windows (None for a deterministic model).

    neg_log_p: the training loss without L_vp (``lab.losses.total_loss`` with ``loss_config``,
    whose KL term is the model's own), nats per window; kl: the plain KL of the posterior to
    N(0, I) (to S's prior), nats per window; psi_grad_sequence, psi_grad_element: Ψ'(s) where
    s is what Eq. 7 applies Ψ to (each window's KL summed over time and dimensions, per
    stream) or what the per-element variant does (the KL averaged over the clip's windows,
    time and dimensions, per stream), averaged over the streams: how much of the KL's gradient
    Ψ passes on (1: Ψ and the KL train alike)."""
    model.eval()
    cfg = replace(loss_config, lambda_vp=0.0)
    nd = model.noise_dim
    rows = {k: [] for k in ("e_rec", "e_trec", "neg_log_p", "kl", "psi_grad_sequence", "psi_grad_element")}
    mus = []
    for x in windows:
        acc = {k: [] for k in rows}
        for _ in range(n_draws if nd else 1):
            eps = torch.randn(x.shape[0], x.shape[1] - 1, nd, generator=g) if nd else None
            out = model(x, eps=eps)
            target = x[:, 1:]
            acc["e_rec"].append(M.e_rec(out.pred, target))
            acc["e_trec"].append(M.e_trec(out.pred, target))
            acc["neg_log_p"].append(float(total_loss(out, target, cfg, None, rec_scale)["loss"]))
            acc["kl"].append(float(kl_term(out.posteriors, "standard")))  # 0 without posteriors
            kls = [kl_normal(mu, lv) for mu, lv in out.posteriors]  # per stream (W, T-1, D)
            acc["psi_grad_sequence"].append(float(np.mean([charbonnier_grad(k.sum((1, 2))).mean() for k in kls])) if kls else 0.0)
            acc["psi_grad_element"].append(float(np.mean([charbonnier_grad(k.mean()) for k in kls])) if kls else 0.0)
        for k in rows:
            rows[k].append(float(np.mean(acc[k])))
        if out.posteriors:
            mus.append(torch.cat([mu for mu, _ in out.posteriors], -1).flatten(0, 1))
    res = {k: v for k, v in rows.items()}
    if mus:
        mu = torch.cat(mus, 0)
        res["active_units"], res["latent_dim"] = active_units(mu), int(mu.shape[-1])
    else:
        res["active_units"] = res["latent_dim"] = None
    return res


@torch.no_grad()
def evaluate_generation(model, test: TestSet, n_samples: int, g: torch.Generator,
                        prefixes: tuple[str, ...] = PREFIXES) -> tuple[dict, np.ndarray | None]:
    """Tables 3 and 4 per clip: {prefix: {"pser", "pskld", "pskld_reverse", "diversity",
    "apd_m"} each (C,) (NaN where a continuation is not finite)}, and the (S, N-1, 135) 1-frame
    continuations of the sample clip."""
    C, N, _ = test.feats.shape
    res, sample = {}, None
    for pre in prefixes:
        P = prefix_frames(N, pre)
        prefix = test.feats[:, :P].repeat_interleave(n_samples, 0)  # (C*S, P, 135), each clip's samples together
        gen = _generate(model, prefix, N - P, g).float().reshape(C, n_samples, N - P, -1)
        if pre == "1-frame":
            sample = gen[test.sample].numpy().astype(np.float32)
        rows = {k: [] for k in ("pser", "pskld", "pskld_reverse", "diversity", "apd_m")}
        for c in range(C):
            if not torch.isfinite(gen[c]).all():
                for k in rows:
                    rows[k].append(float("nan"))
                continue
            real = test.feats[c, P:]
            f = [M.frequency_metrics(s, real) for s in gen[c]]
            for k in ("pser", "pskld", "pskld_reverse"):
                rows[k].append(float(np.mean([fi[k] for fi in f])))
            rows["diversity"].append(M.diversity(gen[c]))
            rows["apd_m"].append(M.apd(np.stack([_joints(s, test.fps).reshape(len(s), -1) for s in gen[c]])))
        res[pre] = rows
    return res, sample


@torch.no_grad()
def evaluate_long(model, test: TestSet, seconds: float, keep_s: float, g: torch.Generator) -> tuple[dict, np.ndarray]:
    """``seconds`` of motion from the first frame of each of the ``test.long`` clips, in the
    world, judged by ``lab.eval.plausibility.assess``. Returns ({"clips", "plausible" (K,) 0/1,
    "failed" [[measure names]], "measures" {name: (K,) values}, "passed" {name: (K,) 0/1}},
    (K, keep, 135) float32 world-frame features of the first ``keep_s`` seconds)."""

    n = int(round(seconds * test.fps))
    first = test.feats[test.long, :1]  # (K, 1, 135)
    gen = _generate(model, first, n, g).float()
    res = {"clips": [test.clips[i] for i in test.long], "plausible": [], "failed": [], "measures": {}, "passed": {}}
    keep = min(int(round(keep_s * test.fps)), n + 1)
    excerpt = []
    for k, i in enumerate(test.long):
        feats = torch.cat([first[k], gen[k]], 0)
        m = to_world(feats, test.seeds[i], test.frames[i], 0.0, name=f"{test.clips[i]} rollout")
        excerpt.append(m.to_features()[:keep].numpy().astype(np.float32))
        if not torch.isfinite(feats).all():
            res["plausible"].append(0.0)
            res["failed"].append(["finite"])
            continue
        v = assess(m)
        res["plausible"].append(float(v.ok))
        res["failed"].append(v.failed())
        for name, meas in v.measures.items():
            if meas.applies:
                res["measures"].setdefault(name, {})[k] = float(meas.value)
                res["passed"].setdefault(name, {})[k] = float(meas.passed)
    K = len(test.long)
    for part in ("measures", "passed"):  # every rollout's entry, NaN where a measure did not apply
        res[part] = {name: [d.get(k, float("nan")) for k in range(K)] for name, d in res[part].items()}
    return res, np.stack(excerpt)


def evaluate(model, test: TestSet, windows: torch.Tensor, loss_config: LossConfig, rec_scale: torch.Tensor,
             cfg: ExperimentConfig, seed: int, long: bool = True) -> tuple[dict, dict]:
    """Every figure of one trained model (or trivial predictor) from one training seed:
    ({"table2", "table3_4", "long", "timings_s"}, {"long": excerpt, "sample": continuations});
    without ``long`` the long rollouts are skipped ("long" None)."""
    g = torch.Generator().manual_seed(cfg.eval_seed * 1_000_003 + seed)
    t0 = time.time()
    rep = evaluate_representation(model, windows, loss_config, rec_scale, cfg.n_draws, g)
    gen, sample = evaluate_generation(model, test, cfg.n_samples, g)
    t1 = time.time()
    long, excerpt = evaluate_long(model, test, cfg.long_s, cfg.keep_s, g) if long else (None, None)
    return ({"table2": rep, "table3_4": gen, "long": long, "timings_s": {"eval": round(t1 - t0, 1), "long": round(time.time() - t1, 1)}},
            {"long": excerpt, "sample": sample})


# ------------------------------------------------------------------------------- the runner
_DATA: dict = {}  # per process: the training clips, the test set, its windows and the L1 scale


def prepared_data(cfg: ExperimentConfig) -> dict:
    """What training and evaluation at ``cfg``'s sizes read, built once per process:
    {"train": the training subjects' feature clips with mirrors, "test": ``test_set(cfg)``,
    "windows": its ``test_windows``, "scale": (135,) the L1 scale every row's -log P uses}."""
    key = (cfg.fps, cfg.clip_s, cfg.clips_per_category, cfg.long_clips, cfg.seq_len)
    if _DATA.get("key") != key:
        train_clips = prepare_clips(load_corpus("train", fps=cfg.fps), cfg.fps, mirror=True)
        test = test_set(cfg)
        # one L1 scale for every row's -log P: the one train() fits for seed 0 (each model trained
        # with its own seed's estimate, which differs from it by the noise of 512 windows)
        scale = fit_statistics(None, train_clips, TrainConfig(seq_len=cfg.seq_len, seed=0, fps=cfg.fps), normalization=False)
        _DATA.clear()
        _DATA.update(key=key, train=train_clips, test=test, windows=test_windows(test, cfg.seq_len), scale=scale)
    return _DATA


def _task(name: str, seed: int, cfg: ExperimentConfig, regime: str | None = None) -> tuple[str, int, dict, dict]:
    """Train (learned models) and evaluate one row for one seed, in this process; with a
    ``regime`` (a key of ``REGIMES``), model ``name`` trained with that KL term instead, and
    evaluated without the long rollouts."""

    torch.set_num_threads(cfg.threads)
    d = prepared_data(cfg)
    t0 = time.time()
    if name in BASELINE_NAMES:
        model, info, loss_config = Extrapolator(name), {"parameters": 0}, LossConfig(lambda_kl=1.0)
    else:
        seed_everything(seed)  # the initial weights: the same in any process, whatever ran before
        model, tc = build_model(name, cfg, seed)
        if regime is not None:
            kl_mode, lambda_kl, reduction = REGIMES[regime]
            tc = replace(tc, kl_mode=kl_mode, lambda_kl=lambda_kl, reduction=reduction)
        res = train(model, d["train"], tc, progress=False)
        hist = res.history
        loss_config = tc.loss_config()
        info = {"parameters": model.num_parameters(), "model_config": asdict(model.config),
                "train": {"seed": seed, "steps": tc.steps, "kl_mode": tc.kl_mode, "lambda_kl": tc.lambda_kl,
                          "lambda_vp": tc.lambda_vp, "reduction": tc.reduction, "final_loss": float(np.mean(hist["loss"][-20:])),
                          "final_rec": float(np.mean(hist["rec"][-20:])), "final_kl": float(np.mean(hist["kl"][-20:]))}}
    t_train = round(time.time() - t0, 1)
    out, arrays = evaluate(model, d["test"], d["windows"], loss_config, d["scale"], cfg, seed, long=regime is None)
    out["timings_s"]["train"] = t_train
    out.update(info, cls=type(model).__name__)
    return name, seed, out, arrays


def versions() -> dict:
    """Python, torch, numpy, lab versions, the git commit (None outside a checkout) and the platform."""
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=Path(__file__).parent, capture_output=True,
                                text=True, timeout=10).stdout.strip() or None
    except Exception:  # not a git checkout
        commit = None

    return {"python": platform.python_version(), "torch": torch.__version__, "numpy": np.__version__,
            "lab": lab.__version__, "git_commit": commit, "platform": platform.platform()}


def _run_tasks(tasks: list[tuple[str, str, int, str | None]], cfg: ExperimentConfig, progress: bool,
               desc: str) -> dict[str, dict[int, tuple[dict, dict]]]:
    """Run ``_task`` for every (key, model, seed, regime) of ``tasks``, ``cfg.workers`` at a
    time (in this process if 1); {key: {seed: (figures, arrays)}}."""
    done: dict[str, dict[int, tuple[dict, dict]]] = {}
    bar = tqdm(total=len(tasks), desc=desc, disable=not progress)
    if cfg.workers > 1:
        with ProcessPoolExecutor(cfg.workers, mp_context=multiprocessing.get_context("spawn")) as pool:
            futures = {pool.submit(_task, n, s, cfg, r): k for k, n, s, r in tasks}
            for f in as_completed(futures):
                _, s, out, arrays = f.result()
                done.setdefault(futures[f], {})[s] = (out, arrays)
                bar.update(1)
    else:
        old = torch.get_num_threads()
        try:
            for k, n, s, r in tasks:
                done.setdefault(k, {})[s] = _task(n, s, cfg, r)[2:]
                bar.update(1)
        finally:
            torch.set_num_threads(old)
    bar.close()
    return done


def _row(per_seed: list[dict], description: str, kind: str, seeds: list[int]) -> dict:
    first = per_seed[0]
    row = {
        "description": description, "kind": kind, "class": first["cls"], "parameters": first["parameters"],
        "model_config": first.get("model_config"), "seeds": seeds,
        "train": [r["train"] for r in per_seed if "train" in r],
        "active_units": [r["table2"]["active_units"] for r in per_seed], "latent_dim": first["table2"]["latent_dim"],
        "values": figure_values(per_seed),
    }
    if first["long"] is not None:
        row["failed_long"] = [r["long"]["failed"] for r in per_seed]
    row["summary"] = summarize(row["values"])
    return row


def _header(cfg: ExperimentConfig, command: str | None, default: str) -> dict:
    return {"command": command or default + (" --quick" if cfg.name == "quick" else ""),
            "config": asdict(cfg), "versions": versions()}


def run(cfg: ExperimentConfig, out_dir: Path | str | None = RESULTS_DIR, progress: bool = True,
        command: str | None = None, parts: tuple[str, ...] = PARTS) -> dict:
    """Train and evaluate the rows of ``parts``: "family" (every model of ``cfg`` once per seed,
    the trivial rows once; ``experiments{_quick}.{json,md}``, ``rollouts{_quick}.npz``), "kl"
    (the KL regime study, ``KL_REGIMES``; ``kl_study{_quick}.{json,md}``) and "vq" (VQ-αRes
    under weaker KL terms, ``VQ_REGIMES``; ``vq_study{_quick}.{json,md}``). Writes to ``out_dir``
    (None: nothing) and returns {part: results dict}."""
    unknown = [p for p in parts if p not in PARTS]
    if unknown or not parts:
        raise ValueError(f"run: parts must be some of {PARTS}, got {parts}")
    out = {}
    suffix = "" if cfg.name == "full" else f"_{cfg.name}"
    if "family" in parts:
        out["family"] = _run_family(cfg, out_dir, progress, command, suffix)
    for part in ("kl", "vq"):
        if part in parts:
            out[part] = _run_study(part, cfg, out_dir, progress, command, suffix)
    return out


def _run_family(cfg: ExperimentConfig, out_dir, progress: bool, command: str | None, suffix: str) -> dict:
    t_all = time.time()
    tasks = [(n, n, s, None) for n in cfg.models for s in cfg.seeds] + [(b, b, 0, None) for b in cfg.baselines]
    done = _run_tasks(tasks, cfg, progress, "experiments: the family (model x seed)")
    test = prepared_data(cfg)["test"] if cfg.workers <= 1 else test_set(cfg)
    man = corpus_manifest()
    train_clips = [c for c in man["clips"] if c["split"] == "train"]
    results = _header(cfg, command, "python -m lab experiments") | {
        "paper_scale": PAPER_SCALE,
        "data": {"train": {"clips": len(train_clips), "minutes": round(sum(c["seconds"] for c in train_clips) / 60, 1),
                           "subjects": man["splits"]["train"], "mirrored": True},
                 "test": {"clips": test.clips, "categories": test.categories, "subjects": test.subjects,
                          "frames": int(test.feats.shape[1]), "long_clips": [test.clips[i] for i in test.long],
                          "sample_clip": test.clips[test.sample]}, "fps": cfg.fps},
        "paper": PAPER, "models": {}, "timings_s": {},
    }
    order = list(cfg.models) + list(cfg.baselines)
    for n in order:
        per_seed = [done[n][s][0] for s in sorted(done[n])]
        trivial = n in BASELINE_NAMES
        results["models"][n] = _row(per_seed, (MODEL_NAMES | BASELINE_NAMES)[n], "trivial" if trivial else "learned",
                                    [] if trivial else sorted(done[n]))
        results["timings_s"][n] = {k: round(sum(r["timings_s"][k] for r in per_seed), 1) for k in ("train", "eval", "long")}
    results["timings_s"]["total"] = round(time.time() - t_all, 1)
    results["claims"] = check_claims(results)
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        arrays = {}
        for n in order:
            s0 = done[n][min(done[n])][1]
            arrays[n] = s0["long"][: cfg.keep_clips]
            arrays[f"gen__{n}"] = s0["sample"]
        atomic_write(out / f"experiments{suffix}.json", json.dumps(results, indent=1, default=_json_default) + "\n")
        atomic_write(out / f"experiments{suffix}.md", to_markdown(results))
        with atomic_path(out / f"rollouts{suffix}.npz") as tmp:
            np.savez_compressed(tmp, fps=np.float32(cfg.fps), clips=np.array([test.clips[i] for i in test.long][: cfg.keep_clips]),
                                sample_clip=np.array(test.clips[test.sample]),
                                real=test.feats[test.sample].numpy().astype(np.float32), **arrays)
    return results


def _run_study(part: str, cfg: ExperimentConfig, out_dir, progress: bool, command: str | None, suffix: str) -> dict:
    """One regime study of ``STUDIES``: its model trained in each of its regimes from every seed."""
    t_all = time.time()
    model, regimes, claims, stem, title = STUDIES[part]
    tasks = [(r, model, s, r) for r in regimes for s in cfg.seeds]
    done = _run_tasks(tasks, cfg, progress, f"experiments: {title[4:]} (regime x seed)")
    results = _header(cfg, command, f"python -m lab experiments --part {part}") | {
        "model": model, "regimes": {r: dict(zip(("kl_mode", "lambda_kl", "reduction"), v)) for r, v in regimes.items()},
        "models": {}, "timings_s": {}}
    if part != "kl":  # the stored KL study predates the field; a file without it is the KL study
        results["study"] = part
    for r in regimes:
        per_seed = [done[r][s][0] for s in sorted(done[r])]
        results["models"][r] = _row(per_seed, REGIME_NAMES[r], "learned", sorted(done[r]))
        results["timings_s"][r] = {k: round(sum(x["timings_s"][k] for x in per_seed), 1) for k in ("train", "eval")}
    results["timings_s"]["total"] = round(time.time() - t_all, 1)
    results["claims"] = check_claims(results, claims)
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        atomic_write(out / f"{stem}{suffix}.json", json.dumps(results, indent=1, default=_json_default) + "\n")
        atomic_write(out / f"{stem}{suffix}.md", study_markdown(results))
    return results


def figure_values(per_seed: list[dict]) -> dict[str, list[list[float]]]:
    """Every figure of a row as a (seeds, clips) matrix (lists, for JSON): Table 2's per clip,
    Tables 3-4's per prefix and averaged over the prefixes, active units as a fraction (one
    column), the long rollouts' plausibility per rollout."""
    v: dict[str, list] = {}

    def put(key, row):
        v.setdefault(key, []).append([float(x) for x in row])

    for r in per_seed:
        t2 = r["table2"]
        for k in ("e_rec", "e_trec", "neg_log_p", "kl", "psi_grad_sequence", "psi_grad_element"):
            put(k, t2[k])
        if t2["latent_dim"]:
            put("active_fraction", [t2["active_units"] / t2["latent_dim"]])
        g = r["table3_4"]
        for p in PREFIXES:
            for k in ("pser", "pskld", "pskld_reverse", "diversity", "apd_m"):
                put(f"{k}@{p}", g[p][k])
        put("abs_pser", np.mean([np.abs(g[p]["pser"]) for p in PREFIXES], 0))
        for k in ("pskld", "diversity", "apd_m"):
            put(k, np.mean([g[p][k] for p in PREFIXES], 0))
        lg = r["long"]
        if lg is None:
            continue
        put("plausible", lg["plausible"])
        for name, vals in lg["measures"].items():
            put(f"long:{name}", vals)
        for name, vals in lg["passed"].items():
            put(f"pass:{name}", vals)
    return v


def summarize(values: dict[str, list[list[float]]]) -> dict[str, dict | None]:
    """{figure: ``lab.intervals.estimate`` of its matrix}, None where an entry is NaN (a
    diverged continuation, a measure that did not apply)."""
    out = {}
    for k, m in values.items():
        a = np.asarray(m, dtype=np.float64)
        out[k] = I.estimate(a) if a.size and np.isfinite(a).all() else None
    return out


def read_results(path: Path, run: str, keys: tuple[str, ...], what: str) -> dict:
    """A results JSON file (an object with ``keys``) as a dict; a clear error naming the file if
    it is missing (saying to run the command ``run`` that writes it), not JSON, or not ``what``."""
    if not path.exists():
        raise FileNotFoundError(f"{path} not found: run `{run}` first")
    try:
        res = json.loads(path.read_text())
    except ValueError as e:
        raise ValueError(f"{path}: not valid JSON ({e})") from e
    missing = [k for k in keys if k not in res] if isinstance(res, dict) else list(keys)
    if missing:
        raise ValueError(f"{path}: not {what} (missing {missing})")
    return res


def load_results(path: Path | str | None = None) -> dict:
    """The stored results (default ``results/experiments.json``) as a dict."""
    path = Path(path) if path is not None else RESULTS_DIR / "experiments.json"
    return read_results(path, "python -m lab experiments", ("command", "config", "models", "claims"), "an experiments file")


def load_kl_study(path: Path | str | None = None) -> dict:
    """The stored KL regime study (default ``results/kl_study.json``) as a dict."""
    return load_study("kl", path)


def load_study(part: str, path: Path | str | None = None) -> dict:
    """The stored regime study ``part`` ("kl" or "vq"; default ``results/<its stem>.json``) as a dict."""
    stem = STUDIES[part][3]
    path = Path(path) if path is not None else RESULTS_DIR / f"{stem}.json"
    return read_results(path, f"python -m lab experiments --part {part}", ("command", "config", "regimes", "models", "claims"),
                         f"a {STUDIES[part][4][4:]} file")


def load_rollouts(path: Path | str | None = None) -> dict:
    """The stored rollouts (default ``results/rollouts.npz``) as Motions.

    Returns {"fps", "clips": [the first ``keep_clips`` long rollouts' test clips], "long": {row: [Motion per clip]}
    (the first ``keep_s`` seconds of seed 0's long rollouts from each clip's first frame, in the
    world; frame 0 is real), "samples": {row: (S, T-1, 135) array} (seed 0's continuations of
    ``sample_clip`` from its first frame, canonical frame), "sample_clip", "real": (T, 135) that
    clip's real canonical features}.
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


def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, tuple):
        return list(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


# -------------------------------------------------------------------------------- claims
_C = ("C-aRes-GRU", "C-aRes-LSTM")
_B = ("VQ-aRes", "S")
_CB = tuple((c, b) for c in _C for b in _B)
_PSI = (("C-aRes-GRU", "C-aRes-GRU-stdKL"),)

# (key, claim, where, figure, "lower"/"higher" (A than B), pairs (A, B))
CLAIMS: tuple[tuple[str, str, str, str, str, tuple], ...] = (
    ("alpha_residual", "the α-residual lowers e_rec", "Tab. 2", "e_rec", "lower",
     (("C-aRes-LSTM", "C-LSTM"), ("VQ-aRes", "VQ"))),
    ("pser", "C-models have PSER nearer 0 than VQ-αRes and S (|PSER| over the 3 prefixes)", "Tab. 3", "abs_pser", "lower", _CB),
    ("pskld", "C-models have a lower PSKLD than VQ-αRes and S (over the 3 prefixes)", "Tab. 3", "pskld", "lower", _CB),
    ("diversity", "C-models are more diverse than VQ-αRes and S (std over the 3 prefixes)", "Tab. 4", "diversity", "higher", _CB),
    ("active_units", "Ψ(KL) keeps more latent units active than the standard KL", "Sec. 3.3, Prop. 1 (3)",
     "active_fraction", "higher", _PSI),
    ("elbo", "Ψ(KL) gives a higher ELBO (a lower −log P) than the standard KL", "Prop. 1 (1)", "neg_log_p", "lower", _PSI),
    ("plausible", "C-models' ten-minute rollouts pass every plausibility measure more often than VQ-αRes's and S's",
     "beyond the paper (its 'perpetual motion')", "plausible", "higher", _CB),
    ("beats_trivial_e_rec", "the C-model predicts the next frame better than constant velocity and the line (e_rec)",
     "beyond the paper", "e_rec", "lower", (("C-aRes-GRU", "constant-velocity"), ("C-aRes-GRU", "linear"))),
    ("beats_trivial_pser", "the C-model's motion frequency is nearer the real one than the trivial rows' (|PSER|)",
     "beyond the paper", "abs_pser", "lower", (("C-aRes-GRU", "linear"), ("C-aRes-GRU", "zero-velocity"))),
)

_KL_PAIRS = tuple((f"psi-{g}", f"kl-{g}") for g in ("seq-1", "seq-100", "seq-1000", "elem-1"))
KL_CLAIMS: tuple[tuple[str, str, str, str, str, tuple], ...] = (
    ("active_units", "Ψ(KL) keeps more latent units active than the KL", "Prop. 1 (3)", "active_fraction", "higher", _KL_PAIRS),
    ("elbo", "Ψ(KL) gives a higher ELBO (a lower −log P) than the KL", "Prop. 1 (1)", "neg_log_p", "lower", _KL_PAIRS),
    ("posterior", "Ψ(KL) keeps more information in the posterior (a larger KL) than the KL", "Sec. 3.3", "kl", "higher", _KL_PAIRS),
    ("diversity", "Ψ(KL) gives more diverse samples than the KL", "Tab. 4's reason", "diversity", "higher", _KL_PAIRS),
)
_VQ_PAIRS = tuple((r, "psi-seq-1") for r in VQ_REGIMES if r != "psi-seq-1")  # each weaker KL vs the paper's recipe
VQ_CLAIMS: tuple[tuple[str, str, str, str, str, tuple], ...] = (
    ("active_units", "a weaker KL term keeps more of VQ-αRes's latent units active than the paper's recipe",
     "A.1 (VQ as strong as the paper's)", "active_fraction", "higher", _VQ_PAIRS),
    ("posterior", "a weaker KL term keeps more information in VQ-αRes's posterior (a larger KL)", "Sec. 3.3",
     "kl", "higher", _VQ_PAIRS),
    ("diversity", "a weaker KL term makes VQ-αRes's samples more diverse", "Tab. 4", "diversity", "higher", _VQ_PAIRS),
    ("e_rec", "a weaker KL term lowers VQ-αRes's e_rec", "Tab. 2", "e_rec", "lower", _VQ_PAIRS),
)
def claims_against_study(results: dict, study: dict, regime: str, row: str = "VQ-aRes",
                         keys: tuple[str, ...] = ("pser", "pskld", "diversity")) -> list[dict]:
    """The family's claims ``keys`` with ``row`` replaced by the study's ``regime`` (trained on the
    same data, scored on the same clips), judged on the pairs that involve ``row``: the C-models
    against a VQ-αRes whose posterior did not collapse."""
    models = dict(results["models"]) | {row: study["models"][regime]}
    name = f"{_disp(row)} ({REGIME_NAMES[regime]})"
    def rename(claim: str) -> str:  # the pairs without S are judged, so "VQ-αRes and S" becomes the study's row
        both = f"{_disp(row)} and S"
        return claim.replace(both, name) if both in claim else claim.replace(_disp(row), name)

    sel = tuple((k, rename(claim), where, figure, better, tuple(p for p in pairs if row in p))
                for k, claim, where, figure, better, pairs in CLAIMS if k in keys)
    return check_claims({"models": models}, sel)


# part -> (model, {regime: settings}, claims, file stem, title): the regime studies ``run`` knows
STUDIES: dict[str, tuple[str, dict, tuple, str, str]] = {
    "kl": (KL_STUDY_MODEL, KL_REGIMES, KL_CLAIMS, "kl_study", "The KL regime study"),
    "vq": (VQ_STUDY_MODEL, VQ_REGIMES, VQ_CLAIMS, "vq_study", "The VQ collapse study"),
}


def _matrix(results: dict, name: str, figure: str) -> np.ndarray | None:
    m = (results["models"].get(name) or {}).get("values", {}).get(figure)
    if m is None:
        return None
    a = np.asarray(m, dtype=np.float64)
    return a if a.size and np.isfinite(a).all() else None


def check_claims(results: dict, claims: tuple = CLAIMS) -> list[dict]:
    """Each of ``claims`` (default ``CLAIMS``; ``KL_CLAIMS``, ``VQ_CLAIMS`` for the studies) judged from the intervals: {"key", "claim", "where", "figure",
    "verdict", "pairs": [{"a", "b", "a_mean", "b_mean", "diff": Estimate, "verdict"}]}.

    A pair's verdict comes from the 95 % interval of A - B (``lab.intervals.verdict``); the
    claim's is that verdict if every pair agrees, "mixed" if they do not, and "not tested" where
    a row was not run or has a NaN figure (diverged, or a measure that did not apply)."""
    out = []
    for key, claim, where, figure, better, pairs in claims:
        rows = []
        for a, b in pairs:
            ma, mb = _matrix(results, a, figure), _matrix(results, b, figure)
            if ma is None or mb is None or ma.shape[1] != mb.shape[1]:
                rows.append({"a": a, "b": b, "verdict": "not tested"})
                continue
            d = I.difference(ma, mb)
            rows.append({"a": a, "b": b, "a_mean": float(ma.mean()), "b_mean": float(mb.mean()), "diff": d,
                         "verdict": I.verdict(d, better)})
        vs = {r["verdict"] for r in rows}
        verdict = "not tested" if "not tested" in vs else (vs.pop() if len(vs) == 1 else "mixed")
        out.append({"key": key, "claim": claim, "where": where, "figure": figure, "better": better,
                    "verdict": verdict, "pairs": rows})
    return out


# ------------------------------------------------------------------------------ markdown
def _disp(name: str) -> str:
    return name.replace("aRes", "αRes")


def _f(v, nd=3):
    if v is None:
        return "–"
    if isinstance(v, float) and (abs(v) >= 1e6 or (0 < abs(v) < 10 ** -nd)):
        return f"{v:.2e}"
    return f"{v:.{nd}f}"


def _ci(e: dict | None, nd: int = 3, scale: float = 1.0) -> str:
    """'mean [lo, hi]' of an estimate."""
    if e is None:
        return "–"
    if e["lo"] == e["hi"] == e["mean"]:
        return _f(e["mean"] * scale, nd)
    return f"{_f(e['mean'] * scale, nd)} [{_f(e['lo'] * scale, nd)}, {_f(e['hi'] * scale, nd)}]"


def _paper_key(name: str) -> str | None:
    """Our model name -> the paper's ACCAD-trained row (ACCAD is the smaller training set), or None."""
    spec = MODELS.get(name)
    return spec.paper_row if spec else None


def to_markdown(results: dict) -> str:
    """Tables 2-4 and the long rollouts, means with 95 % intervals beside the paper's numbers,
    and the claims with their verdicts."""
    cfg = results["config"]
    models = results["models"]
    data = results["data"]
    v = results["versions"]
    tst = data["test"]
    cats = {c: tst["categories"].count(c) for c in dict.fromkeys(tst["categories"])}
    L = [f"# Experiments ({cfg['name']})", "",
         f"Command: `{results['command']}`  ",
         f"Training seeds {', '.join(map(str, cfg['seeds']))} for every learned model; evaluation seed {cfg['eval_seed']}. "
         f"Versions: python {v['python']}, torch {v['torch']}, numpy {v['numpy']}, lab {v['lab']} "
         f"(commit {str(v['git_commit'])[:10]}).  ",
         f"Data: the CMU corpus's training subjects ({data['train']['clips']} clips, {data['train']['minutes']:g} min, "
         f"+ mirrored); test: {len(tst['clips'])} clips of the held-out test subjects {sorted(set(tst['subjects']))}, "
         f"the first {tst['frames']} frames ({cfg['clip_s']:g} s) of each, at most {cfg['clips_per_category']} per activity ("
         + ", ".join(f"{c} {k}" for c, k in cats.items()) + f"), {cfg['fps']:g} fps.  ",
         f"Training: {cfg['steps']} Adam steps, batch {cfg['batch_size']} × {cfg['seq_len']} frames, lr {cfg['lr']:g} "
         f"(cosine to 1/10), λ_ts = 5, λ_KL = 1, λ_vp = {cfg['lambda_vp']:g}, {cfg['threads']} torch thread(s) per model, "
         f"{cfg['workers']} at a time. Total time {results['timings_s']['total']:.0f} s.", "",
         "Every figure: mean over seeds and test clips, and in brackets its 95 % bootstrap interval (seeds and clips "
         "resampled, `lab.intervals`). The trivial rows are deterministic and untrained: their intervals are over "
         "clips only. Paper: AMASS, models trained on ACCAD, tested on HumanEva; the scales differ by orders of "
         "magnitude in data and compute: compare the *orderings*, not the values.", ""]
    S = lambda n, k: models[n]["summary"].get(k)  # noqa: E731

    L += ["## Table 2: representation power (teacher-forced, test clips)", "",
          f"e_rec = mean|T̂−T| + mean|Θ̂−Θ|, e_trec the same on frame differences (raw units, per element). −log P = the "
          f"training loss without L_vp, with each model's own KL term (Ψ(KL) or KL; S: KL to its learned prior, *), "
          f"nats per {cfg['seq_len']}-frame window, L1 in step units; a deterministic row's is its reconstruction "
          "term alone (†). KL = the plain KL of the posterior, nats per window. AU = fraction of active latent units "
          "(posterior-mean variance > 0.01), one figure per seed.", "",
          "| model | e_rec | e_trec | −log P | KL | AU | paper e_rec | paper e_trec | paper −log P |",
          "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    p2 = PAPER["table2"]["H"]
    for n, r in models.items():
        pk = _paper_key(n)
        pv = p2.get(pk) if pk else None
        mark = "*" if n == "S" else ("†" if r["class"] == "Extrapolator" or n == "Q" else "")
        L.append(f"| {_disp(n)} | {_ci(S(n, 'e_rec'))} | {_ci(S(n, 'e_trec'))} | {_ci(S(n, 'neg_log_p'), 0)}{mark} | "
                 f"{_ci(S(n, 'kl'), 1) if S(n, 'active_fraction') else '–'} | {_ci(S(n, 'active_fraction'), 2)} | "
                 + (" | ".join(_f(x) + ("*" if i == 2 and x is not None and n == "S" else "") for i, x in enumerate(pv))
                    if pv else "– | – | –") + " |")

    L += ["", "## Table 3: motion frequency, PSER and PSKLD (×10⁻³) from the 1-frame, 10 % and 50 % prefixes", "",
          "PSER = spectral entropy ratio − 1 (0 best), PSKLD = KL(generated ‖ real) per feature (the reverse direction "
          "is in the JSON), spectra of the 135-D features, DC included (MotionGAN's `compute_ent_metrics`).", "",
          "| model | PSER 1-frame | PSER 10 % | PSER 50 % | PSKLD 1-frame | PSKLD 10 % | PSKLD 50 % | paper PSER / PSKLD (1-frame, 10 %, 50 %) |",
          "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    p3 = PAPER["table3"]["H"]
    for n in models:
        pv = p3.get(_paper_key(n) or "")
        paper = "; ".join(f"{x['pser']:.2f} / {x['pskld_1e3']:.2f}" for x in pv) if pv else "–"
        L.append(f"| {_disp(n)} | " + " | ".join([_ci(S(n, f'pser@{p}'), 2) for p in PREFIXES]
                                                 + [_ci(S(n, f'pskld@{p}'), 0, 1e3) for p in PREFIXES]) + f" | {paper} |")

    L += ["", f"## Table 4: diversity (std of {cfg['n_samples']} samples from the same prefix) and APD (joint positions, m)", "",
          "| model | std 1-frame | std 10 % | std 50 % | APD 1-frame | APD 10 % | APD 50 % | paper std (1-frame, 10 %, 50 %) |",
          "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    p4 = PAPER["table4"]["H"]
    for n in models:
        pv = p4.get(_paper_key(n) or "")
        L.append(f"| {_disp(n)} | " + " | ".join([_ci(S(n, f'diversity@{p}')) for p in PREFIXES]
                                                 + [_ci(S(n, f'apd_m@{p}')) for p in PREFIXES])
                 + f" | {', '.join(f'{x:g}' for x in pv) if pv else '–'} |")

    L += ["", f"## Beyond the paper: {cfg['long_s']:g}-second rollouts from the first frame of {len(tst['long_clips'])} test clips", "",
          "`lab.eval.plausibility.assess` on each rollout in the world (the models' raw output, no gravity): plausible = "
          "every calibrated measure that applies passes. Then the fraction of rollouts passing four of the measures, "
          "and the measures failed most often (rollouts of every seed).", "",
          "| model | plausible | ground contact | skating | jitter | nearest pose | failed most often | train (s) | eval (s) | long (s) |",
          "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for n, r in models.items():
        counts: dict[str, int] = {}
        for seed_failed in r["failed_long"]:
            for f in seed_failed:
                for name in f:
                    counts[name] = counts.get(name, 0) + 1
        top = ", ".join(f"{k} ({c})" for k, c in sorted(counts.items(), key=lambda kv: (-kv[1], kv[0]))[:3]) or "none"
        tm = results["timings_s"][n]
        L.append(f"| {_disp(n)} | {_ci(S(n, 'plausible'), 2)} | "
                 + " | ".join(_ci(S(n, f"pass:{k}"), 2) for k in ("ground_contact", "skating", "jitter", "nearest_pose"))
                 + f" | {top} | {tm['train']:.0f} | {tm['eval']:.0f} | {tm['long']:.0f} |")

    L += ["", "## The paper's claims, judged from the intervals", ""] + _claims_markdown(results["claims"])
    return "\n".join(L)


def _claims_markdown(claims: list[dict]) -> list[str]:
    L = ["A pair is *reproduced* when the 95 % interval of the difference lies on the claimed side of 0, "
         "*contradicted* when it lies on the other side, *undecided* when it contains 0; a claim is *mixed* when its "
         "pairs disagree.", ""]
    for c in claims:
        ev = "; ".join(f"{_disp(p['a'])} − {_disp(p['b'])} = {_ci(p['diff'], 3)} ({p['verdict']})" if "diff" in p
                       else f"{_disp(p['a'])} vs {_disp(p['b'])}: not tested" for p in c["pairs"])
        L.append(f"- {c['claim']} ({c['where']}; {c['figure']}, {c['better']} is the claim): **{c['verdict']}**. {ev}.")
    return L + [""]


def kl_table(results: dict) -> str:
    """The KL study's Markdown table: one row per regime, means with 95 % intervals."""
    L = [
         "| regime | KL (nats / window) | Ψ′ | active units | −log P | e_rec | diversity | abs(PSER) |",
         "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r, row in results["models"].items():
        S = row["summary"]
        grad = S["psi_grad_sequence" if results["regimes"][r]["reduction"] == "sum" else "psi_grad_element"]
        L.append(f"| {row['description']} | {_ci(S['kl'], 1)} | {_ci(grad, 3)} | {_ci(S.get('active_fraction'), 2)} | "
                 f"{_ci(S['neg_log_p'], 0 if results['regimes'][r]['reduction'] == 'sum' else 3)} | {_ci(S['e_rec'])} | "
                 f"{_ci(S['diversity'], 4)} | {_ci(S['abs_pser'], 2)} |")
    return "\n".join(L)


def study_markdown(results: dict) -> str:
    """A regime study (the KL study, or the VQ study) as Markdown: one row per regime, means
    with 95 % intervals, and the study's claims judged regime by regime."""
    cfg = results["config"]
    part = results.get("study", "kl")
    title = STUDIES[part][4]
    L = [f"# {title} ({cfg['name']})", "",
         f"Command: `{results['command']}`  ",
         f"Model: {_disp(results['model'])} at the widths of the family, {cfg['steps']} Adam steps, λ_vp = {cfg['lambda_vp']:g}, "
         f"training seeds {', '.join(map(str, cfg['seeds']))}; the test clips of `experiments{'' if cfg['name'] == 'full' else '_' + cfg['name']}.md`. "
         f"Total time {results['timings_s']['total']:.0f} s.", "",
         "Ψ′ = the factor Ψ puts on the KL's gradient, at the KL Ψ is applied to (per window and stream for Eq. 7, "
         "per element for the later code's variant): 1 means Ψ(KL) and the KL train alike. KL = the plain KL, nats per "
         f"{cfg['seq_len']}-frame window. −log P with the row's own KL term (per window for Eq. 7, per element for the "
         "per-element rows: compare within a regime). Diversity: std of the samples, over the 3 prefixes.", "",
         ] + kl_table(results).split("\n")
    heading = "The claims about Ψ, regime by regime" if part == "kl" else \
        "The claims about a weaker KL term, each against the paper's recipe (Ψ per window, λ_KL = 1)"
    L += ["", f"## {heading}", ""] + _claims_markdown(results["claims"])
    return "\n".join(L)


def show_study(study: dict) -> None:
    """Notebook 07's view of a stored regime study: the command, commit and time that made it,
    its table, its plot (``plot_kl_study``) and each claim's verdict pair by pair."""

    print(f"{study['command']} | commit {str(study['versions']['git_commit'])[:10]} | {study['timings_s']['total'] / 60:.0f} min")
    display(Markdown(kl_table(study)))
    plot_kl_study(study)
    plt.show()
    for c in study["claims"]:
        print(f"- [{c['verdict']}] {c['claim']}:", "; ".join(f"{p['a']} vs {p['b']} {p['verdict']}" for p in c["pairs"]))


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


# -------------------------------------------------------------------------------- plots
def mean_spectrum(x, fps: float = 30.0, reference=None) -> tuple[np.ndarray, np.ndarray]:
    """(frequencies in Hz, mean over features of the normalised power spectrum) for the
    non-negative frequencies of a (T, D) clip, as ``lab.eval.metrics.power_spectrum`` computes it
    (DC included). Features inactive in ``reference`` (default: ``x``) are left out."""
    x = M.as_float64(x)
    mask = M.active_features(x if reference is None else reference)
    p = M.power_spectrum(x[:, mask]).mean(axis=1)
    f = np.fft.fftfreq(len(x), d=1.0 / fps)
    keep = f >= 0
    return f[keep], p[keep]


def plot_spectra(clips: dict, fps: float = 30.0, reference=None, ax=None, styles: dict | None = None):
    """Mean normalised power spectrum of each (T, D) clip in ``clips`` ({label: array}), log scale."""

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


def plot_comparison(results: dict, metric: str, ax=None, log: bool = False, rows: list[str] | None = None):
    """Ours (solid, with the 95 % interval as an error bar) next to the paper's ACCAD/HumanEva
    numbers (hatched) for every row (default: all, trivial rows included).

    metric: "e_rec" (Table 2), "pser" (Table 3, 3 prefixes) or "diversity" (Table 4, 3 prefixes).
    """

    if metric not in ("e_rec", "pser", "diversity"):
        raise ValueError(f"metric must be 'e_rec', 'pser' or 'diversity', got {metric!r}")
    names = rows or list(results["models"])
    ax = ax or plt.subplots(figsize=(10, 3.4))[1]
    groups = ["teacher-forced"] if metric == "e_rec" else list(PREFIXES)
    keys = ["e_rec"] if metric == "e_rec" else [f"{metric}@{p}" for p in PREFIXES]
    w = 0.8 / (2 * len(groups))
    for i, n in enumerate(names):
        summ = results["models"][n]["summary"]
        paper = _paper_values(metric, n)
        for k, (g, key) in enumerate(zip(groups, keys)):
            e = summ.get(key)
            x0 = i - 0.4 + w * (2 * k + 0.5)
            if e is not None:
                ax.bar(x0, e["mean"], w, color=f"C{k}", label=f"ours {g}" if i == 0 else None,
                       yerr=[[e["mean"] - e["lo"]], [e["hi"] - e["mean"]]], error_kw={"lw": 0.8, "capsize": 2})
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


def plot_plausibility(results: dict, ax=None, measures: tuple[str, ...] | None = None):
    """Heat map of the long rollouts: for every row (y) the fraction of its rollouts (all seeds)
    that pass each plausibility measure (x), and "plausible" (all of them) first."""

    names = list(results["models"])
    found = [k[5:] for k in results["models"][names[0]]["summary"] if k.startswith("pass:")]
    cols = ["plausible"] + list(measures or found)
    grid = np.full((len(names), len(cols)), np.nan)
    for i, n in enumerate(names):
        summ = results["models"][n]["summary"]
        for j, c in enumerate(cols):
            e = summ.get("plausible" if c == "plausible" else f"pass:{c}")
            if e is not None:
                grid[i, j] = e["mean"]
    ax = ax or plt.subplots(figsize=(1.0 + 0.62 * len(cols), 0.9 + 0.33 * len(names)))[1]
    im = ax.imshow(grid, cmap="RdYlGn", vmin=0, vmax=1, aspect="auto")
    for i in range(len(names)):
        for j in range(len(cols)):
            if np.isfinite(grid[i, j]):
                ax.text(j, i, f"{grid[i, j]:.2f}", ha="center", va="center", fontsize=7)
    ax.set_xticks(range(len(cols)), cols, rotation=40, ha="right", fontsize=8)
    ax.set_yticks(range(len(names)), [_disp(n) for n in names], fontsize=8)
    ax.set_title(f"fraction of {results['config']['long_s']:g}-s rollouts passing (blank: does not apply)", fontsize=9)
    ax.figure.colorbar(im, ax=ax, fraction=0.03)
    return ax


def plot_claims(claims: list[dict], ax=None):
    """Every pair of every claim: the difference A - B with its 95 % interval over A + B (the
    figures are all >= 0, so the mean lies in [-1, 1]), signed so that the claim holds to the
    right of 0 (green: reproduced, red: contradicted, grey: undecided)."""

    rows = [(c, p) for c in claims for p in c["pairs"] if "diff" in p]
    ax = ax or plt.subplots(figsize=(8, 0.5 + 0.28 * len(rows)))[1]
    colour = {"reproduced": "tab:green", "contradicted": "tab:red", "undecided": "tab:grey"}
    labels = []
    for i, (c, p) in enumerate(rows):
        d = p["diff"]
        sign = -1.0 if c["better"] == "lower" else 1.0
        lo, hi = sorted((sign * d["lo"], sign * d["hi"]))
        scale = max(abs(p["a_mean"]) + abs(p["b_mean"]), 1e-12)  # every figure is >= 0: the mean lies in [-1, 1]
        ax.plot([lo / scale, hi / scale], [i, i], color=colour[p["verdict"]], lw=3)
        ax.plot([sign * d["mean"] / scale], [i], "o", color=colour[p["verdict"]], ms=4)
        labels.append(f"{c['key']}: {_disp(p['a'])} vs {_disp(p['b'])}")
    ax.axvline(0, color="k", lw=0.8)
    ax.set_yticks(range(len(rows)), labels, fontsize=7)
    ax.invert_yaxis()
    ax.set_xlabel("(A − B) / (A + B), signed in the claim's favour: mean and 95 % interval")
    return ax


def plot_kl_study(kl_results: dict, axes=None):
    """A regime study (the KL study, or the VQ study): Ψ's gradient factor at the KL each regime ends with (left), and
    each regime's fraction of active latent units (right), means and 95 % intervals."""

    if axes is None:
        _, axes = plt.subplots(1, 2, figsize=(11, 3.6))
    regimes = kl_results["regimes"]
    for r, row in kl_results["models"].items():
        S = row["summary"]
        grad = S["psi_grad_sequence" if regimes[r]["reduction"] == "sum" else "psi_grad_element"]
        kl = S["kl"]
        marker = "o" if r.startswith("psi") else "s"
        colour = {0.01: "C5", 0.1: "C4", 1.0: "C0", 100.0: "C1", 1000.0: "C3"}.get(regimes[r]["lambda_kl"], "C7") \
            if "-seq-" in r else "C2"
        axes[0].errorbar(kl["mean"], grad["mean"], xerr=[[kl["mean"] - kl["lo"]], [kl["hi"] - kl["mean"]]],
                         yerr=[[grad["mean"] - grad["lo"]], [grad["hi"] - grad["mean"]]], fmt=marker, color=colour,
                         mfc="none" if r.startswith("kl") else colour, label=row["description"])
        au = S.get("active_fraction")
        if au is not None:
            i = list(kl_results["models"]).index(r)
            axes[1].bar(i, au["mean"], color=colour, alpha=1.0 if r.startswith("psi") else 0.45,
                        yerr=[[au["mean"] - au["lo"]], [au["hi"] - au["mean"]]], capsize=2)
    axes[0].set_xscale("log")
    axes[0].axhline(1, color="k", lw=0.8, ls="--")
    axes[0].set_xlabel("KL per window (nats), the trained model on the test clips")
    axes[0].set_ylabel("Ψ′ at the KL Ψ is applied to")
    axes[0].legend(fontsize=6)
    names = list(kl_results["models"])
    axes[1].set_xticks(range(len(names)), names, rotation=40, ha="right", fontsize=7)
    axes[1].set_ylabel("fraction of active latent units")
    axes[0].figure.tight_layout()
    return axes


# -------------------------------------------------------------------------------- CLI
def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--quick", action="store_true", help="small CI configuration (about a minute)")
    p.add_argument("--out", default=str(RESULTS_DIR), help="output folder (default: results/)")
    p.add_argument("--models", nargs="+", default=None, choices=list(MODEL_NAMES), help="subset of the learned models")
    p.add_argument("--seeds", nargs="+", type=int, default=None, help="training seeds (default: 0 1 2; --quick: 0 1)")
    p.add_argument("--steps", type=COUNT, default=None, help="override the training steps")
    p.add_argument("--long-s", type=POSITIVE, default=None, help="override the long-rollout length (seconds)")
    p.add_argument("--workers", type=COUNT, default=None, help="models trained at once, one process each (default 2; --quick 1)")
    p.add_argument("--part", nargs="+", default=list(PARTS), choices=list(PARTS),
                   help="what to run: the model family (Tables 2-4, long rollouts), the KL regime study, the VQ collapse study "
                        "(default: all three)")
    p.add_argument("--no-progress", action="store_true")


def run_from_args(args: argparse.Namespace, argv: list[str] | None = None) -> int:
    kw = {}
    for key in ("models", "seeds"):
        if getattr(args, key):
            kw[key] = tuple(getattr(args, key))
    for key in ("steps", "long_s", "workers"):
        if getattr(args, key) is not None:
            kw[key] = getattr(args, key)
    try:
        cfg = ExperimentConfig.quick(**kw) if args.quick else ExperimentConfig.full(**kw)
    except ValueError as e:
        print(f"python -m lab experiments: error: {e}", file=sys.stderr)
        return 2
    cmd = "python -m lab experiments" + ("" if argv is None else " " + " ".join(argv))

    try:  # the results are written after minutes of training: find an unwritable --out now
        check_writable(Path(args.out) / "experiments.json", what="--out folder")
    except OSError as e:
        print(f"python -m lab experiments: error: {e}", file=sys.stderr)
        return 2
    res = run(cfg, args.out, progress=not args.no_progress, command=cmd.strip(), parts=tuple(args.part))
    suffix = "" if cfg.name == "full" else "_" + cfg.name
    for part, stem in (("family", "experiments"), *((k, v[3]) for k, v in STUDIES.items())):
        if part in res:
            for c in res[part]["claims"]:
                print(f"[{c['verdict']}] {c['claim']}")
            print(f"wrote {args.out}/{stem}{suffix}.{{json,md}} in {res[part]['timings_s']['total']:.0f} s")
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m lab experiments", description=__doc__.split("\n")[0])
    add_arguments(p)
    argv = sys.argv[1:] if argv is None else argv
    return run_from_args(p.parse_args(argv), argv)


if __name__ == "__main__":
    sys.exit(main())
