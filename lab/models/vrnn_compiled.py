"""The compiled generation loop of ``TwoStreamVRNN`` (numba): ``lab.generate.rollout``'s fast path.

``lab.models.vrnn_step.step`` is a few dozen torch operations on a (B, 135) frame; at small
batches each costs what torch's dispatch costs, not its arithmetic, and a ten-minute rollout is
18 000 steps. This module compiles every step of every sample -- gravity included -- into one
machine-code function (``vrnn_compiled_kernel.run``), from the state a first ``step`` made:

    per sample b and step i:  heading of x_i;  e = silu(W_emb r + b);  z from the encoder's GRU,
    the fitted prior process or eps;  d = silu(W_din [z, (e)] + b);  the decoder GRU;  the
    output head f;  r_{i+1} = base - (base - f)(1 - alpha) with base = r + a (r - r') +
    b (r' - r'') (``lab.models.common.residual_base``);  the 6D normalisation;  the turn by
    the heading;  gravity (``lab.motion.gravity``: the lowest joint by forward kinematics in
    double, then ``Fall``'s rule)

with the samples in blocks of ``BLOCK`` stepped together (they never meet: a block only shares
each weight row's trip through the cache, and a sample's numbers do not depend on its block).
The numbers are float32 like ``step``'s, but not its bits: a matmul here sums each output in
input order, and exp and tanh are the C library's. The first frames agree with ``step`` to
float32 rounding, and over minutes a rollout, which amplifies rounding like any chaotic system,
departs from its while staying in its distribution (``tests/test_generate.py`` checks both).

It runs the shipped model's family: ``rnn="gru"`` and ``trans_input="heading"`` (``supports``
says why any other is left to ``step``). numba is imported when the loop is first used (it is a
large import); compiled code is cached in ``lab/models/__pycache__`` (numba's ``cache=True``), so
only the first run on a machine compiles it.
"""

from __future__ import annotations

import numpy as np
import torch

from ..motion.gravity import Fall, fk_link_table
from .latent_process import latent_process_innovation
from .vrnn_step import StepState

__all__ = ["CompiledRollout", "supports", "BLOCK"]

# where z comes from
Z_EPS, Z_PROCESS, Z_ENCODER = 0, 1, 2
# samples stepped together by the kernel: a block's activations stay in the L1 cache
BLOCK = 8

_KERNEL = None


def supports(model) -> str | None:
    """None if ``CompiledRollout`` can run ``model``; otherwise why not (one line)."""
    if type(model).__name__ != "TwoStreamVRNN":
        return f"{type(model).__name__} has no compiled loop"
    for name, want in (("rnn", "gru"), ("trans_input", "heading")):
        if getattr(model.config, name) != want:
            return f"the compiled loop needs {name}={want!r} (this model has {getattr(model.config, name)!r})"
    return None


def _kernel():
    """The compiled loop (``vrnn_compiled_kernel.run``), imported on first use."""
    global _KERNEL
    if _KERNEL is None:
        from .vrnn_compiled_kernel import run

        _KERNEL = run
    return _KERNEL


def _array(t: torch.Tensor) -> np.ndarray:
    """A float32 C-contiguous copy (the kernel writes its state arrays in place)."""
    return np.array(t.detach().cpu().numpy(), dtype=np.float32, order="C")


def _transposed(t: torch.Tensor) -> np.ndarray:  # (out, in) weights -> (in, out), as the kernel reads them
    return np.ascontiguousarray(_array(t).T)


def _without_height(x: torch.Tensor) -> torch.Tensor:
    return torch.cat([x[:, :2], x[:, 3:]], 1)


