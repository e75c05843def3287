"""The paper's C-model: a cross-conditional two-stream variational RNN (Sec. 3.2, Fig. 2).

One frame i predicts frame i+1. t = translation stream, p = pose stream, s = either; [a, b] is
concatenation; sigma = Swish:

    input      r_i = representation of x_i (135): [step dx, dy, height z | root 6D | 21 x 6D]
    normalise  n_i = (r_i - mean) / std                           (training-data statistics)
    embed      e^t_i = sigma(W^t n^t_i),   e^p_i = sigma(W^p n^p_i)
    encode     h^t_i = RNN^t_enc([e^t_i, e^p_i]),  h^p_i = RNN^p_enc([e^p_i, e^t_i])      Fig. 2
    posterior  (mu^s_i, logvar^s_i) = Linear(h^s_i)          q(z^s_{i+1} | X_{1:i})       Eq. 6
    sample     z^s_{i+1} = mu^s_i + exp(logvar^s_i / 2) eps,  eps ~ N(0, I)
    decode     d^t_i = sigma(V^t [z^t, z^p]),  d^p_i = sigma(V^p [z^p, z^t])              Fig. 2
               f^s_i = Linear(sigma(Linear(RNN^s_dec(d^s_i))))
    residual   n_{i+1} = alpha b_i + (1 - alpha) f_i,  b_i = n_i + a (n_i - n_{i-1})
                                                           + b (n_{i-1} - n_{i-2})   Sec. 3.2
    output     r_{i+1} = n_{i+1} std + mean, then back to features (x, y integrated)

The streams condition on each other by concatenation, in the encoders (the other stream's frame
embedding) and in the decoders (the other stream's latent sample). Generation (Sec. 3.3) draws z
from the posterior computed on the model's own previous output; ``lab.models.vrnn_step`` runs
one such step with the two streams fused, and ``lab.models.vrnn_compiled`` a whole rollout.

The options (``VRNNConfig``) are the paper's model by default. The shipped model departs from it
in four of them (``docs/PAPER_MAP.md`` says why, ``lab/pretrained/ABLATION.md`` what each buys):
``trans_input="heading"`` (the step and root orientation in the body's own heading frame),
``decoder_sees_frame`` (the decoders also see e_i), ``posterior_sees_next`` (the posterior also
sees the frame it predicts, e_{i+1}: a conditional VAE, whose generation draws z from its prior,
``prior_process``) and ``residual="linear_except_step"`` (the residual's base b_i is a linear
forecast fitted to the training windows, ``fit_linear_forecast``; the paper's pull towards the
last frame, a = b = 0, stays for the horizontal step).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch
from torch import Tensor, nn

from ..motion import POSE_DIM, TRANS_DIM
from ..motion.features import FeatureConfig
from . import vrnn_step
from .common import (
    ModelOutput,
    SequenceModel,
    Swish,
    alpha_residual,
    heading_repr,
    integrate_heading_repr,
    integrate_velocity_repr,
    register_model,
    residual_base,
    velocity_repr,
)
from .latent_process import FittedPrior

__all__ = ["VRNNConfig", "TwoStreamVRNN", "fit_linear_forecast", "OPTIONS", "REMOVED_OPTIONS"]

FEATURES = TRANS_DIM + POSE_DIM  # 135

# The values each option accepts. Every value is used by the shipped model or a stored result;
# tests/test_models.py lists them, so adding one is a visible decision.
OPTIONS = {
    "rnn": ("gru", "lstm"),
    "trans_input": ("velocity", "heading"),
    "residual": ("alpha", "linear_except_step"),
    "prior_process": ("white", "fitted"),
}
# Options the lab once had, each with the one value its models now run as: a checkpoint that
# recorded that value loads (the field is dropped), any other is refused. Their last versions
# and what they measured: docs/history/OPTIONS.md.
REMOVED_OPTIONS = {"project_6d": True, "posterior_sees_change": False, "learned_prior": False, "skip": 0.0,
                   "height": "pelvis"}
# the features the fitted forecast leaves at the last frame (a = b = 0): the horizontal step dx, dy
STEP_FEATURES = (0, 1)


@dataclass
class VRNNConfig(FeatureConfig):
    """Hyper-parameters of ``TwoStreamVRNN`` (the defaults: the paper's model at the lab's small
    CPU widths). ``floor_height`` and ``rotate_z`` are ``FeatureConfig``'s. Why each departure
    from the paper exists: ``docs/PAPER_MAP.md``."""

    removed: ClassVar[dict] = REMOVED_OPTIONS  # read by lab.models.validate.config_from_dict

    rnn: str = "gru"  # recurrent cell of all four RNNs: "gru" or "lstm"
    alpha: float = 0.9  # alpha-residual weight (Sec. 3.2), fixed; 0 = no residual
    trans_input: str = "velocity"  # root as (dx, dy, z) in the world ("velocity") or heading frame
    trans_embed: int = 32
    pose_embed: int = 128
    trans_hidden: int = 64
    pose_hidden: int = 256
    trans_latent: int = 8
    pose_latent: int = 32
    decoder_sees_frame: bool = False  # decoders read [z, e_i] instead of z alone (Fig. 2)
    posterior_sees_next: bool = False  # posterior reads [h_i, e_{i+1}]: a conditional VAE (Eq. 8)
    residual: str = "alpha"  # residual base: the last frame ("alpha") or a fitted linear forecast
    prior_process: str = "white"  # z of generation with posterior_sees_next: white N(0, I) or "fitted"
    prior_timescale: float = 1.0  # the fitted process's slow part kept k times longer (>= 1)

    @classmethod
    def paper_scale(cls, **kw) -> "VRNNConfig":
        """Widths at the paper's scale: it states widths only for its QuaterNet baselines (GRU
        hidden 1000, noise 32, A.1); both streams take those."""
        base = dict(trans_embed=256, pose_embed=512, trans_hidden=1000, pose_hidden=1000,
                    trans_latent=32, pose_latent=32)
        return cls(**{**base, **kw})

    def __post_init__(self):
        for name, allowed in OPTIONS.items():
            if getattr(self, name) not in allowed:
                raise ValueError(f"VRNNConfig.{name} must be one of {allowed}, got {getattr(self, name)!r}")
        if not 0.0 <= self.alpha < 1.0:
            raise ValueError(f"VRNNConfig.alpha must be in [0, 1), got {self.alpha}")
        if not (isinstance(self.prior_timescale, (int, float)) and self.prior_timescale >= 1.0):
            raise ValueError(f"VRNNConfig.prior_timescale must be a number >= 1, got {self.prior_timescale!r}")
        if self.prior_process == "fitted" and not self.posterior_sees_next:
            raise ValueError("VRNNConfig.prior_process='fitted' needs posterior_sees_next=True (it replaces the "
                             "N(0, I) prior of that conditional VAE in generation)")


def fit_linear_forecast(reps: list[Tensor], ridge: float = 1e-8) -> Tensor:
    """(2, 135) per-feature (a, b) of the forecast d_{i+1} = a d_i + b d_{i-1} of the one-step
    change d_i = r_i - r_{i-1}: the least-squares fit over every window of ``reps`` (each (T_k,
    135) representations; its first frame left out, whose heading-frame step is 0 by
    definition). ``ridge`` (relative to each feature's mean d^2) keeps a feature that never
    moves at a = b = 0 (it is then copied). Solved in float64, returned in ``reps``' dtype."""
    X1, X2, Y = [], [], []
    for r in reps:
        d = (r[1:, :] - r[:-1, :]).double()[1:]  # the changes after the first frame's
        if len(d) >= 3:
            Y.append(d[2:]), X1.append(d[1:-1]), X2.append(d[:-2])
    if not Y:
        raise ValueError("fit_linear_forecast: no window has the 5 frames a fit needs")
    x1, x2, y = torch.cat(X1), torch.cat(X2), torch.cat(Y)  # (N, 135)
    s11, s12, s22 = (x1 * x1).sum(0), (x1 * x2).sum(0), (x2 * x2).sum(0)
    t1, t2 = (x1 * y).sum(0), (x2 * y).sum(0)
    lam = ridge * (s11 + s22) / 2
    s11, s22 = s11 + lam, s22 + lam
    det = s11 * s22 - s12 * s12
    moves = det > 0  # a feature with no change at all keeps a = b = 0
    det = torch.where(moves, det, torch.ones_like(det))
    a, b = (s22 * t1 - s12 * t2) / det * moves, (s11 * t2 - s12 * t1) / det * moves
    return torch.stack([a, b]).to(reps[0].dtype)


def _rnn(kind: str, inp: int, hidden: int) -> nn.RNNBase:
    return (nn.GRU if kind == "gru" else nn.LSTM)(inp, hidden, batch_first=True)


@register_model
class TwoStreamVRNN(FittedPrior, SequenceModel):
    """Cross-conditional two-stream VRNN with alpha-residual (see the module docstring)."""

    config_class = VRNNConfig
    decodes_forecast = True  # forward(..., forecast=True): see lab.train.TrainConfig.path

    def __init__(self, config: VRNNConfig | None = None):
        config = config or VRNNConfig()
        super().__init__(config)
        c = config
        self.noise_dim = c.trans_latent + c.pose_latent
        E = c.trans_embed + c.pose_embed
        self.embed_t = nn.Sequential(nn.Linear(TRANS_DIM, c.trans_embed), Swish())
        self.embed_p = nn.Sequential(nn.Linear(POSE_DIM, c.pose_embed), Swish())
        self.enc_t = _rnn(c.rnn, E, c.trans_hidden)
        self.enc_p = _rnn(c.rnn, E, c.pose_hidden)
        N = E if c.posterior_sees_next else 0  # the next frame's embeddings
        self.post_t = nn.Linear(c.trans_hidden + N, 2 * c.trans_latent)
        self.post_p = nn.Linear(c.pose_hidden + N, 2 * c.pose_latent)
        D = self.noise_dim + (E if c.decoder_sees_frame else 0)
        self.dec_in_t = nn.Sequential(nn.Linear(D, c.trans_embed), Swish())
        self.dec_in_p = nn.Sequential(nn.Linear(D, c.pose_embed), Swish())
        self.dec_t = _rnn(c.rnn, c.trans_embed, c.trans_hidden)
        self.dec_p = _rnn(c.rnn, c.pose_embed, c.pose_hidden)
        self.out_t = nn.Sequential(nn.Linear(c.trans_hidden, c.trans_hidden), Swish(),
                                   nn.Linear(c.trans_hidden, TRANS_DIM))
        self.out_p = nn.Sequential(nn.Linear(c.pose_hidden, c.pose_hidden), Swish(), nn.Linear(c.pose_hidden, POSE_DIM))
        self.register_prior_process()
        # (a, b) of the residual's base: None for "alpha" (a = b = 0), the linear extrapolation
        # (a = 1, b = 0) until fit_normalization fits the forecast
        fitted = c.residual == "linear_except_step"
        self.register_buffer("forecast_coef", torch.stack([self._forecast_mask(), torch.zeros(FEATURES)]) if fitted
                             else None)

    @staticmethod
    def _forecast_mask() -> Tensor:
        """(135,) float 0/1: the features whose residual base is the fitted forecast (all but the step)."""
        return torch.ones(FEATURES).index_fill_(0, torch.tensor(STEP_FEATURES), 0.0)

    def fit_normalization(self, clips: list[Tensor]) -> None:
        """The normalisation statistics (``SequenceModel.fit_normalization``) and, with
        ``residual="linear_except_step"``, the forecast's (a, b) (``fit_linear_forecast``), 0 on
        the horizontal step."""
        super().fit_normalization(clips)
        if self.config.residual == "linear_except_step":
            coef = fit_linear_forecast([self.representation(c.to(self.feat_mean)) for c in clips])
            self.forecast_coef.copy_(coef * self._forecast_mask().to(coef))

    def representation(self, x: Tensor) -> Tensor:
        """(..., T, 135) features -> the root's step and height in the world ("velocity") or the
        previous frame's heading frame ("heading", ``heading_repr``), the joints as they are."""
        return heading_repr(x) if self.config.trans_input == "heading" else velocity_repr(x)

    def from_representation(self, r_next: Tensor, x_prev: Tensor) -> Tensor:
        """Features of the frames after ``x_prev`` (..., 135) from their representation r_next."""
        if self.config.trans_input == "heading":
            return integrate_heading_repr(r_next, x_prev)
        return integrate_velocity_repr(r_next, x_prev)

    # --- teacher forcing, one piece of Fig. 2 each ------------------------------------------
    def embed(self, n: Tensor) -> tuple[Tensor, Tensor]:
        """n (B, T, 135) normalised frames -> e^t (B, T, trans_embed), e^p (B, T, pose_embed)."""
        return self.embed_t(n[..., :TRANS_DIM]), self.embed_p(n[..., TRANS_DIM:])

    def posterior(self, e_now: tuple[Tensor, Tensor], e_all: tuple[Tensor, Tensor]) -> list[tuple[Tensor, Tensor]]:
        """q(z^s_{i+1} | X_{1:i}) for i = 1..T-1 (Eq. 6; with ``posterior_sees_next`` also given
        x_{i+1}): [(mu, logvar) (B, T-1, Z_s)] per stream. e_now: the embeddings (e^t, e^p) of
        the input frames 1..T-1, each (B, T-1, E_s); e_all: of all T frames."""
        (now_t, now_p), (all_t, all_p) = e_now, e_all
        h_t, _ = self.enc_t(torch.cat([now_t, now_p], -1))  # (B, T-1, trans_hidden)   Fig. 2
        h_p, _ = self.enc_p(torch.cat([now_p, now_t], -1))  # (B, T-1, pose_hidden)
        if self.config.posterior_sees_next:  # ... and the frame to predict
            h_t = torch.cat([h_t, all_t[:, 1:], all_p[:, 1:]], -1)
            h_p = torch.cat([h_p, all_p[:, 1:], all_t[:, 1:]], -1)
        return [tuple(self.post_t(h_t).chunk(2, dim=-1)), tuple(self.post_p(h_p).chunk(2, dim=-1))]

    def sample(self, post: list[tuple[Tensor, Tensor]], eps: Tensor, from_prior: bool = False) -> Tensor:
        """z (B, T-1, noise_dim), translation dims first: mu + sigma eps of the posterior (the
        reparameterisation of Eq. 6), or, ``from_prior``, of the prior N(0, I) (eps itself, or
        the fitted process driven by eps)."""
        if from_prior:
            return self.prior_process_z(eps)
        k = self.config.trans_latent
        (m_t, v_t), (m_p, v_p) = post
        return torch.cat([m_t + torch.exp(0.5 * v_t) * eps[..., :k], m_p + torch.exp(0.5 * v_p) * eps[..., k:]], -1)

    def decode(self, z: Tensor, e_t: Tensor, e_p: Tensor) -> Tensor:
        """z (B, T-1, noise_dim) and the current frames' embeddings -> f (B, T-1, 135), the
        network output the residual pulls towards (normalised units)."""
        z_t, z_p = z[..., : self.config.trans_latent], z[..., self.config.trans_latent :]
        d_t, d_p = [z_t, z_p], [z_p, z_t]  # each stream's latent first, then the other's   Fig. 2
        if self.config.decoder_sees_frame:
            d_t, d_p = d_t + [e_t, e_p], d_p + [e_p, e_t]
        g_t, _ = self.dec_t(self.dec_in_t(torch.cat(d_t, -1)))  # (B, T-1, trans_hidden)
        g_p, _ = self.dec_p(self.dec_in_p(torch.cat(d_p, -1)))  # (B, T-1, pose_hidden)
        return torch.cat([self.out_t(g_t), self.out_p(g_p)], -1)

    def residual(self, n: Tensor, f: Tensor) -> Tensor:
        """The alpha-residual (Sec. 3.2): n_{i+1} = alpha b_i + (1 - alpha) f_i, with b_i
        ``residual_base`` of frames n_i, n_{i-1}, n_{i-2} (n_1 before the window's start).
        n, f (B, T-1, 135) normalised."""
        n_last = torch.cat([n[:, :1], n[:, :-1]], 1)
        n_last2 = torch.cat([n[:, :1], n_last[:, :-1]], 1)
        coef = None if self.forecast_coef is None else self.forecast_coef.to(n)
        return alpha_residual(residual_base(n, n_last, n_last2, coef), f, self.config.alpha)

    def forward(self, x: Tensor, eps: Tensor | None = None, from_prior: bool = False,
                forecast: bool = False) -> ModelOutput:
        """x (B, T, 135) canonical features -> ModelOutput with pred (B, T-1, 135) and the two
        streams' posteriors [(mu_t, logvar_t) (B, T-1, trans_latent), (mu_p, logvar_p)].

        eps: optional (B, T-1, noise_dim) noise (translation dims first); drawn if None.
        from_prior: draw z from the prior instead of the posterior, as generation does when the
        posterior sees the next frame (``predict``).
        forecast: also decode ``predict(x, eps=0)`` (the one-step forecast of
        ``TrainConfig.lambda_forecast``) in the same pass, into ``extras["forecast"]`` (B, T-1,
        135): the encoder runs once and the decoder once on both codes stacked along the batch.
        """
        if x.dim() != 3 or x.shape[-1] != FEATURES or x.shape[1] < 2:
            raise ValueError(f"TwoStreamVRNN.forward expects (B, T>=2, 135) features, got {tuple(x.shape)}")
        n_all = self.normalize(self.representation(x))  # (B, T, 135)                    Sec. 3.1
        n = n_all[:, :-1]  # the input frames 1..T-1
        e_all = self.embed(n_all)  # (B, T, trans_embed), (B, T, pose_embed)            Fig. 2
        e_t, e_p = e_all[0][:, :-1], e_all[1][:, :-1]
        post = self.posterior((e_t, e_p), e_all)  # q(z_{i+1} | X_{1:i}), (B, T-1, Z_s) each   Eq. 6
        if eps is None:
            eps = torch.randn(*n.shape[:2], self.noise_dim, device=x.device, dtype=n.dtype)
        z = self.sample(post, eps, from_prior)  # (B, T-1, noise_dim)                    Eq. 6
        x_prev = x[:, :-1]
        if forecast:  # predict's code (eps = 0) stacked under this one: one decoder pass for both
            z = torch.cat([z, self.sample(post, torch.zeros_like(eps), self.config.posterior_sees_next)])
            n, e_t, e_p, x_prev = (torch.cat([v, v]) for v in (n, e_t, e_p, x_prev))
        n_next = self.residual(n, self.decode(z, e_t, e_p))  # (B, T-1, 135)   Fig. 2, Sec. 3.2
        pred = self.from_representation(self.denormalize(n_next), x_prev)  # raw features
        extras = {"forecast": pred[x.shape[0]:]} if forecast else {}
        return ModelOutput(pred[: x.shape[0]], post, extras)

    def predict(self, x: Tensor, eps: Tensor | None = None) -> Tensor:
        """One-step predictions from the past only (see ``SequenceModel.predict``): with
        ``posterior_sees_next`` z is drawn from the prior (eps = zeros: its mean), as in ``step``."""
        return self(x, eps=eps, from_prior=self.config.posterior_sees_next).pred

    # --- generation (Sec. 3.3): one fused step, lab.models.vrnn_step ----------------------
    def init_state(self, batch: int, device=None) -> vrnn_step.StepState:
        return vrnn_step.init_state(self, batch, device)

    def step(self, x_prev: Tensor, state: vrnn_step.StepState, eps: Tensor | None = None):
        """x_prev (B, 135) -> x_next (B, 135), new state: one time step of ``forward`` with z
        drawn as generation draws it (``lab.models.vrnn_step.step``). eps (B, noise_dim)."""
        return vrnn_step.step(self, x_prev, state, eps)

    def flops_per_frame(self) -> int:
        """Multiply-adds x 2 of one generation step at batch 1 (Linear and RNN matmuls only)."""
        total = 0
        for m in self.modules():
            if isinstance(m, nn.Linear):
                total += 2 * m.in_features * m.out_features
            elif isinstance(m, nn.RNNBase):
                g = 3 if isinstance(m, nn.GRU) else 4
                total += 2 * g * m.hidden_size * (m.input_size + m.hidden_size)
        return total
