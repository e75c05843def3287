"""A per-frame motion VAE with a mixture-of-experts decoder (Ling et al., "Character Controllers
Using Motion VAEs", SIGGRAPH 2020), as a row of the lab's model family.

Where the paper's C-model carries the past in recurrent states, this model sees one frame and
predicts the next, so everything it knows of the motion must be in the frame it reads. The frame
is therefore richer than the 135 features: with r_t the heading-frame representation
(``lab.models.common.heading_repr``: the pelvis step and turn since the last frame, its height,
the 22 joints' 6D) and q_t the heading-free, root-relative joint positions (21 x 3, by forward
kinematics of x_t), the condition is

    c_t = [n(r_t), n(q_t), n(q_t - q_{t-1})]                       n: training-data z-scores

the joint positions and their velocities telling the decoder where in its stride the body is.
Per frame (B = batch, Z = ``latent``, H = ``hidden``, K = ``experts``):

    encoder   (mu, logvar) = Enc(n(r_{t+1}), c_t)        (B, Z) each: q(z_t | x_{t+1}, x_t)
    sample    z_t = mu + exp(logvar / 2) eps            (training);  z_t = eps  (generation)
    gate      w_t = softmax(Gate([z_t, c_t]))            (B, K)
    decode    n(r_{t+1}) = Dec_{w_t}(z_t, c_t)           the K experts' weights blended by w_t,
                                                         z_t fed to every layer
    output    x_{t+1} from r_{t+1} (the step and turn integrated), its 6D orthonormalised

The encoder sees the frame it encodes, so z carries what the past does not determine, and
generation draws z from the prior: N(0, I) afresh every frame, or the Gaussian process fitted to
the posterior's codes of real motion (``prior_process="fitted"``, ``lab.models.latent_process``; a
conditional VAE, as ``VRNNConfig.posterior_sees_next`` is for the C-model). Trained with
``lab.train.train`` like every model of the lab: teacher forcing on windows, with a fraction of
them continued by the model's own rollouts
(``TrainConfig.own_rollout``: the lab's scheduled sampling), the L1 of Eq. 3 on the features and
the KL of the posterior.

Every input is clipped to ``INPUT_CLIP`` standard deviations: a cartwheel turns the body's
heading faster than anything else in the corpus, tens of standard deviations, and one such frame
can throw the weights far.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from ..geometry.rotations import rot6d_to_matrix
from ..geometry.skeleton import SMPL22, forward_kinematics
from ..geometry.skeleton_compiled import forward_kinematics_6d
from ..motion import POSE_DIM, TRANS_DIM
from ..motion.features import FeatureConfig
from .common import (
    ModelOutput,
    SequenceModel,
    features_heading,
    heading_repr,
    integrate_heading_repr,
    register_model,
)
from .latent_process import FittedPrior, latent_process_step
from .vrnn_step import project_6d

__all__ = ["MotionVAEConfig", "MotionVAE", "pose_positions", "INPUT_CLIP"]

FEATURES = TRANS_DIM + POSE_DIM  # 135
JOINTS = 21  # the positions the condition holds: every joint but the pelvis
INPUT_CLIP = 8.0  # standard deviations


@dataclass
class MotionVAEConfig(FeatureConfig):
    """Hyper-parameters of ``MotionVAE`` (the defaults: Ling et al.'s widths)."""

    latent: int = 32  # z per frame
    hidden: int = 256  # width of the encoder's and each expert's layers
    experts: int = 6  # experts of the decoder
    gate_hidden: int = 64  # width of the gating network
    prior_process: str = "white"  # z of generation: N(0, I) afresh every frame, or "fitted" (as the C-model's)
    prior_timescale: float = 1.0  # the fitted process's slow part kept k times longer (>= 1)

    def __post_init__(self):
        for name in ("latent", "hidden", "experts", "gate_hidden"):
            if getattr(self, name) < 1:
                raise ValueError(f"MotionVAEConfig.{name} must be >= 1, got {getattr(self, name)}")
        if self.prior_process not in ("white", "fitted"):
            raise ValueError(f"MotionVAEConfig.prior_process must be 'white' or 'fitted', got {self.prior_process!r}")
        if not (isinstance(self.prior_timescale, (int, float)) and self.prior_timescale >= 1.0):
            raise ValueError(f"MotionVAEConfig.prior_timescale must be a number >= 1, got {self.prior_timescale!r}")


def pose_positions(x: Tensor) -> Tensor:
    """(..., 135) features -> (..., 21, 3) joint positions relative to the pelvis, in the body's
    heading frame (metres): what ``lab.eval.plausibility.heading_free_pose`` measures, in torch.
    Compiled forward kinematics (with its gradient) for float32 on the CPU."""
    r6 = x[..., TRANS_DIM:].unflatten(-1, (-1, 6))
    zero = torch.zeros(*x.shape[:-1], 3, dtype=x.dtype, device=x.device)
    if x.dtype == torch.float32 and x.device.type == "cpu":
        p = forward_kinematics_6d(SMPL22, r6, zero)
    else:
        p = forward_kinematics(SMPL22, rot6d_to_matrix(r6), zero)
    h = features_heading(x)  # (..., 2) = (cos psi, sin psi)
    c, s = h[..., :1], h[..., 1:]
    rel = p[..., 1:, :]
    return torch.stack([c * rel[..., 0] + s * rel[..., 1], -s * rel[..., 0] + c * rel[..., 1], rel[..., 2]], -1)


class _MixedLayer(nn.Module):
    """A linear layer of K experts whose weights are blended per sample by gating weights w:
    y = (sum_k w_k W_k) x + sum_k w_k b_k, computed as the blend of the experts' outputs,
    sum_k w_k (W_k x + b_k) (the same, by linearity): one matmul over all experts instead of a
    blended weight matrix per sample."""

    def __init__(self, experts: int, inp: int, out: int):
        super().__init__()
        bound = 1 / inp ** 0.5  # nn.Linear's initial range for each expert
        self.weight = nn.Parameter(torch.empty(inp, experts, out).uniform_(-bound, bound))
        self.bias = nn.Parameter(torch.full((experts, out), 0.01))

    def forward(self, x: Tensor, w: Tensor) -> Tensor:
        """x (N, inp), w (N, K) -> (N, out)."""
        y = (x @ self.weight.flatten(1)).unflatten(-1, self.bias.shape) + self.bias  # (N, K, out)
        return (w.unsqueeze(1) @ y).squeeze(1)


@register_model
class MotionVAE(FittedPrior, SequenceModel):
    """Ling et al.'s motion VAE on the lab's features (see the module docstring)."""

    config_class = MotionVAEConfig

    def __init__(self, config: MotionVAEConfig | None = None):
        config = config or MotionVAEConfig()
        super().__init__(config)
        c = config
        self.noise_dim = c.latent
        C = FEATURES + 2 * 3 * JOINTS  # the condition c_t
        self.register_buffer("pos_mean", torch.zeros(3 * JOINTS))
        self.register_buffer("pos_std", torch.ones(3 * JOINTS))
        self.register_buffer("vel_std", torch.ones(3 * JOINTS))
        self.enc1 = nn.Linear(FEATURES + C, c.hidden)
        self.enc2 = nn.Linear(FEATURES + c.hidden, c.hidden)
        self.enc_out = nn.Linear(FEATURES + c.hidden, 2 * c.latent)
        G = c.gate_hidden
        self.gate = nn.Sequential(nn.Linear(c.latent + C, G), nn.ELU(), nn.Linear(G, G), nn.ELU(),
                                  nn.Linear(G, c.experts))
        self.dec = nn.ModuleList([_MixedLayer(c.experts, c.latent + C, c.hidden),
                                  _MixedLayer(c.experts, c.latent + c.hidden, c.hidden),
                                  _MixedLayer(c.experts, c.latent + c.hidden, FEATURES)])
        self.register_prior_process()

    # --- normalisation ---------------------------------------------------------------------
    def representation(self, x: Tensor) -> Tensor:
        return heading_repr(x)

    @torch.no_grad()
    def fit_normalization(self, clips: list[Tensor]) -> None:
        """The features' statistics (``SequenceModel.fit_normalization``) and the joint positions'
        and velocities' (per coordinate, floored at ``std_floor``)."""
        super().fit_normalization(clips)
        q = [pose_positions(c.to(self.feat_mean)).flatten(-2) for c in clips]
        pos = torch.cat(q)
        vel = torch.cat([v[1:] - v[:-1] for v in q if len(v) > 1])
        self.pos_mean.copy_(pos.mean(0))
        self.pos_std.copy_(pos.std(0).clamp_min(self.std_floor))
        self.vel_std.copy_(vel.std(0).clamp_min(self.std_floor * 0.1))

    def condition(self, n: Tensor, q: Tensor, q_last: Tensor) -> Tensor:
        """c_t (..., 261) from the normalised representation n (..., 135) and the joint positions
        of this frame and the last, q and q_last (..., 63); clipped to ``INPUT_CLIP``."""
        c = torch.cat([n, (q - self.pos_mean) / self.pos_std, (q - q_last) / self.vel_std], -1)
        return c.clamp(-INPUT_CLIP, INPUT_CLIP)

    # --- the networks ----------------------------------------------------------------------
    def encode(self, n_next: Tensor, c: Tensor) -> tuple[Tensor, Tensor]:
        """(mu, logvar) (N, latent) of q(z | x_{t+1}, x_t) from n(r_{t+1}) (N, 135) and c_t."""
        n_next = n_next.clamp(-INPUT_CLIP, INPUT_CLIP)
        h = F.elu(self.enc1(torch.cat([n_next, c], -1)))
        h = F.elu(self.enc2(torch.cat([n_next, h], -1)))
        return tuple(self.enc_out(torch.cat([n_next, h], -1)).chunk(2, dim=-1))

    def decode(self, z: Tensor, c: Tensor) -> Tensor:
        """n(r_{t+1}) (N, 135) from z (N, latent) and c_t (N, 261)."""
        w = torch.softmax(self.gate(torch.cat([z, c], -1)), -1)  # (N, experts)
        h = c
        for k, layer in enumerate(self.dec):
            h = layer(torch.cat([z, h], -1), w)
            if k < len(self.dec) - 1:
                h = F.elu(h)
        return h

    def _conditions(self, x: Tensor, n: Tensor) -> Tensor:
        """c_t for every frame of windows x (B, T, 135) with their normalised representation n."""
        q = pose_positions(x).flatten(-2)  # (B, T, 63)
        return self.condition(n, q, torch.cat([q[:, :1], q[:, :-1]], 1))

    def forward(self, x: Tensor, eps: Tensor | None = None, from_prior: bool = False) -> ModelOutput:
        """x (B, T, 135) -> pred (B, T-1, 135) of frames 2..T, each from the frame before it and a
        z of the posterior (or of the prior N(0, I), ``from_prior``), and the posterior [(mu,
        logvar) (B, T-1, latent)]. eps: (B, T-1, latent) noise, drawn if None."""
        if x.dim() != 3 or x.shape[-1] != FEATURES or x.shape[1] < 2:
            raise ValueError(f"MotionVAE.forward expects (B, T>=2, 135) features, got {tuple(x.shape)}")
        B, T = x.shape[:2]
        n = self.normalize(self.representation(x))  # (B, T, 135)
        c = self._conditions(x, n)[:, :-1].flatten(0, 1)  # (N, 261), N = B (T - 1)
        mu, logvar = self.encode(n[:, 1:].flatten(0, 1), c)
        if eps is None:
            eps = torch.randn(B, T - 1, self.noise_dim, device=x.device, dtype=x.dtype)
        if from_prior:
            z = self.prior_process_z(eps).flatten(0, 1)
        else:
            z = mu + torch.exp(0.5 * logvar) * eps.flatten(0, 1)
        r_next = self.denormalize(self.decode(z, c).unflatten(0, (B, T - 1)))
        pred = integrate_heading_repr(r_next, x[:, :-1])
        return ModelOutput(pred, [(mu.unflatten(0, (B, T - 1)), logvar.unflatten(0, (B, T - 1)))])

    def predict(self, x: Tensor, eps: Tensor | None = None) -> Tensor:
        """One-step predictions from the past only: z from the prior (eps = zeros: its mean)."""
        return self(x, eps=eps, from_prior=True).pred

    # --- generation ------------------------------------------------------------------------
    def flops_per_frame(self) -> int:
        """Multiply-adds x 2 of one generation step's matmuls at batch 1 (``decode``): the gate's
        linear layers, every expert of the decoder's layers (``_MixedLayer`` computes all K) and
        their blend; the encoder does not run in generation."""
        gate = sum(2 * m.in_features * m.out_features for m in self.gate if isinstance(m, nn.Linear))
        return gate + sum(2 * (layer.weight.numel() + layer.bias.numel()) for layer in self.dec)

    def init_state(self, batch: int, device=None):
        """None before the first step; then (x, q, latent) of the last frame the step saw: x, its
        joint positions q (B, 63), and the prior process's last (z, eps) (None when white)."""
        return None

    @torch.no_grad()
    def step(self, x_prev: Tensor, state, eps: Tensor | None = None) -> tuple[Tensor, tuple]:
        """x_prev (B, 135) -> x_next (B, 135), z from the prior (eps (B, latent) standard normal):
        N(0, I), or the fitted process continued from its last z."""
        q = pose_positions(x_prev).flatten(-2)
        x_last, q_last, latent = (x_prev, q, None) if state is None else state
        r = heading_repr(torch.stack([x_last, x_prev], 1))[:, 1]
        c = self.condition(self.normalize(r), q, q_last)
        if eps is None:
            eps = torch.randn(x_prev.shape[0], self.noise_dim, device=x_prev.device, dtype=x_prev.dtype)
        z = eps
        if self.config.prior_process == "fitted":
            z_prev, e_prev = latent if latent is not None else (self.z_mean.expand_as(eps), torch.zeros_like(eps))
            z = latent_process_step(z_prev, e_prev, eps, *self.prior_process_params())
            latent = (z, eps)
        x_next = integrate_heading_repr(project_6d(self.denormalize(self.decode(z, c))), x_prev)
        return x_next, (x_prev, q, latent)
