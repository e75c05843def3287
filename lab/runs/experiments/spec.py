"""What the experiments train: the model family (``MODELS``), the trivial rows, the KL regimes of
the studies, and ``ExperimentConfig`` (the run's sizes, its ``TrainConfig`` and one model config
per family), from which ``build_model`` builds each row."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

from ...models import TwoStreamVRNN, VRNNConfig
from ...models.baselines import STCN, QuaterNetConfig, QuaterNetRNN, STCNConfig
from ...models.extrapolate import EXTRAPOLATORS
from ...train import TrainConfig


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


def display_name(name: str) -> str:
    """A row's name as the tables and plots print it: "aRes" (typeable) as "αRes"."""
    return name.replace("aRes", "αRes")


def paper_row(name: str) -> str | None:
    """Our model name -> the paper's ACCAD-trained row (ACCAD is the smaller training set), or None."""
    spec = MODELS.get(name)
    return spec.paper_row if spec else None


# The KL regime study: the paper's model trained with Ψ(KL) and with the plain KL where Ψ can make
# a difference. Ψ'(s) = s / sqrt(1 + s²) is within 1 % of 1 once s > 7, so Eq. 7's Ψ of a window's
# KL (hundreds of nats at λ_KL = 1) trains like the KL itself; a large λ_KL squeezes the KL towards
# the few nats where Ψ' falls, and the per-element variant (the first author's later code) applies
# Ψ to the KL of one element, a small fraction of a nat, where Ψ' ≈ s.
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
# The VQ study: VQ-αRes's posterior collapses under the paper's recipe (its "posterior" sees only
# the past, and with the α-residual the decoder does well without it), so the KL term is weakened
# three ways: a smaller λ_KL in Eq. 7, and the later code's per-element Ψ.
VQ_STUDY_MODEL = "VQ-aRes"
VQ_REGIMES = {r: REGIMES[r] for r in ("psi-seq-1", "psi-seq-0.1", "psi-seq-0.01", "psi-elem-1")}
PARTS = ("family", "kl", "vq")

# The stored run's training and widths: CPU-sized (the paper's scale is ``PAPER_SCALE``). Every
# learned row trains with FAMILY_TRAIN but for its KL term and L_vp (its ``ModelSpec``) and its
# seed; -log P is scored without L_vp.
FAMILY_TRAIN = TrainConfig(steps=2400, batch_size=16, seq_len=32, lr=2e-3, lr_final=2e-4, lambda_vp=1e-4, fps=30.0)
C_MODEL = VRNNConfig(trans_embed=16, pose_embed=64, trans_hidden=32, pose_hidden=128, trans_latent=8, pose_latent=16)
Q_MODEL = QuaterNetConfig(hidden=128, noise=32)
S_MODEL = STCNConfig(channels=64, latent=8, latent_hidden=128, dec_hidden=256)