class CompiledRollout:
    """Continue a ``TwoStreamVRNN`` rollout in compiled code (float32) from a state ``step`` returned.

    ``x`` (B, 135) is the frame ``step`` just produced and ``state`` the state it returned with
    it; ``run(eps)`` then produces the next len(eps) frames, each fed back as the next input, as
    repeated ``step`` calls would (to float rounding), and can be called again to go on.
    ``model`` must pass ``supports``. ``fall``: a ``lab.motion.gravity.Fall`` that has counted
    the frames so far, applied to every frame before it is fed back, with ``floor`` (B,) the
    floor's height in the model's feature space; None: no gravity.
    ``block``: samples stepped together (a sample's numbers do not depend on it).
    """

    block = BLOCK

    def __init__(self, model, x: torch.Tensor, state: StepState, fall: Fall | None = None, floor=None):
        reason = supports(model)
        if reason is not None:
            raise ValueError(f"CompiledRollout: {reason}")
        prev = state.prev
        if prev is None or not (prev[3] is x or torch.equal(_without_height(prev[3]), _without_height(x))):
            raise ValueError("CompiledRollout: x must be the frame step() returned with this state "
                             "(its height may differ)")
        c, w = model.config, state.weights
        B, nz = x.shape[0], model.noise_dim
        self.alpha, self.decoder_sees_frame = np.float32(c.alpha), c.decoder_sees_frame
        self.process = None  # the fitted prior process's parameters
        if not c.posterior_sees_next:
            self.z_kind = Z_ENCODER
        elif c.prior_process == "fitted":
            self.z_kind = Z_PROCESS
            self.process = [_array(t) for t in model.prior_process_params()]
            self.latent = ((_array(state.latent[0]), _array(state.latent[1])) if state.latent is not None else
                           (np.broadcast_to(self.process[0], (B, nz)).copy(), np.zeros((B, nz), np.float32)))
        else:
            self.z_kind = Z_EPS
        self.W_emb, self.b_emb = _transposed(w["W_emb"]), _array(w["b_emb"])
        self.enc = (_transposed(w["enc"][0]), _transposed(w["enc"][1]), _array(w["enc"][2]), _array(w["enc"][3]))
        self.W_post, self.b_post = _transposed(w["W_post"]), _array(w["b_post"])
        self.W_din, self.b_din = _transposed(w["W_din"]), _array(w["b_din"])
        self.dec = (_transposed(w["dec"][0]), _transposed(w["dec"][1]), _array(w["dec"][2]), _array(w["dec"][3]))
        coef = w["forecast_coef"]  # the residual base's (a, b), (2, 135); None: a = b = 0
        self.forecast = np.zeros((2, x.shape[1]), np.float32) if coef is None else _array(coef)
        self.W_o, self.b_o = _transposed(w["W_o"]), _array(w["b_o"])
        # the decoder state feeds the output head now and the GRU's state gates next step: one
        # matmul for both (the same bits as two: each column is its own dot product)
        self.W_h_hh = np.ascontiguousarray(np.concatenate([_transposed(w["W_h"]), self.dec[1]], 1))
        self.b_h_hh = np.concatenate([_array(w["b_h"]), self.dec[3]])
        # own contiguous copies of the state, which the kernel updates in place
        self.x, self.r = _array(x), _array(prev[2])
        self.r_last = _array(state.r_last)
        self.r_last2 = self.r_last.copy() if state.r_last2 is None else _array(state.r_last2)
        self.r[:, 2] += self.x[:, 2] - _array(prev[3])[:, 2]  # a height lowered since (gravity) is r's too
        self.s_enc, self.s_dec = _array(state.enc), _array(state.dec)
        self.z = self.latent[0].copy() if self.process is not None else np.zeros((B, nz), np.float32)
        self.fall = fall
        self.floor = np.zeros(B) if floor is None else np.asarray(floor, np.float64).reshape(B)
        self.lower, self.upper, self.upper_root, self.upper_reach = fk_link_table()
        self._kernel = _kernel()

    def run(self, eps: np.ndarray) -> np.ndarray:
        """eps (n, B, noise_dim) standard-normal noise -> the next n frames (n, B, 135)."""
        n, B = eps.shape[:2]
        eps = np.ascontiguousarray(eps, dtype=np.float32)
        out = np.empty((n, B, self.x.shape[1]), dtype=np.float32)
        if n == 0:
            return out
        if self.process is not None:  # the process's noise terms of all n steps at once (they need only eps)
            mean, phi, gain, theta = self.process
            innovation = np.ascontiguousarray(
                latent_process_innovation(eps, np.concatenate([self.latent[1][None], eps[:-1]]), gain, theta),
                dtype=np.float32)
        else:
            mean = phi = np.zeros(eps.shape[2], np.float32)
            innovation = eps
        fall = self.fall
        if fall is not None:
            frames_up, speed = np.array(fall.frames_up, np.int64), np.array(fall.speed, np.float32)
            air_m, hold, dv, sink_m = fall.air_m, fall.hold, fall.dv, fall.sink_m
        else:
            frames_up, speed = np.zeros(B, np.int64), np.zeros(B, np.float32)
            air_m, hold, dv, sink_m = 0.0, 0, np.float32(0.0), 0.0
        enc = self.enc
        self._kernel(out, eps, innovation, self.x, self.r, self.r_last, self.r_last2, self.s_enc, self.s_dec,
                     self.z, self.W_emb, self.b_emb, enc[0], enc[1], enc[2], enc[3], self.W_post, self.b_post,
                     self.W_din, self.b_din, *self.dec, self.W_h_hh, self.b_h_hh, self.W_o, self.b_o,
                     self.alpha, self.forecast[0], self.forecast[1], self.z_kind, bool(self.decoder_sees_frame),
                     mean, phi, fall is not None, self.floor, self.lower, self.upper,
                     self.upper_root, self.upper_reach, float(air_m), int(hold), np.float32(dv), float(sink_m),
                     frames_up, speed, self.block)
        if fall is not None:
            fall.frames_up, fall.speed = frames_up, speed
            fall.active = bool(frames_up.any() or speed.any())
        if self.process is not None:
            self.latent = (self.z.copy(), eps[n - 1].copy())
        return out
