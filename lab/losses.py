"""The training loss of Sec. 3.3: L = L_rec + lambda_vp L_vp + lambda_KL L_KL.

- ``reconstruction_loss``: Eq. 3, frame-wise L1 plus lambda_ts (= 5) times the L1 of the
  time differences, for translation and pose.
- L_KL: ``lab.kl.kl_loss`` per stream, averaged over the two streams (the paper's "average of
  the two KL terms"); default mode ``"charbonnier_sequence"`` (Eq. 7: Psi of each sequence's KL
  summed over time and dimensions, averaged over the batch). ``"charbonnier_mean"`` (Psi of the
  batch/time/dimension-averaged KL, the first author's later code) and ``"standard"`` are
  options. lambda_KL = 1, no annealing.
- L_vp: Eq. 4 with the lab's ``PosePrior`` (|encoder mean|^2 of the predicted body pose),
  lambda_vp = 1e-4.

Reduction. The paper writes |.| without saying how it is reduced. Eq. 7 sums the KL over time
and latent dimensions per sequence, so by default (``reduction="sum"``) the reconstruction and
pose-prior terms are also summed over time and feature dimensions per sequence and averaged
over the batch: every term is then "per sequence" and lambda_KL = 1 weighs them as in an ELBO
(a Laplace likelihood of unit scale). ``reduction="mean"`` averages over every element
instead (pair it with ``kl_mode="charbonnier_mean"``, whose KL is per element too).

Shapes: pred, target (B, T, 135) raw features (metres, 6D); posteriors [(mu, logvar) (B, T, D)].
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from .kl import KL_MODES, kl_loss
from .motion import TRANS_DIM

__all__ = ["LossConfig", "reconstruction_loss", "kl_term", "total_loss"]


@dataclass
class LossConfig:
    lambda_ts: float = 5.0
    lambda_kl: float = 1.0
    lambda_vp: float = 1e-4
    kl_mode: str = "charbonnier_sequence"
    reduction: str = "sum"  # "sum" (per sequence, default) or "mean" (per element)

    def __post_init__(self):
        if self.kl_mode not in KL_MODES:
            raise ValueError(f"LossConfig.kl_mode must be one of {KL_MODES}, got {self.kl_mode!r}")
        if self.reduction not in ("sum", "mean"):
            raise ValueError(f"LossConfig.reduction must be 'sum' or 'mean', got {self.reduction!r}")


def _l1(a: Tensor, reduction: str) -> Tensor:
    """|a| summed over time and features and averaged over the batch, or averaged overall."""
    a = a.abs()
    return a.sum(dim=tuple(range(1, a.dim()))).mean() if reduction == "sum" else a.mean()


def reconstruction_loss(pred: Tensor, target: Tensor, lambda_ts: float = 5.0, reduction: str = "sum") -> dict[str, Tensor]:
    """Eq. 3 for (B, T, 135) predictions and targets (the paper's T_hat_{2:i}, Theta_hat_{2:i}).

    Returns a dict with ``trans``, ``pose`` (frame-wise L1), ``trans_ts``, ``pose_ts`` (L1 of
    the frame-to-frame differences) and ``rec`` = trans + pose + lambda_ts (trans_ts + pose_ts).
    """
    if pred.shape != target.shape or pred.dim() != 3:
        raise ValueError(f"reconstruction_loss: pred {tuple(pred.shape)} and target {tuple(target.shape)} must be equal (B, T, 135)")
    err = pred - target
    d_err = err[:, 1:] - err[:, :-1]  # (p_{t+1} - p_t) - (x_{t+1} - x_t)
    out = {
        "trans": _l1(err[..., :TRANS_DIM], reduction),
        "pose": _l1(err[..., TRANS_DIM:], reduction),
        "trans_ts": _l1(d_err[..., :TRANS_DIM], reduction),
        "pose_ts": _l1(d_err[..., TRANS_DIM:], reduction),
    }
    out["rec"] = out["trans"] + out["pose"] + lambda_ts * (out["trans_ts"] + out["pose_ts"])
    return out


def kl_term(posteriors: list[tuple[Tensor, Tensor]], mode: str = "charbonnier_sequence") -> Tensor:
    """L_KL: the mean over streams of ``lab.kl.kl_loss(mu, logvar, mode)``; 0 if no streams."""
    if not posteriors:
        return torch.zeros(())
    return torch.stack([kl_loss(mu, lv, mode) for mu, lv in posteriors]).mean()


def total_loss(output, target: Tensor, config: LossConfig | None = None, pose_prior=None) -> dict[str, Tensor]:
    """The full loss for any ``SequenceModel``'s ``ModelOutput`` and target x[:, 1:].

    ``pose_prior``: a ``PosePrior`` (eval mode) for L_vp, or None to skip it (then "vp" = 0).
    Returns a dict of scalar tensors: the Eq. 3 parts, ``rec``, ``kl``, ``vp`` and ``loss``.
    """
    from .models.pose_prior import pose_prior_loss

    c = config or LossConfig()
    out = reconstruction_loss(output.pred, target, c.lambda_ts, c.reduction)
    out["kl"] = kl_term(output.posteriors, c.kl_mode).to(target.device)
    if pose_prior is not None and c.lambda_vp > 0:
        vp = pose_prior_loss(pose_prior, output.pred[..., TRANS_DIM:])  # (B, T)
        out["vp"] = vp.sum(1).mean() if c.reduction == "sum" else vp.mean()
    else:
        out["vp"] = torch.zeros((), device=target.device)
    out["loss"] = out["rec"] + c.lambda_kl * out["kl"] + c.lambda_vp * out["vp"]
    return out