@dataclass
class ExperimentConfig:
    """What ``run`` trains and evaluates. ``full()`` is the stored run, ``quick()`` the CI one.

    train: every learned row's ``TrainConfig`` (``build_model`` sets its seed and KL term, and
    L_vp off where the spec says); c_model, q_model, s_model: the widths of family C, of Q and
    VQ, of S (``build_model`` sets each row's cell, α-residual and sampling layer)."""

    name: str = "full"
    models: tuple[str, ...] = tuple(MODEL_NAMES)
    baselines: tuple[str, ...] = tuple(BASELINE_NAMES)
    seeds: tuple[int, ...] = (0, 1, 2)  # training seeds of every learned model
    eval_seed: int = 1
    n_samples: int = 3  # samples per initial condition (the paper: 3)
    n_draws: int = 3  # posterior noise draws averaged in Table 2
    clip_s: float = 4.0  # test clips at least this long, cropped to it
    clips_per_category: int = 8  # at most this many test clips per activity (walking is 2/3 of the test subjects')
    long_s: float = 600.0  # length of the beyond-paper rollouts (seconds)
    long_clips: int = 8  # rollouts from the first frame of this many test clips
    keep_s: float = 4.0  # seconds of each long rollout stored for the notebooks ...
    keep_clips: int = 4  # ... from the first this many long-rollout clips (keeps rollouts.npz small)
    threads: int = 1  # torch threads per model: on a shared 2-core machine 1 is many times faster than 2
    workers: int = 2  # models trained at once, one process each
    train: TrainConfig = field(default_factory=lambda: replace(FAMILY_TRAIN))
    c_model: VRNNConfig = field(default_factory=lambda: replace(C_MODEL))
    q_model: QuaterNetConfig = field(default_factory=lambda: replace(Q_MODEL))
    s_model: STCNConfig = field(default_factory=lambda: replace(S_MODEL))

    @classmethod
    def full(cls, **kw) -> "ExperimentConfig":
        return cls(**kw)

    @classmethod
    def quick(cls, **kw) -> "ExperimentConfig":
        base = dict(name="quick", seeds=(0, 1), n_draws=1, clip_s=3.0, clips_per_category=1, long_s=20.0,
                    long_clips=3, keep_s=2.0, keep_clips=3, workers=1,
                    train=replace(FAMILY_TRAIN, steps=30, batch_size=8, seq_len=24),
                    c_model=replace(C_MODEL, trans_embed=8, pose_embed=16, trans_hidden=8, pose_hidden=32,
                                    trans_latent=4, pose_latent=8),
                    q_model=replace(Q_MODEL, hidden=32, noise=8),
                    s_model=replace(S_MODEL, channels=16, latent=4, latent_hidden=32, dec_hidden=64))
        base.update(kw)
        return cls(**base)

    @property
    def fps(self) -> float:
        """The frame rate of every clip, trained on and evaluated (``train.fps``)."""
        return self.train.fps

    def __post_init__(self):
        for field_name, known in (("models", MODEL_NAMES), ("baselines", BASELINE_NAMES)):
            unknown = [m for m in getattr(self, field_name) if m not in known]
            if unknown:
                raise ValueError(f"ExperimentConfig.{field_name}: unknown {unknown}; choose from {list(known)}")
        if not self.seeds or len(set(self.seeds)) != len(self.seeds):
            raise ValueError(f"ExperimentConfig.seeds must be distinct and at least one, got {self.seeds}")
        if self.clip_s * self.fps < 2 * self.train.seq_len:
            raise ValueError(f"ExperimentConfig: clip_s = {self.clip_s} s holds fewer than two "
                             f"{self.train.seq_len}-frame windows")


# The training fields the results files written before ExperimentConfig held a TrainConfig kept
# at the top level of their "config" (with the widths as c_embed, c_hidden, ...).
_FLAT_TRAIN_FIELDS = ("steps", "batch_size", "seq_len", "lr", "lambda_vp", "fps")


def stored_config(results: dict) -> dict:
    """A results file's "config" as ``dataclasses.asdict(ExperimentConfig)`` writes it today:
    the files written before the config held a ``TrainConfig`` keep the training fields at the
    top level, and get a "train" holding them (the stored file is not changed)."""
    cfg = results["config"]
    if "train" in cfg:
        return cfg
    return cfg | {"train": {k: cfg[k] for k in _FLAT_TRAIN_FIELDS}}


def build_model(name: str | ModelSpec, cfg: ExperimentConfig, seed: int = 0):
    """(model, TrainConfig) for one of ``MODELS`` (or a ``ModelSpec`` of one's own, as the
    ablations build theirs) at the widths of ``cfg``, trained from ``seed``."""
    spec = name if isinstance(name, ModelSpec) else MODELS.get(name)
    if spec is None:
        raise ValueError(f"unknown model {name!r}; choose from {list(MODELS)}")
    if spec.family == "C":
        model = TwoStreamVRNN(replace(cfg.c_model, rnn=spec.rnn, alpha=spec.alpha))
    elif spec.family == "Q":
        model = QuaterNetRNN(replace(cfg.q_model, stochastic=spec.stochastic, alpha=spec.alpha))
    else:
        model = STCN(cfg.s_model)
    tc = replace(cfg.train, seed=seed, lambda_kl=spec.lambda_kl, lambda_vp=cfg.train.lambda_vp if spec.vpose else 0.0,
                 kl_mode=spec.kl_mode, reduction=spec.reduction)
    return model, tc
