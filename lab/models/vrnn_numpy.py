"""A numpy generation loop for ``TwoStreamVRNN``: the fast path of ``lab.generate.rollout``.

``TwoStreamVRNN.step`` (the reference) is ~60 tensor ops on a (B, 135) frame. At batch 1 each
op is tiny and costs what torch's dispatch costs (~4 us on the lab's 2-core machine), so a
10-minute rollout (18 000 steps) spends most of its time dispatching. numpy's per-op cost on
arrays this small is ~1 us, and the matmuls (the same fused, block-diagonal weights
``TwoStreamVRNN._fused_weights`` builds, here transposed once) cost the same in both. This loop
runs the same computation as ``step`` on the model's own outputs -- the part of a rollout that
repeats -- from a state that ``step`` made:

    h_i      = heading of x_i (``features_heading``)           e_i = silu(W_emb r_i + b)
    z_{i+1}  = eps (N(0, I) prior), the fitted prior process driven by eps, or
               mu + exp(logvar/2) eps from the encoder GRU's head
    d_i      = silu(W_din [z_{i+1}, (e_i)] + b)                 g_i = GRU_dec(d_i, g_{i-1})
    out_i    = W_o silu(W_h g_i + b) + b                        (raw units; see ``step``)
    r_{i+1}  = the alpha-residual of ``config.residual``, its 6D orthonormalised
    x_{i+1}  = r_{i+1} turned by h_i, plus x_i's x, y          (r_{i+1} is x_{i+1}'s representation)

It covers the configurations with ``rnn="gru"``, ``trans_input="heading"``, ``height="pelvis"``
and ``project_6d`` (the shipped model's family, with any residual, prior and decoder input);
``supports`` says why any other is left to ``step``. The numbers agree with ``step`` to float32
rounding (different summation orders in the matmuls), and the shipped model does not amplify
that: from 8 benchmark seeds the two loops' pelvis paths were within 5 mm after 10 minutes, with
the same plausibility verdicts. The tests compare the first frames to 1e-5 and a minute of the
shipped model to 1 cm (``tests/test_generate.py``).
"""

from __future__ import annotations

import numpy as np
import torch

from ..gravity import Fall, lowest_joint_height
from ..motion import TRANS_DIM
from .latent_process import latent_process_step
from .vrnn import ALPHA_FEATURES, EXTRAPOLATED_FEATURES

__all__ = ["NumpyRollout", "supports"]


def supports(model) -> str | None:
    """None if ``NumpyRollout`` can run ``model``; otherwise why not (one line)."""
    c = getattr(model, "config", None)
    if type(model).__name__ != "TwoStreamVRNN":
        return f"{type(model).__name__} has no numpy path"
    for name, want in (("rnn", "gru"), ("trans_input", "heading"), ("height", "pelvis"), ("project_6d", True)):
        if getattr(c, name) != want:
            return f"the numpy path needs {name}={want!r} (this model has {getattr(c, name)!r})"
    return None


def _without_height(x: torch.Tensor) -> torch.Tensor:
    return torch.cat([x[:, :2], x[:, 3:]], 1)


def _sigmoid(v: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-v))


def _silu(v: np.ndarray) -> np.ndarray:
    return v / (1.0 + np.exp(-v))


def _gru(x: np.ndarray, h: np.ndarray, w_ih: np.ndarray, w_hh: np.ndarray, b_ih: np.ndarray,
         b_hh: np.ndarray) -> np.ndarray:
    """``torch.gru_cell`` with (in, 3H) transposed weights, gates stacked [r, z, n]."""
    gi = x @ w_ih + b_ih
    gh = h @ w_hh + b_hh
    H = h.shape[1]
    r = _sigmoid(gi[:, :H] + gh[:, :H])
    z = _sigmoid(gi[:, H:2 * H] + gh[:, H:2 * H])
    n = np.tanh(gi[:, 2 * H:] + r * gh[:, 2 * H:])
    return (h - n) * z + n


