"""Trivial predictors: the yardsticks every learned model must beat (no parameters, no training).

    zero-velocity       x_{t+1} = x_t                                  (hold the last frame)
    constant-velocity   x_{t+1} = 2 x_t - x_{t-1}                      (keep the last step)
    linear              x_{t+1} = the least-squares line through the last ``LINEAR_FRAMES``
                        frames x_{t-k+1..t}, evaluated one frame on    (a smoothed velocity)

Each acts on the 135-D canonical features feature by feature (pelvis metres, 6D entries; the
6D is extrapolated linearly and made a rotation again by Gram-Schmidt where it is decoded,
``lab.motion.Motion.from_features``). Where fewer frames are given than a rule needs, it uses
what there is: from one frame, all three hold it (no velocity is known). Continued for minutes,
constant velocity and the line glide off: the pelvis keeps rising or sinking, which is the
point of having them in the tables.

``forward`` teacher-forces like ``SequenceModel.forward`` (for Table 2), ``continue_features``
generates like ``lab.generate.rollout_features`` (Tables 3-4, long rollouts).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from .common import ModelOutput

__all__ = ["EXTRAPOLATORS", "LINEAR_FRAMES", "Extrapolator"]

EXTRAPOLATORS = ("zero-velocity", "constant-velocity", "linear")
LINEAR_FRAMES = 8  # frames the line is fitted to (0.27 s at 30 fps: about a quarter of a stride)


@dataclass(frozen=True)
class ExtrapolatorConfig:
    rule: str = "zero-velocity"
    frames: int = LINEAR_FRAMES  # the line's window ("linear" only)


def _line_weights(k: int, ahead: Tensor) -> Tensor:
    """(N, k) weights w with sum_i w_{n,i} y_i = the least-squares line through y_1..y_k (at
    times 1..k) evaluated at time k + ahead_n. ``ahead`` (N,) float. k = 1: the last frame."""
    if k == 1:
        return torch.ones(len(ahead), 1, dtype=ahead.dtype)
    t = torch.arange(1, k + 1, dtype=ahead.dtype)
    tc = t - t.mean()
    slope = tc / (tc * tc).sum()  # sum_i slope_i y_i = the fitted slope
    at = (k + ahead)[:, None] - t.mean()
    return 1.0 / k + at * slope[None]


class Extrapolator(torch.nn.Module):
    """One of ``EXTRAPOLATORS`` with the interface the experiments use (``noise_dim`` 0)."""

    noise_dim = 0

    def __init__(self, rule: str, frames: int = LINEAR_FRAMES):
        super().__init__()
        if rule not in EXTRAPOLATORS:
            raise ValueError(f"Extrapolator: rule must be one of {EXTRAPOLATORS}, got {rule!r}")
        if frames < 2:
            raise ValueError(f"Extrapolator: a line needs frames >= 2, got {frames}")
        self.config = ExtrapolatorConfig(rule, frames)

    def _window(self) -> int:
        return {"zero-velocity": 1, "constant-velocity": 2, "linear": self.config.frames}[self.config.rule]

    def forward(self, x: Tensor, eps: Tensor | None = None) -> ModelOutput:
        """x (B, T, 135) -> predictions (B, T-1, 135) of x[:, 1:], each from the frames before it."""
        B, T, D = x.shape
        preds = []
        for t in range(1, T):  # predict frame t from x[:, :t]
            k = min(self._window(), t)
            w = _line_weights(k, torch.ones(1, dtype=x.dtype))[0]
            preds.append(torch.einsum("k,bkd->bd", w, x[:, t - k:t]))
        return ModelOutput(torch.stack(preds, 1))

    def predict(self, x: Tensor, eps: Tensor | None = None) -> Tensor:
        return self.forward(x).pred

    def continue_features(self, prefix: Tensor, n_frames: int) -> Tensor:
        """prefix (B, P, 135) -> (B, n_frames, 135): the rule carried on from the prefix's end."""
        k = min(self._window(), prefix.shape[1])
        w = _line_weights(k, torch.arange(1, n_frames + 1, dtype=prefix.dtype))  # (n, k)
        return torch.einsum("nk,bkd->bnd", w, prefix[:, -k:])

    def num_parameters(self) -> int:
        return 0
