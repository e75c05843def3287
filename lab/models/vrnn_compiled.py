"""A compiled generation loop for ``TwoStreamVRNN`` (numba): the fast path of ``lab.generate.rollout``.

The numpy loop (``lab.models.vrnn_numpy``) spends a step of the shipped model in ~70 numpy calls
of a few microseconds each around five small matmuls; the arithmetic itself is ~0.2 MFLOP. This
module compiles the same loop -- every step of every sample, gravity included -- into one
machine-code function with numba, so a step costs its arithmetic, not its calls. It is the
numpy loop written out element by element, in the same order of operations:

    per sample b and step i:  heading of x_i; e = silu(W_emb r + b); z from the encoder's GRU,
    the fitted prior process or eps; d = silu(W_din [z, e] + b); the decoder GRU; the output
    head; the residual; the 6D normalisation; the turn by the heading; gravity (``lab.motion.gravity``:
    the lowest joint by forward kinematics in double precision, then ``Fall``'s rule)

with the samples in blocks of ``BLOCK`` stepped together (they never meet: a block only shares
each weight row's trip through the cache, and a sample's numbers do not depend on its block). The numbers are float32 like the numpy
loop's, but not its bits: a matmul here sums each output in input order where OpenBLAS blocks
it, and exp and tanh are the C library's, not numpy's vectorised ones (both ~1 ulp apart). The
first frames agree with the numpy loop and the reference to float32 rounding, and over minutes
a rollout, which amplifies rounding like any chaotic system, departs from theirs while staying
in their distribution (``tests/test_generate.py`` checks both).

numba is imported only when this loop is first used (it is a large import); where it is
missing, ``available()`` says so and ``lab.generate`` falls back to the numpy loop. Compiled code
is cached in ``lab/models/__pycache__`` (numba's ``cache=True``), so only the first run on a
machine pays the compilation (~15 s on the lab's 2-core machine).
"""

from __future__ import annotations

import numpy as np

from ..motion.gravity import fk_link_table
from ..utils import numba_unavailable
from .latent_process import latent_process_innovation
from .vrnn_numpy import NumpyRollout, supports

__all__ = ["CompiledRollout", "available", "supports"]

_KERNEL = None


def available() -> str | None:
    """None if numba can be imported (the compiled kernels can run); otherwise why not."""
    return numba_unavailable()


# residual kinds of the kernel: r_next = base - (base - f)(1 - alpha) with base r ("alpha") or
# the linear forecast; or the velocity form r + (change - (change - f)(1 - alpha)) (lab.models.vrnn)
BASE_R, BASE_FORECAST, VELOCITY = 0, 1, 2
# where z comes from
Z_EPS, Z_PROCESS, Z_ENCODER = 0, 1, 2
# samples stepped together by the kernel: a block's activations stay in the L1 cache
BLOCK = 8


def _kernel():
    """The compiled loop (``vrnn_compiled_kernel.run``), imported on first use."""
    global _KERNEL
    if _KERNEL is None:
        reason = available()
        if reason is not None:
            raise RuntimeError(f"CompiledRollout: {reason}")
        from .vrnn_compiled_kernel import run

        _KERNEL = run
    return _KERNEL


class CompiledRollout(NumpyRollout):
    """``NumpyRollout``'s loop compiled (see the module docstring): the same constructor, state
    and ``run(eps)``; the frames equal the numpy loop's to float32 rounding on the first steps.

    ``block``: samples stepped together. Each weight row then travels through the cache once per
    block, not once per sample; a sample's numbers do not depend on the block.
    """

    block = BLOCK

    def __init__(self, model, x, state, fall=None, floor=None):
        super().__init__(model, x, state, fall, floor)
        self._kernel = _kernel()
        B = self.x.shape[0]
        D = self.x.shape[1]
        if self.residual == "alpha":
            self.residual_kind = BASE_R
        elif self.forecast is not None:
            self.residual_kind = BASE_FORECAST
        else:
            self.residual_kind = VELOCITY
        self.keep_alpha = np.zeros(D, np.bool_)
        self.keep_alpha[self.alpha_features] = True
        self.forecast_ab = (self.forecast if self.forecast is not None else np.zeros((2, D), np.float32))
        skip = np.zeros(D, np.float32) if self.skip is None else np.broadcast_to(self.skip, (D,))
        self.skip_d = np.array(skip, dtype=np.float32)  # a writable copy: numba compiles readonly arrays apart
        self.z_kind = Z_ENCODER if self.from_encoder else (Z_PROCESS if self.process is not None else Z_EPS)
        nz = model.noise_dim
        self.z = self.latent[0].copy() if self.process is not None else np.zeros((B, nz), np.float32)
        # own contiguous copies of the state, which the kernel updates in place
        self.x, self.r, self.r_last, self.r_last2 = (np.array(a, np.float32, order="C") for a in
                                                     (self.x, self.r, self.r_last, self.r_last2))
        self.s_enc, self.s_dec = np.array(self.s_enc, np.float32, order="C"), np.array(self.s_dec, np.float32, order="C")
        self.lower, self.upper, self.upper_root, self.upper_reach = fk_link_table()

    def run(self, eps: np.ndarray) -> np.ndarray:
        """eps (n, B, noise_dim) standard-normal noise -> the next n frames (n, B, 135)."""
        n, B = eps.shape[:2]
        eps = np.ascontiguousarray(eps, dtype=np.float32)
        out = np.empty((n, B, self.x.shape[1]), dtype=np.float32)
        if n == 0:
            return out
        if self.process is not None:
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
                     np.float32(self.alpha), self.residual_kind, self.keep_alpha, self.forecast_ab[0],
                     self.forecast_ab[1], self.skip_d, self.z_kind, bool(self.decoder_sees_frame), mean, phi,
                     fall is not None, np.asarray(self.floor, np.float64), self.lower, self.upper,
                     self.upper_root, self.upper_reach, float(air_m), int(hold), np.float32(dv), float(sink_m),
                     frames_up, speed, self.block)
        if fall is not None:
            fall.frames_up, fall.speed = frames_up, speed
            fall.active = bool(frames_up.any() or speed.any())
        if self.process is not None:
            self.latent = (self.z.copy(), eps[n - 1].copy())
        return out
