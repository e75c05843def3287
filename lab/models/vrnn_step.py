"""One generation step of ``TwoStreamVRNN`` with its two streams fused (Sec. 3.3).

``step`` computes exactly one time step of ``TwoStreamVRNN.forward`` -- with z drawn as
generation draws it -- but with the two streams in single matmuls: block-diagonal weights (the
streams stay independent; the cross-conditioning's concatenation order becomes a column
permutation), and the normalisation folded into the first and last layers (W (r - m)/s =
(W/s) r - W m/s; the alpha-residual in normalised units, alpha b + (1 - alpha) f, is
alpha b_raw + (1 - alpha)(s f + m) in raw ones). A rollout is one step per frame (18 000 for ten
minutes at 30 fps), so a step must be a few large operations, not many small ones.
``tests/test_models.py`` checks it against ``forward``. The fused weights are built once per
``init_state`` and travel in the state, so a state always matches the weights it was made
with; ``step`` is for generation only (no gradients to the parameters).

Where z comes from: the posterior of the model's own previous output (the paper), or, when the
posterior also sees the next frame (``VRNNConfig.posterior_sees_next``), the prior: N(0, I) or
the fitted prior process (``lab.models.latent_process``), continued from its last z.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch
import torch.nn.functional as F
from torch import Tensor

from ..motion import POSE_DIM, TRANS_DIM
from .common import features_heading, normalize_6d, residual_base, rotate_features_z
from .latent_process import latent_process_step

__all__ = ["StepState", "fused_weights", "init_state", "step", "project_6d"]


@dataclass
class StepState:
    """What ``step`` carries from one frame to the next (B = batch).

    enc, dec: the encoder's and decoder's RNN states (B, trans_hidden + pose_hidden), LSTM ones
        as (h, c) pairs.
    prev: None before the first step; else (xy,) for ``trans_input="velocity"`` or (xy, heading,
        r_next, x_next) for ``"heading"``: xy (B, 135) the last output's x, y in its first two
        entries and 0 elsewhere, heading (B, 2) the unit (cos, sin) of the last input's heading,
        and the last output x_next with its representation r_next (reused when the next call is
        fed that same tensor, as in a rollout).
    weights: the fused weights (``fused_weights``).
    r_last, r_last2: the representations of the last two inputs (B, 135), for the residual's
        base (``lab.models.common.residual_base``); None before there were any.
    latent: the fitted prior process's last (z, eps), each (B, noise_dim); None at its start.
    """

    enc: Any
    dec: Any
    prev: tuple | None
    weights: dict[str, Any]
    r_last: Tensor | None = None
    r_last2: Tensor | None = None
    latent: tuple[Tensor, Tensor] | None = None


@torch.no_grad()
def fused_weights(model) -> dict[str, Any]:
    """The model's weights for ``step``: the streams' layers fused, the normalisation folded in."""
    c = model.config
    Et, Ep, Ht, Hp, Zt, Zp = c.trans_embed, c.pose_embed, c.trans_hidden, c.pose_hidden, c.trans_latent, c.pose_latent
    G = 3 if c.rnn == "gru" else 4  # gates, stacked [r, z, n] (GRU) or [i, f, g, o] (LSTM)
    inv_std, mean = 1.0 / model.feat_std, model.feat_mean

    def gates_cat(wt: Tensor, wp: Tensor, block: bool) -> Tensor:
        """Per gate, the translation rows then the pose rows; block-diagonal columns if block."""
        out = []
        for a, b in zip(wt.chunk(G, 0), wp.chunk(G, 0)):
            out.append(torch.block_diag(a, b) if block and a.dim() == 2 else torch.cat([a, b], 0))
        return torch.cat(out, 0)

    def swap_cols(w: Tensor, first: int) -> Tensor:  # input [other, own] -> [own..] order fix
        return torch.cat([w[:, first:], w[:, :first]], 1)

    W_emb = torch.block_diag(model.embed_t[0].weight, model.embed_p[0].weight)  # (Et+Ep, 135)
    b_emb = torch.cat([model.embed_t[0].bias, model.embed_p[0].bias])
    # encoders: enc_t sees [e_t, e_p] (the fused order), enc_p sees [e_p, e_t]
    enc_ih = gates_cat(model.enc_t.weight_ih_l0, swap_cols(model.enc_p.weight_ih_l0, Ep), block=False)
    enc_hh = gates_cat(model.enc_t.weight_hh_l0, model.enc_p.weight_hh_l0, block=True)
    enc_bih = gates_cat(model.enc_t.bias_ih_l0, model.enc_p.bias_ih_l0, block=False)
    enc_bhh = gates_cat(model.enc_t.bias_hh_l0, model.enc_p.bias_hh_l0, block=False)
    # the posterior heads -> [mu_t, mu_p, logvar_t / 2, logvar_p / 2] (their past-only columns)
    pt, pp = model.post_t, model.post_p
    W_post = torch.cat([torch.block_diag(pt.weight[:Zt, :Ht], pp.weight[:Zp, :Hp]),
                        0.5 * torch.block_diag(pt.weight[Zt:, :Ht], pp.weight[Zp:, :Hp])], 0)
    b_post = torch.cat([pt.bias[:Zt], pp.bias[:Zp], 0.5 * pt.bias[Zt:], 0.5 * pp.bias[Zp:]])
    # decoder inputs: dec_in_t sees [z_t, z_p] (the fused order), dec_in_p sees [z_p, z_t];
    # with decoder_sees_frame they go on with [e_t, e_p] and [e_p, e_t]
    Wp = model.dec_in_p[0].weight
    Wp = torch.cat([swap_cols(Wp[:, :Zt + Zp], Zp), swap_cols(Wp[:, Zt + Zp:], Ep)], 1) if c.decoder_sees_frame \
        else swap_cols(Wp, Zp)
    W_din = torch.cat([model.dec_in_t[0].weight, Wp], 0)
    b_din = torch.cat([model.dec_in_t[0].bias, model.dec_in_p[0].bias])
    dec_ih = gates_cat(model.dec_t.weight_ih_l0, model.dec_p.weight_ih_l0, block=True)
    dec_hh = gates_cat(model.dec_t.weight_hh_l0, model.dec_p.weight_hh_l0, block=True)
    dec_bih = gates_cat(model.dec_t.bias_ih_l0, model.dec_p.bias_ih_l0, block=False)
    dec_bhh = gates_cat(model.dec_t.bias_hh_l0, model.dec_p.bias_hh_l0, block=False)
    W_h = torch.block_diag(model.out_t[0].weight, model.out_p[0].weight)
    b_h = torch.cat([model.out_t[0].bias, model.out_p[0].bias])
    W_o = torch.block_diag(model.out_t[2].weight, model.out_p[2].weight)  # (135, Ht+Hp)
    b_o = torch.cat([model.out_t[2].bias, model.out_p[2].bias])
    assert W_emb.shape == (Et + Ep, TRANS_DIM + POSE_DIM) and W_o.shape[1] == Ht + Hp
    return {
        "W_emb": W_emb * inv_std, "b_emb": b_emb - W_emb @ (mean * inv_std),
        "enc": (enc_ih, enc_hh, enc_bih, enc_bhh), "W_post": W_post, "b_post": b_post,
        "W_din": W_din, "b_din": b_din, "dec": (dec_ih, dec_hh, dec_bih, dec_bhh),
        # the network output f in raw units, s f + m: what the residual pulls towards
        "W_h": W_h, "b_h": b_h, "W_o": model.feat_std[:, None] * W_o, "b_o": model.feat_std * b_o + mean,
        "forecast_coef": model.forecast_coef,  # the residual base's (a, b) (2, 135), or None
        "xy_mask": torch.zeros_like(mean).index_fill_(0, torch.tensor([0, 1]), 1.0),
    }


def init_state(model, batch: int, device=None) -> StepState:
    """The state before a rollout's first step: zero RNN states, the fused weights on ``device``."""
    device = device if device is not None else model.feat_mean.device
    c = model.config
    w = {k: (tuple(t.to(device) for t in v) if isinstance(v, tuple) else None if v is None else v.to(device))
         for k, v in fused_weights(model).items()}

    def zeros():
        z = torch.zeros(batch, c.trans_hidden + c.pose_hidden, device=device, dtype=model.feat_mean.dtype)
        return z if c.rnn == "gru" else (z, z.clone())

    return StepState(enc=zeros(), dec=zeros(), prev=None, weights=w)


