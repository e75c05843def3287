"""A numpy generation loop for ``TwoStreamVRNN``: ``lab.generate.rollout``'s fast path where numba
is missing, and the loop that ``lab.models.vrnn_compiled`` compiles.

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

Where the time goes, and what keeps it down. At batch 1 a step is ~70 numpy calls and five
matmuls over ~0.7 MB of weights; each call costs a few microseconds, more inside the loop than
alone (the weights stream through the core's cache between calls). So the loop makes fewer
calls without changing a bit of the result: gates, silu and the 6D normalisation work in place;
one matmul gives the decoder state's output head and the next step's GRU state gates (each
output column is its own dot product, so the bits are those of two matmuls); the fitted
process's noise terms are taken for all steps at once; and at batch 1 the heading and its turn
are float32 scalars (``_heading_one``). Measured on 2026-12-18: the frames are bit-identical to
those of the loop before these changes (5 seeds, batch 1 and 3), which it beats 1.27x at batch 1
(the two interleaved in one process on the lab's Intel machine, median of 30 pairs).
"""

from __future__ import annotations

import math

import numpy as np
import torch
from threadpoolctl import ThreadpoolController

from ..motion import TRANS_DIM
from ..motion.gravity import Fall, lowest_joint_height
from .latent_process import latent_process_innovation, latent_process_next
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


def _silu_(v: np.ndarray) -> np.ndarray:
    """v / (1 + exp(-v)), in place (returns v)."""
    t = np.negative(v)
    np.exp(t, out=t)
    t += 1.0
    return np.divide(v, t, out=v)


def _linear(x: np.ndarray, w: np.ndarray, b: np.ndarray) -> np.ndarray:
    """x @ w + b with (in, out) transposed weights."""
    y = x @ w
    y += b
    return y


def _gru(x: np.ndarray, h: np.ndarray, w_ih: np.ndarray, w_hh: np.ndarray, b_ih: np.ndarray,
         b_hh: np.ndarray) -> np.ndarray:
    """``torch.gru_cell`` with (in, 3H) transposed weights, gates stacked [r, z, n]."""
    return _gru_gates(_linear(x, w_ih, b_ih), _linear(h, w_hh, b_hh), h)


def _gru_gates(gi: np.ndarray, gh: np.ndarray, h: np.ndarray) -> np.ndarray:
    """The GRU's new state from its input's gate terms gi = W_ih x + b_ih and its state's
    gh = W_hh h + b_hh, both (B, 3H)."""
    H = h.shape[1]
    rz = gi[:, :2 * H] + gh[:, :2 * H]  # the r and z gates: sigmoid, in place
    np.negative(rz, out=rz)
    np.exp(rz, out=rz)
    rz += 1.0
    np.divide(1.0, rz, out=rz)
    n = gh[:, 2 * H:] * rz[:, :H]
    n += gi[:, 2 * H:]
    np.tanh(n, out=n)
    h = h - n
    h *= rz[:, H:]
    h += n
    return h  # (h - n) z + n