def _heading(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(B, 135) features -> cos, sin (B,) of the root heading (``lab.models.common.features_heading``)."""
    a, b = x[:, 3:6], x[:, 6:9]
    hx = (a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]) + a[:, 1]  # facing_x + left_y
    hy = (a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]) - a[:, 0]  # facing_y - left_x
    norm = np.maximum(np.sqrt(hx * hx + hy * hy), 1e-8)
    return hx / norm, hy / norm


def _normalize_6d(r6: np.ndarray) -> np.ndarray:
    """(B, J, 6) -> orthonormal 6D (``lab.models.common.normalize_6d``)."""
    a = r6[..., :3]
    a = a / np.maximum(np.sqrt((a * a).sum(-1, keepdims=True)), 1e-8)
    b = r6[..., 3:]
    b = b - (a * b).sum(-1, keepdims=True) * a
    b = b / np.maximum(np.sqrt((b * b).sum(-1, keepdims=True)), 1e-8)
    return np.concatenate([a, b], -1)


class NumpyRollout:
    """Continue a ``TwoStreamVRNN`` rollout in numpy (float32) from a state ``step`` returned.

    ``x`` (B, 135) is the frame ``step`` just produced and ``state`` the state it returned with
    it; ``run(eps)`` then produces the next len(eps) frames, each fed back as the next input,
    exactly as repeated ``step`` calls would (to float rounding), and can be called again to go
    on. ``model`` must pass ``supports``. ``fall``: a ``lab.gravity.Fall`` that has counted the
    frames so far, applied to every frame before it is fed back, with ``floor`` (B,) the floor's
    height in the model's feature space; None: no gravity.
    """

    def __init__(self, model, x: torch.Tensor, state, fall: Fall | None = None, floor=None):
        reason = supports(model)
        if reason is not None:
            raise ValueError(f"NumpyRollout: {reason}")
        s_enc, s_dec, prev, w, r_in, latent, r_in2 = state
        if prev is None or not (prev[3] is x or torch.equal(_without_height(prev[3]), _without_height(x))):
            raise ValueError("NumpyRollout: x must be the frame step() returned with this state (its height may differ)")
        c = model.config

        def arr(t):
            return np.ascontiguousarray(t.detach().cpu().numpy(), dtype=np.float32)

        self.alpha = np.float32(c.alpha)
        self.residual = c.residual
        self.alpha_features = list(ALPHA_FEATURES[c.residual])  # used by the residuals other than "alpha"
        self.from_encoder = not (c.posterior_sees_next and not c.learned_prior)
        self.decoder_sees_frame = c.decoder_sees_frame
        self.process = None  # the fitted prior process's parameters and its last (z, eps)
        if not self.from_encoder and c.prior_process == "fitted":
            self.process = [arr(t) for t in model.prior_process_params()]
            nz = model.noise_dim
            self.latent = ((arr(latent[0]), arr(latent[1])) if latent is not None else
                           (np.broadcast_to(self.process[0], (x.shape[0], nz)).copy(),
                            np.zeros((x.shape[0], nz), np.float32)))

        def tr(t):
            return np.ascontiguousarray(arr(t).T)

        self.W_emb, self.b_emb = tr(w["W_emb"]), arr(w["b_emb"])
        self.enc = (tr(w["enc"][0]), tr(w["enc"][1]), arr(w["enc"][2]), arr(w["enc"][3]))
        self.W_post, self.b_post = tr(w["W_post"]), arr(w["b_post"])
        self.W_din, self.b_din = tr(w["W_din"]), arr(w["b_din"])
        self.dec = (tr(w["dec"][0]), tr(w["dec"][1]), arr(w["dec"][2]), arr(w["dec"][3]))
        self.forecast = arr(w["forecast_coef"]) if c.residual in EXTRAPOLATED_FEATURES else None  # (a, b)
        self.W_h, self.b_h, self.W_o, self.b_o = tr(w["W_h"]), arr(w["b_h"]), tr(w["W_o"]), arr(w["b_o"])
        self.skip = arr(w["skip"]) if c.skip else None
        self.x, self.r, self.r_last = arr(x), arr(prev[2]).copy(), arr(r_in)
        self.r_last2 = self.r_last if r_in2 is None else arr(r_in2)
        self.r[:, 2] += self.x[:, 2] - arr(prev[3])[:, 2]  # a height lowered since (gravity) is r's too
        self.s_enc, self.s_dec = arr(s_enc), arr(s_dec)
        self.fall = fall
        self.floor = [0.0] * x.shape[0] if floor is None else [float(f) for f in floor]

    def run(self, eps: np.ndarray) -> np.ndarray:
        """eps (n, B, noise_dim) standard-normal noise -> the next n frames (n, B, 135)."""
        n, B = eps.shape[:2]
        out = np.empty((n, B, TRANS_DIM + 132), dtype=np.float32)
        x, r, r_last, r_last2, s_enc, s_dec = self.x, self.r, self.r_last, self.r_last2, self.s_enc, self.s_dec
        one_m = np.float32(1.0) - self.alpha
        eps = eps.astype(np.float32, copy=False)
        with np.errstate(over="ignore"):  # exp(-v) overflows to inf for very negative v: silu -> -0, as in torch
            for j in range(n):
                cos, sin = _heading(x)
                e = _silu(r @ self.W_emb + self.b_emb)
                if self.from_encoder:
                    s_enc = _gru(e, s_enc, *self.enc)
                    mu, half_lv = np.split(s_enc @ self.W_post + self.b_post, 2, axis=1)
                    z = mu + np.exp(half_lv) * eps[j]
                elif self.process is not None:
                    z = latent_process_step(*self.latent, eps[j], *self.process)
                    self.latent = (z, eps[j])
                else:
                    z = eps[j]
                d = _silu((np.concatenate([z, e], 1) if self.decoder_sees_frame else z) @ self.W_din + self.b_din)
                s_dec = _gru(d, s_dec, *self.dec)
                f = _silu(s_dec @ self.W_h + self.b_h) @ self.W_o + self.b_o
                if self.skip is not None:
                    f = f + self.skip * r
                # torch.lerp(start, end, w) for w >= 0.5 is end - (end - start)(1 - w): the same rounding
                if self.residual == "alpha":
                    r_next = r - (r - f) * one_m
                elif self.forecast is not None:
                    base = r + (r - r_last) * self.forecast[0] + (r_last - r_last2) * self.forecast[1]
                    r_next = base - (base - f) * one_m
                else:
                    r_next = r + ((r - r_last) - ((r - r_last) - f) * one_m)
                    if self.alpha_features:  # these keep the "alpha" form
                        k = self.alpha_features
                        r_next[:, k] = r[:, k] - (r[:, k] - f[:, k]) * one_m
                r_next[:, TRANS_DIM:] = _normalize_6d(r_next[:, TRANS_DIM:].reshape(B, -1, 6)).reshape(B, -1)
                x_next = r_next.copy()
                for i in (0, 3, 6):  # pelvis x, y and the root's two columns turn by the heading
                    u, v = r_next[:, i], r_next[:, i + 1]
                    x_next[:, i] = cos * u - sin * v
                    x_next[:, i + 1] = sin * u + cos * v
                x_next[:, :2] += x[:, :2]
                if self.fall is not None:
                    drop = self.fall([lowest_joint_height(row, fl) for row, fl in zip(x_next.tolist(), self.floor)])
                    if drop is not None:  # the pelvis height is feature 2 of x and of its representation r
                        x_next[:, 2] -= drop
                        r_next[:, 2] -= drop
                out[j] = x_next
                x, r_last2, r_last, r = x_next, r_last, r, r_next
        self.x, self.r, self.r_last, self.r_last2, self.s_enc, self.s_dec = x, r, r_last, r_last2, s_enc, s_dec
        return out
