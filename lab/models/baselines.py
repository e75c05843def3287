"""The paper's baselines (Sec. 4.2, Appendix A.1): QuaterNet-style Q / VQ and STCN-style S.

Both implement ``SequenceModel`` (``lab.models.common``), so ``lab.train.train``,
``lab.generate.rollout`` and ``lab.losses.total_loss`` treat them like the C-model. Like the
C-model they work on the velocity representation of the pelvis (dx, dy, z | 22 x 6D,
``common.velocity_repr``), and their alpha-residual acts on the normalised representation.

QuaterNet (Pavllo et al. 2018/2019), modified as in A.1, Fig. A.1 (``QuaterNetRNN``)::

    n_i   = normalise(r_i)                               r_i: 135-D representation of frame i
    h_i   = GRU_2(GRU_1(n_i, h1_{i-1}), h2_{i-1})        2 stacked GRUs (paper: hidden 1000)
    Q :   f_i = Linear(h_i)                              deterministic; trained with L_rec only
    VQ:   (mu_i, logvar_i) = Linear(h_i), Linear(h_i)    posterior q(z_{i+1} | X_{1:i}), dim 32
          z_i = mu_i + exp(logvar_i / 2) eps             sampled, eps ~ N(0, I)
          f_i = Linear(Swish(Linear(z_i)))               fc 32 -> H, fc H -> 135 (A.1)
    n_{i+1} = alpha n_i + (1 - alpha) f_i                alpha-residual (alpha = 0: none)

One stream for translation and pose together (the C-model's two cross-conditioned streams are
what the comparison is about). VQ is trained with the C-model's loss (its KL to N(0, I), with
the Charbonnier penalty), Q with L_rec only.

STCN (Aksan & Hilliges 2019), modified as in A.1, Fig. A.2 (``STCN``)::

    d^0_t = Swish(Linear(n_t))                                          (channels C)
    d^l_t = d^{l-1}_t + Swish(W^l_0 d^{l-1}_{t - 2^(l-1)} + W^l_1 d^{l-1}_t + b^l)   l = 1..L
            causal dilated convolutions, kernel 2, dilations 1, 2, ..., 2^(L-1); L = 7 gives a
            receptive field of 1 + (2^L - 1) = 128 frames (the paper's "j = 6": j = 0..6)
    latent network on the last K = 3 hidden variables, top-down (k = K .. 1, layer l_k):
        q(z^k_t) = N(mu, sigma^2) = MLP_q^k([d^{l_k}_t, z^{k+1}_t])     inference posterior
        p(z^k_t) = N(mu', sigma'^2) = MLP_p^k([d^{l_k}_t, z^{k+1}_t])   data-adaptive prior
        (prior and posterior take the *same* hidden sequence, as A.1 says, unlike STCN)
    f_t = MLP_dec([z^1_t, ..., z^K_t]);  n_{t+1} = alpha n_t + (1 - alpha) f_t

Loss: L_rec (Eq. 3) plus STCN's own KL term KL(q || p) summed over time, layers and dimensions
(no Charbonnier: "we retain its original KL-divergence term"). The generic loss computes KL to
N(0, I), so ``STCN.forward`` reports the posterior in the prior's coordinates: with
u = (z - mu') / sigma' the prior becomes N(0, I) and the posterior N((mu - mu') / sigma',
sigma^2 / sigma'^2), and KL is invariant under this change of variables, so
KL(q || p) = KL(N((mu-mu')/sigma', sigma^2/sigma'^2) || N(0, I)) exactly. Train it with
``kl_mode="standard"``.

Generation draws z from the learned prior (``sample_from="prior"``, as STCN does) one frame at a
time; ``step`` keeps, for every layer, the last 2^(l-1) inputs it needs (fast-WaveNet queues), so
a step costs one column of the network instead of a pass over the previous 128 frames, with the
same result as recomputing the window (the pad is zeros in hidden units, as in ``forward``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from ..motion import FEATURE_DIM, TRANS_DIM
from ..motion.features import FeatureConfig
from .common import (
    ModelOutput,
    SequenceModel,
    alpha_residual,
    mlp,
    normalize_6d,
    register_model,
    relative_posterior,
    velocity_repr,
)

__all__ = ["QuaterNetConfig", "QuaterNetRNN", "STCNConfig", "STCN"]


# Options the baselines once had, each with the one value they now run as (a checkpoint that
# recorded it loads; any other value is refused: lab.models.validate.config_from_dict).
REMOVED_OPTIONS = {"trans_input": "velocity", "project_6d": True}


def _check_alpha(name: str, alpha: float) -> None:
    if not 0.0 <= alpha < 1.0:
        raise ValueError(f"{name}.alpha must be in [0, 1), got {alpha}")


class _ReprMixin:
    """The velocity representation and the 6D clean-up, shared by both baselines."""

    def representation(self, x: Tensor) -> Tensor:
        return velocity_repr(x)

    def _frame_repr(self, x_prev: Tensor, prev_xy: Tensor | None) -> Tensor:
        """One frame (B, 135) -> its representation, given the previous frame's pelvis x, y."""
        d = torch.zeros_like(x_prev[:, :2]) if prev_xy is None else x_prev[:, :2] - prev_xy
        return torch.cat([d, x_prev[:, 2:]], -1)

    def from_representation(self, r_next: Tensor, x_prev: Tensor) -> Tensor:
        return torch.cat([x_prev[..., :2] + r_next[..., :2], r_next[..., 2:]], dim=-1)

    def _clean(self, x_next: Tensor) -> Tensor:
        """Orthonormalise the fed-back 6D (as the C-model's step does)."""
        B = x_next.shape[0]
        pose = normalize_6d(x_next[:, TRANS_DIM:].reshape(B, -1, 6)).reshape(B, -1)
        return torch.cat([x_next[:, :TRANS_DIM], pose], -1)

    def _check_input(self, x: Tensor) -> None:
        if x.dim() != 3 or x.shape[-1] != FEATURE_DIM or x.shape[1] < 2:
            raise ValueError(f"{type(self).__name__}.forward expects (B, T>=2, 135) features, got {tuple(x.shape)}")