def _heading(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(B, 135) features -> cos, sin (B, 1) of the root heading (``lab.models.common.features_heading``).

    With the root's columns a = x[3:6], b = x[6:9]: (hx, hy) = (a1 b2 - a2 b1 + a1, a2 b0 - a0 b2 - a0)
    (facing + the left axis turned a quarter), built from strided views so that it is a few
    array operations, not one per component.
    """
    h = x[:, 4:6] * x[:, 8:5:-2]  # (a1 b2, a2 b0)
    h -= x[:, 5:2:-2] * x[:, 7:9]  # - (a2 b1, a0 b2)
    h += x[:, 4:2:-1] * _PLUS_MINUS  # + (a1, -a0)
    _unit_(h, axis=1)
    return h[:, :1], h[:, 1:]


def _unit_(v: np.ndarray, axis: int) -> None:
    """v / max(|v|, 1e-8) along ``axis``, in place (float32, as ``torch.nn.functional.normalize``
    with eps 1e-8, which ``normalize_6d`` and ``heading_direction`` use)."""
    norm = np.add.reduce(v * v, axis=axis, keepdims=True)
    np.sqrt(norm, out=norm)
    np.maximum(norm, 1e-8, out=norm)
    v /= norm


_PLUS_MINUS = np.array([1.0, -1.0], dtype=np.float32)
_EPS = np.float32(1e-8)


# At batch 1 the heading and its turn are a handful of numbers: numpy's float32 scalars do the
# same IEEE single-precision operations as the array versions (one rounding each; the square
# root taken in double and rounded once, which is the correctly rounded single result), so
# the frames are bit for bit those of the batched code, in a tenth of the array calls.
def _heading_one(a0, a1, a2, b0, b1, b2):
    """The root's columns a, b (float32 scalars) -> cos, sin of its heading, as ``_heading``."""
    hx = (a1 * b2 - a2 * b1) + a1
    hy = (a2 * b0 - a0 * b2) - a0
    norm = max(np.float32(math.sqrt(hx * hx + hy * hy)), _EPS)
    return hx / norm, hy / norm


def _turn_one(r9, cos, sin, x0, y0) -> tuple:
    """A frame's first 9 representation features (pelvis step, height, the root's two columns;
    float32 scalars) -> its features: the step and the columns turned by the heading (cos, sin),
    the step added to the last pelvis position (x0, y0), as the batched code in ``run``."""
    u0, v0, z, u1, v1, w1, u2, v2, w2 = r9
    return ((cos * u0 - sin * v0) + x0, (sin * u0 + cos * v0) + y0, z,
            cos * u1 - sin * v1, sin * u1 + cos * v1, w1, cos * u2 - sin * v2, sin * u2 + cos * v2, w2)


def _normalize_6d_(r6: np.ndarray) -> None:
    """(B, J, 2, 3) 6D columns a, b -> orthonormal (``lab.models.common.normalize_6d``), in place."""
    a, b = r6[:, :, 0], r6[:, :, 1]
    _unit_(a, axis=2)
    b -= np.add.reduce(a * b, axis=2, keepdims=True) * a
    _unit_(b, axis=2)


_BLAS: ThreadpoolController | None = None


def one_blas_thread():
    """A context in which numpy's BLAS runs on one thread. The loop's matmuls are a few hundred
    multiply-adds per row: a second BLAS thread only adds its hand-offs, and where the machine's
    other cores are busy the threads wait on each other for a time slice at every call
    (``benchmarks/generation_speed.py`` measures the numpy loop both ways)."""
    global _BLAS
    if _BLAS is None:  # finds the BLAS libraries loaded (numpy's); done once
        _BLAS = ThreadpoolController()
    return _BLAS.limit(limits=1, user_api="blas")


class NumpyRollout:
    """Continue a ``TwoStreamVRNN`` rollout in numpy (float32) from a state ``step`` returned.

    ``x`` (B, 135) is the frame ``step`` just produced and ``state`` the state it returned with
    it; ``run(eps)`` then produces the next len(eps) frames, each fed back as the next input,
    exactly as repeated ``step`` calls would (to float rounding), and can be called again to go
    on. ``model`` must pass ``supports``. ``fall``: a ``lab.motion.gravity.Fall`` that has counted the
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
        # the decoder state feeds the output head now and the GRU's state gates next step: one
        # matmul for both (the same bits as two: each column is its own dot product)
        self.W_h_hh = np.ascontiguousarray(np.concatenate([self.W_h, self.dec[1]], 1))
        self.b_h_hh = np.concatenate([self.b_h, self.dec[3]])
        self.skip = arr(w["skip"]) if c.skip else None
        self.x, self.r, self.r_last = arr(x), arr(prev[2]).copy(), arr(r_in)
        self.r_last2 = self.r_last if r_in2 is None else arr(r_in2)
        self.r[:, 2] += self.x[:, 2] - arr(prev[3])[:, 2]  # a height lowered since (gravity) is r's too
        self.s_enc, self.s_dec = arr(s_enc), arr(s_dec)
        self.fall = fall
        self.floor = [0.0] * x.shape[0] if floor is None else [float(f) for f in floor]

    def run(self, eps: np.ndarray) -> np.ndarray:
        """eps (n, B, noise_dim) standard-normal noise -> the next n frames (n, B, 135)."""
        with one_blas_thread():
            return self._run(eps)

    def _run(self, eps: np.ndarray) -> np.ndarray:
        n, B = eps.shape[:2]
        out = np.empty((n, B, TRANS_DIM + 132), dtype=np.float32)
        x, r, r_last, r_last2, s_enc, s_dec = self.x, self.r, self.r_last, self.r_last2, self.s_enc, self.s_dec
        # (1 - alpha) as an array: numpy multiplies by an array faster than by a scalar, with equal rounding
        one_m = np.full(r.shape[1], np.float32(1.0) - self.alpha, dtype=np.float32)
        eps = eps.astype(np.float32, copy=False)
        change_last = r_last - r_last2  # the forecast's second difference reuses the step before's change
        if self.process is not None:  # the process's noise terms of all n steps at once (they need only eps)
            mean, phi, gain, theta = self.process
            innovation = latent_process_innovation(eps, np.concatenate([self.latent[1][None], eps[:-1]]), gain, theta)
            z = self.latent[0]
        w_ih, _, b_ih, b_hh = self.dec
        n_hidden = self.W_h.shape[1]
        gh = _linear(s_dec, self.dec[1], b_hh)  # the decoder GRU's state gates for the first step
        one = B == 1  # see _heading_one
        head = tuple(x[0, :9]) if one else None  # x's first 9 features (float32 scalars)
        with np.errstate(over="ignore"):  # exp(-v) overflows to inf for very negative v: silu -> -0, as in torch
            for j in range(n):
                cos, sin = _heading_one(*head[3:9]) if one else _heading(x)
                e = _silu_(_linear(r, self.W_emb, self.b_emb))
                if self.from_encoder:
                    s_enc = _gru(e, s_enc, *self.enc)
                    mu, half_lv = np.split(_linear(s_enc, self.W_post, self.b_post), 2, axis=1)
                    z = mu + np.exp(half_lv) * eps[j]
                elif self.process is not None:
                    z = latent_process_next(z, innovation[j], mean, phi)
                else:
                    z = eps[j]
                d = _silu_(_linear(np.concatenate([z, e], 1) if self.decoder_sees_frame else z, self.W_din, self.b_din))
                s_dec = _gru_gates(_linear(d, w_ih, b_ih), gh, s_dec)
                hidden_gh = _linear(s_dec, self.W_h_hh, self.b_h_hh)
                f = _linear(_silu_(hidden_gh[:, :n_hidden]), self.W_o, self.b_o)
                gh = hidden_gh[:, n_hidden:]
                if self.skip is not None:
                    f = f + self.skip * r
                # torch.lerp(start, end, w) for w >= 0.5 is end - (end - start)(1 - w): the same rounding
                change = r - r_last
                if self.residual == "alpha":
                    base = r
                elif self.forecast is not None:
                    base = change * self.forecast[0]
                    base += r
                    base += change_last * self.forecast[1]  # r + (r - r') a + (r' - r'') b
                else:
                    base = None
                    r_next = r + (change - (change - f) * one_m)
                    if self.alpha_features:  # these keep the "alpha" form
                        k = self.alpha_features
                        r_next[:, k] = r[:, k] - (r[:, k] - f[:, k]) * one_m[k]
                if base is not None:
                    r_next = base - f
                    r_next *= one_m
                    np.subtract(base, r_next, out=r_next)  # base - (base - f)(1 - alpha)
                _normalize_6d_(r_next[:, TRANS_DIM:].reshape(B, -1, 2, 3))
                x_next = out[j]
                x_next[...] = r_next
                # the pelvis's x, y and the root's two columns turn by the heading: (u, v) -> R(psi) (u, v)
                if one:
                    head = _turn_one(tuple(r_next[0, :9]), cos, sin, head[0], head[1])
                    x_next[0, :9] = head
                else:
                    u, v = r_next[:, :9].reshape(B, 3, 3)[:, :, 0], r_next[:, :9].reshape(B, 3, 3)[:, :, 1]
                    turned = x_next[:, :9].reshape(B, 3, 3)
                    np.subtract(cos * u, sin * v, out=turned[:, :, 0])
                    np.add(sin * u, cos * v, out=turned[:, :, 1])
                    x_next[:, :2] += x[:, :2]
                if self.fall is not None:
                    drop = self.fall([lowest_joint_height(row, fl) for row, fl in zip(x_next.tolist(), self.floor)])
                    if drop is not None:  # the pelvis height is feature 2 of x and of its representation r
                        x_next[:, 2] -= drop
                        r_next[:, 2] -= drop
                x, r_last2, r_last, r, change_last = x_next, r_last, r, r_next, change
        self.x, self.r, self.r_last, self.r_last2, self.s_enc, self.s_dec = x, r, r_last, r_last2, s_enc, s_dec
        if self.process is not None and n:
            self.latent = (z, eps[n - 1])
        return out