def step(model, x_prev: Tensor, state: StepState, eps: Tensor | None = None) -> tuple[Tensor, StepState]:
    """x_prev (B, 135) -> x_next (B, 135), new state. eps (B, noise_dim) standard normal (drawn if
    None). The fed-back 6D is made orthonormal (``project_6d``)."""
    c = model.config
    w, prev, s_enc, s_dec, latent = state.weights, state.prev, state.enc, state.dec, state.latent
    cell = torch.gru_cell if c.rnn == "gru" else torch.lstm_cell
    xy = x_prev * w["xy_mask"]
    if c.trans_input == "velocity":  # displacement since the previous frame (0 at the first)
        r = x_prev - (xy if prev is None else prev[0])
    else:  # ... turned into the previous frame's heading
        h = features_heading(x_prev)
        if prev is not None and prev[3] is x_prev:  # our own last output: its representation is known
            r = prev[2]
        else:
            prev_xy, h_prev = (xy, h) if prev is None else prev[:2]
            r = rotate_features_z(x_prev - prev_xy, h_prev[:, 0], -h_prev[:, 1])
    e = F.silu(F.linear(r, w["W_emb"], w["b_emb"]))  # [e_t, e_p]
    if eps is None:
        eps = torch.randn(x_prev.shape[0], model.noise_dim, device=x_prev.device, dtype=x_prev.dtype)
    if c.posterior_sees_next:  # z from the prior; the encoder only serves the posterior
        if c.prior_process == "fitted":  # ... the fitted process, continued from its last z
            z_prev, e_prev = latent if latent is not None else (model.z_mean.expand_as(eps), torch.zeros_like(eps))
            z = latent_process_step(z_prev, e_prev, eps, *model.prior_process_params())
            latent = (z, eps)
        else:
            z = eps
    else:  # the paper: z from the posterior of the past
        s_enc = cell(e, s_enc, *w["enc"])
        mu, half_lv = F.linear(s_enc if c.rnn == "gru" else s_enc[0], w["W_post"], w["b_post"]).chunk(2, dim=-1)
        z = torch.addcmul(mu, torch.exp(half_lv), eps)
    d = F.silu(F.linear(torch.cat([z, e], -1) if c.decoder_sees_frame else z, w["W_din"], w["b_din"]))
    s_dec = cell(d, s_dec, *w["dec"])
    g = F.silu(F.linear(s_dec if c.rnn == "gru" else s_dec[0], w["W_h"], w["b_h"]))
    f = F.linear(g, w["W_o"], w["b_o"])  # the network output, raw units
    r_last = r if state.r_last is None else state.r_last
    r_last2 = r_last if state.r_last2 is None else state.r_last2
    r_next = torch.lerp(f, residual_base(r, r_last, r_last2, w["forecast_coef"]), c.alpha)  # Sec. 3.2
    if c.trans_input == "heading":
        # orthonormalise before turning (the two commute): the projected r_next is then
        # exactly the representation of x_next that the next step would compute
        r_next = project_6d(r_next)
        x_next = rotate_features_z(r_next, h[:, 0], h[:, 1]) + xy
        prev = (xy, h, r_next, x_next)
    else:
        x_next, prev = project_6d(r_next + xy), (xy,)  # integrate the displacement
    return x_next, StepState(enc=s_enc, dec=s_dec, prev=prev, weights=w, r_last=r, r_last2=r_last, latent=latent)


def project_6d(x: Tensor) -> Tensor:
    """(B, 135) with every joint's 6D made orthonormal (``normalize_6d``)."""
    B = x.shape[0]
    pose = normalize_6d(x[:, TRANS_DIM:].reshape(B, -1, 6)).reshape(B, -1)
    return torch.cat([x[:, :TRANS_DIM], pose], -1)