# ================================================================================== QuaterNet
@dataclass
class QuaterNetConfig(FeatureConfig):
    """Q / VQ. ``stochastic=False`` is Q, ``True`` is VQ. Paper scale: hidden 1000, noise 32."""

    hidden: int = 256
    layers: int = 2  # "remain the two-layer GRU cells"
    stochastic: bool = True
    noise: int = 32  # VQ noise dimension (A.1)
    alpha: float = 0.9  # alpha-residual; 0 = none

    removed: ClassVar[dict] = REMOVED_OPTIONS

    def __post_init__(self):
        _check_alpha("QuaterNetConfig", self.alpha)
        if self.layers < 1 or self.hidden < 1 or (self.stochastic and self.noise < 1):
            raise ValueError(f"QuaterNetConfig: layers, hidden (and noise for VQ) must be >= 1, got {self}")

    @classmethod
    def paper_scale(cls, **kw) -> "QuaterNetConfig":
        return cls(**{"hidden": 1000, "noise": 32, **kw})


@register_model
class QuaterNetRNN(_ReprMixin, SequenceModel):
    """The paper's Q (deterministic) and VQ (with a sampling layer) baselines; see module docstring."""

    config_class = QuaterNetConfig

    def __init__(self, config: QuaterNetConfig | None = None):
        config = config or QuaterNetConfig()
        super().__init__(config)
        c = config
        self.noise_dim = c.noise if c.stochastic else 0
        self.rnn = nn.GRU(FEATURE_DIM, c.hidden, num_layers=c.layers, batch_first=True)
        if c.stochastic:
            self.mu = nn.Linear(c.hidden, c.noise)
            self.logvar = nn.Linear(c.hidden, c.noise)
            self.dec = mlp([c.noise, c.hidden, FEATURE_DIM])
        else:
            self.dec = nn.Linear(c.hidden, FEATURE_DIM)

    def _head(self, h: Tensor, eps: Tensor | None):
        """GRU output (..., H) -> network output f (..., 135), posterior or None."""
        if not self.config.stochastic:
            return self.dec(h), None
        mu, lv = self.mu(h), self.logvar(h)
        if eps is None:
            eps = torch.randn_like(mu)
        return self.dec(mu + torch.exp(0.5 * lv) * eps), (mu, lv)

    def forward(self, x: Tensor, eps: Tensor | None = None) -> ModelOutput:
        """x (B, T, 135) -> pred (B, T-1, 135) of x[:, 1:]; VQ: one posterior (B, T-1, noise).

        eps: (B, T-1, noise) for VQ (drawn if None); ignored by Q.
        """
        self._check_input(x)
        n = self.normalize(self.representation(x))[:, :-1]
        h, _ = self.rnn(n)
        f, post = self._head(h, eps)
        pred = self.from_representation(self.denormalize(alpha_residual(n, f, self.config.alpha)), x[:, :-1])
        return ModelOutput(pred, [post] if post is not None else [])

    def init_state(self, batch: int, device=None):
        device = device if device is not None else self.feat_mean.device
        h = torch.zeros(self.config.layers, batch, self.config.hidden, device=device, dtype=self.feat_mean.dtype)
        return [h, None]

    def step(self, x_prev: Tensor, state, eps: Tensor | None = None):
        """x_prev (B, 135) -> x_next (B, 135); eps (B, noise) for VQ."""
        h, prev_xy = state
        n = self.normalize(self._frame_repr(x_prev, prev_xy))
        hs, inp = [], n
        for layer in range(self.config.layers):  # GRU cells directly: far less overhead at batch 1
            w = [getattr(self.rnn, f"{k}_l{layer}") for k in ("weight_ih", "weight_hh", "bias_ih", "bias_hh")]
            inp = torch.gru_cell(inp, h[layer], *w)
            hs.append(inp)
        f, _ = self._head(inp, eps)
        x_next = self.from_representation(self.denormalize(alpha_residual(n, f, self.config.alpha)), x_prev)
        return self._clean(x_next), [torch.stack(hs), x_prev[:, :2]]


# ======================================================================================= STCN
@dataclass
class STCNConfig(FeatureConfig):
    """S model. ``levels`` = 7 dilated layers gives the paper's 128-frame receptive field."""

    channels: int = 128
    levels: int = 7  # dilations 1, 2, ..., 2^(levels-1)
    latent_layers: int = 3  # latent variables on the last 3 hidden variables
    latent: int = 16  # per latent layer
    latent_hidden: int = 128
    dec_hidden: int = 256
    alpha: float = 0.9
    sample_from: str = "prior"  # at generation: "prior" (STCN) or "posterior" (to check step against forward)

    removed: ClassVar[dict] = REMOVED_OPTIONS

    def __post_init__(self):
        _check_alpha("STCNConfig", self.alpha)
        if not 1 <= self.latent_layers <= self.levels:
            raise ValueError(f"STCNConfig.latent_layers must be in 1..levels={self.levels}, got {self.latent_layers}")
        if self.sample_from not in ("prior", "posterior"):
            raise ValueError(f"STCNConfig.sample_from must be 'prior' or 'posterior', got {self.sample_from!r}")

    @property
    def receptive_field(self) -> int:
        """Frames the prediction of the next frame can see: 1 + sum of dilations = 2^levels."""
        return 2**self.levels


@register_model
class STCN(_ReprMixin, SequenceModel):
    """STCN-style S model with a data-adaptive prior; see the module docstring."""

    config_class = STCNConfig

    def __init__(self, config: STCNConfig | None = None):
        config = config or STCNConfig()
        super().__init__(config)
        c = config
        K, Dz = c.latent_layers, c.latent
        self.noise_dim = K * Dz
        self.inp = nn.Linear(FEATURE_DIM, c.channels)
        self.convs = nn.ModuleList(nn.Conv1d(c.channels, c.channels, 2, dilation=2**i) for i in range(c.levels))
        # latent network, top-down; index k = 0 is the top (last conv layer)
        self.q_nets = nn.ModuleList(mlp([c.channels + (Dz if k else 0), c.latent_hidden, 2 * Dz]) for k in range(K))
        self.p_nets = nn.ModuleList(mlp([c.channels + (Dz if k else 0), c.latent_hidden, 2 * Dz]) for k in range(K))
        self.dec = mlp([K * Dz, c.dec_hidden, c.dec_hidden, FEATURE_DIM])

    # --- the conv stack ------------------------------------------------------------------
    def _hidden(self, n: Tensor) -> list[Tensor]:
        """n (B, T, 135) -> the last K hidden sequences, top first, each (B, T, C); causal."""
        d = F.silu(self.inp(n)).transpose(1, 2)  # (B, C, T)
        hs = []
        for i, conv in enumerate(self.convs):
            d = d + F.silu(conv(F.pad(d, (2**i, 0))))  # left pad: output t sees t and t - 2^l
            hs.append(d)
        return [h.transpose(1, 2) for h in hs[::-1][: self.config.latent_layers]]

    def _latents(self, hs: list[Tensor], eps: Tensor, use: str):
        """Top-down latent network. hs: K tensors (..., C); eps (..., K*Dz).

        Samples z^k from q (use="posterior") or p (use="prior") and returns (z (..., K*Dz),
        q's (mu, logvar) and p's (mu, logvar), each (..., K*Dz))."""
        Dz = self.config.latent
        zs, qs, ps = [], [], []
        z_above = None
        for k, h in enumerate(hs):
            inp = h if z_above is None else torch.cat([h, z_above], -1)
            qm, qv = self.q_nets[k](inp).chunk(2, -1)
            pm, pv = self.p_nets[k](inp).chunk(2, -1)
            m, v = (qm, qv) if use == "posterior" else (pm, pv)
            z = m + torch.exp(0.5 * v) * eps[..., k * Dz : (k + 1) * Dz]
            zs.append(z), qs.append((qm, qv)), ps.append((pm, pv))
            z_above = z
        cat = lambda pairs, i: torch.cat([p[i] for p in pairs], -1)  # noqa: E731
        return torch.cat(zs, -1), (cat(qs, 0), cat(qs, 1)), (cat(ps, 0), cat(ps, 1))

    def forward(self, x: Tensor, eps: Tensor | None = None) -> ModelOutput:
        """x (B, T, 135) -> pred (B, T-1, 135) with z from the posterior; ``posteriors`` holds
        the posterior in the prior's coordinates (so the generic KL to N(0, I) is KL(q || p));
        ``extras``: "q" and "p" as raw (mu, logvar) pairs (B, T-1, K*Dz)."""
        self._check_input(x)
        n = self.normalize(self.representation(x))[:, :-1]
        if eps is None:
            eps = torch.randn(*n.shape[:2], self.noise_dim, device=x.device, dtype=n.dtype)
        z, (qm, qv), (pm, pv) = self._latents(self._hidden(n), eps, "posterior")
        f = self.dec(z)
        pred = self.from_representation(self.denormalize(alpha_residual(n, f, self.config.alpha)), x[:, :-1])
        return ModelOutput(pred, [relative_posterior((qm, qv), (pm, pv))], {"q": (qm, qv), "p": (pm, pv)})

    # --- generation ----------------------------------------------------------------------
    def init_state(self, batch: int, device=None):
        """Per conv layer i, a queue (B, 2^i, C) of its last 2^i inputs (zeros = the pad)."""
        device = device if device is not None else self.feat_mean.device
        C = self.config.channels
        q = [torch.zeros(batch, 2**i, C, device=device, dtype=self.feat_mean.dtype) for i in range(self.config.levels)]
        return [q, None]

    def step(self, x_prev: Tensor, state, eps: Tensor | None = None):
        """x_prev (B, 135) -> x_next (B, 135); z from ``config.sample_from``; eps (B, K*Dz)."""
        queues, prev_xy = state
        n = self.normalize(self._frame_repr(x_prev, prev_xy))
        d = F.silu(self.inp(n))  # (B, C)
        hs, new_q = [], []
        for i, conv in enumerate(self.convs):
            old = queues[i][:, 0]  # the input 2^l steps ago
            w = conv.weight  # (C_out, C_in, 2): tap 0 multiplies t - 2^i, tap 1 multiplies t
            out = F.linear(old, w[:, :, 0]) + F.linear(d, w[:, :, 1], conv.bias)
            new_q.append(torch.cat([queues[i][:, 1:], d[:, None]], 1))
            d = d + F.silu(out)
            hs.append(d)
        hs = hs[::-1][: self.config.latent_layers]
        if eps is None:
            eps = torch.randn(x_prev.shape[0], self.noise_dim, device=x_prev.device, dtype=n.dtype)
        z, _, _ = self._latents(hs, eps, self.config.sample_from)
        x_next = self.from_representation(self.denormalize(alpha_residual(n, self.dec(z), self.config.alpha)), x_prev)
        return self._clean(x_next), [new_q, x_prev[:, :2]]
