"""The training loss of Sec. 3.3: L = L_rec + lambda_vp L_vp + lambda_KL L_KL.

- ``reconstruction_loss``: Eq. 3, frame-wise L1 plus lambda_ts (= 5) times the L1 of the
  time differences, for translation and pose.
- L_KL: ``lab.losses.kl.kl_loss`` per stream, averaged over the two streams (the paper's "average of
  the two KL terms"); default mode ``"charbonnier_sequence"`` (Eq. 7: Psi of each sequence's KL
  summed over time and dimensions, averaged over the batch). ``"charbonnier_mean"`` (Psi of the
  batch/time/dimension-averaged KL, the first author's later code) and ``"standard"`` are
  options. lambda_KL = 1, no annealing.
- L_vp: Eq. 4 with the lab's ``PosePrior`` (|encoder mean|^2 of the predicted body pose),
  lambda_vp = 1e-4.

Reduction. The paper writes |.| without saying how it is reduced. Eq. 7 sums the KL over time
and latent dimensions per sequence, so by default (``reduction="sum"``) the reconstruction and
pose-prior terms are also summed over time and feature dimensions per sequence and averaged
over the batch: every term is then "per sequence" and lambda_KL = 1 weighs them as in an ELBO.
``reduction="mean"`` averages over every element instead (pair it with
``kl_mode="charbonnier_mean"``, whose KL is per element too).

Units of the L1 (``rec_units``) -- the lab's one deviation from a literal reading, and why.
Summed L1 = the negative log-likelihood of a Laplace p(x | z) (up to a constant), whose scale
is set by the units the error is measured in. The paper does not state them.

- ``"raw"``: metres and 6D entries, i.e. a Laplace of scale 1 m / 1 unit of 6D per feature.
  The one-step errors are ~0.01 in those units, so this likelihood is ~100x too broad, and the
  ELBO's optimum is a *collapsed* posterior: passing the current pose to the decoder through
  z costs more nats of KL than it can ever save in L1, and the model does no better than
  extrapolating the velocity (notebook 05, section 3, trains both). Psi does not help, because
  Psi(s) ~ s - 1 for any KL worth having (its small gradient only acts once the KL per sequence
  is below about a nat, i.e. after collapse).
- ``"step"`` (the lab's default for training): each feature's error is divided by that
  feature's mean one-step change in the training windows (``step_scale``), i.e. a Laplace whose
  scale is the zero-velocity predictor's error. That trivial model then scores exactly 1 per
  element, the KL stays Eq. 7 with lambda_KL = 1, and the posterior carries information:
  the model learns. ``lab.train.train``
  computes the scale once from the training windows and passes it; ``total_loss`` called
  without one estimates it from the target windows themselves.

Shapes: pred, target (B, T, 135) raw features (metres, 6D); posteriors [(mu, logvar) (B, T, D)].
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from ..geometry.rotations import rot6d_to_matrix
from ..geometry.skeleton import FOOT_CONTACT, SMPL22, forward_kinematics
from ..geometry.skeleton_compiled import forward_kinematics_6d
from ..models.pose_prior import pose_prior_loss
from ..motion import TRANS_DIM
from .kl import KL_MODES, kl_loss

__all__ = ["LossConfig", "reconstruction_loss", "kl_term", "total_loss", "step_scale", "foot_contact_loss",
           "joint_loss", "joint_losses", "FOOT_JOINTS", "CONTACT_STEP_M"]

FOOT_JOINTS = tuple(FOOT_CONTACT)  # SMPL22 left/right ankle, left/right foot (ball)
CONTACT_STEP_M = 0.005  # a real foot that moves less than this per frame (horizontally) is planted


@dataclass
class LossConfig:
    lambda_ts: float = 5.0
    lambda_kl: float = 1.0
    lambda_vp: float = 1e-4
    kl_mode: str = "charbonnier_sequence"
    reduction: str = "sum"  # "sum" (per sequence, default) or "mean" (per element)
    rec_units: str = "step"  # "step" (errors / per-feature one-step scale) or "raw" (metres, 6D)

    def __post_init__(self):
        if self.kl_mode not in KL_MODES:
            raise ValueError(f"{type(self).__name__}.kl_mode must be one of {KL_MODES}, got {self.kl_mode!r}")
        if self.reduction not in ("sum", "mean"):
            raise ValueError(f"{type(self).__name__}.reduction must be 'sum' or 'mean', got {self.reduction!r}")
        if self.rec_units not in ("raw", "step"):
            raise ValueError(f"{type(self).__name__}.rec_units must be 'raw' or 'step', got {self.rec_units!r}")


def _l1(a: Tensor, reduction: str) -> Tensor:
    """|a| summed over time and features and averaged over the batch, or averaged overall."""
    a = a.abs()
    return a.sum(dim=tuple(range(1, a.dim()))).mean() if reduction == "sum" else a.mean()


def step_scale(windows: Tensor, floor_frac: float = 0.1) -> Tensor:
    """Per-feature scale of the one-step prediction error: mean |x_{t+1} - x_t| over (N, T, 135)
    training windows (raw units), floored at ``floor_frac`` x its median so that features that
    never move (locked joints) do not get an unbounded weight. Shape (135,).

    It is the error of the zero-velocity predictor (x_{t+1} = x_t), so in these units that
    trivial model scores 1 per element and a useful one scores below 1.
    """
    if windows.dim() != 3 or windows.shape[1] < 2:
        raise ValueError(f"step_scale expects (N, T>=2, D) windows, got {tuple(windows.shape)}")
    s = (windows[:, 1:] - windows[:, :-1]).abs().mean(dim=(0, 1))
    return s.clamp_min(floor_frac * s.median().item())


def reconstruction_loss(pred: Tensor, target: Tensor, lambda_ts: float = 5.0, reduction: str = "sum",
                        scale: Tensor | None = None) -> dict[str, Tensor]:
    """Eq. 3 for (B, T, 135) predictions and targets (the paper's T_hat_{2:i}, Theta_hat_{2:i}).

    Returns a dict with ``trans``, ``pose`` (frame-wise L1), ``trans_ts``, ``pose_ts`` (L1 of
    the frame-to-frame differences) and ``rec`` = trans + pose + lambda_ts (trans_ts + pose_ts).
    """
    if pred.shape != target.shape or pred.dim() != 3:
        raise ValueError(f"reconstruction_loss: pred {tuple(pred.shape)} and target {tuple(target.shape)} "
                         "must be equal (B, T, 135)")
    err = pred - target
    if scale is not None:  # per-feature Laplace scale (135,): errors in those units
        err = err / scale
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
    """L_KL: the mean over streams of ``lab.losses.kl.kl_loss(mu, logvar, mode)``; 0 if no streams."""
    if not posteriors:
        return torch.zeros(())
    return torch.stack([kl_loss(mu, lv, mode) for mu, lv in posteriors]).mean()


def total_loss(output, target: Tensor, config: LossConfig | None = None, pose_prior=None,
               scale: Tensor | None = None) -> dict[str, Tensor]:
    """The full loss for any ``SequenceModel``'s ``ModelOutput`` and target x[:, 1:].

    ``scale``: (135,) per-feature L1 scale for ``rec_units="step"`` (``step_scale`` of the
    training windows; ``lab.train.train`` passes it); None -> ``step_scale(target)``.

    ``pose_prior``: a ``PosePrior`` (eval mode) for L_vp, or None to skip it (then "vp" = 0).
    Returns a dict of scalar tensors: the Eq. 3 parts, ``rec``, ``kl``, ``vp`` and ``loss``.
    """

    c = config or LossConfig()
    if c.rec_units == "step" and scale is None:
        scale = step_scale(target)  # no training-set scale given: the target windows' own
    out = reconstruction_loss(output.pred, target, c.lambda_ts, c.reduction, scale if c.rec_units == "step" else None)
    out["kl"] = kl_term(output.posteriors, c.kl_mode).to(target.device)
    if pose_prior is not None and c.lambda_vp > 0:
        vp = pose_prior_loss(pose_prior, output.pred[..., TRANS_DIM:])  # (B, T)
        out["vp"] = vp.sum(1).mean() if c.reduction == "sum" else vp.mean()
    else:
        out["vp"] = torch.zeros((), device=target.device)
    out["loss"] = out["rec"] + c.lambda_kl * out["kl"] + c.lambda_vp * out["vp"]
    return out


def _feature_joints(x: Tensor, compiled: bool = False) -> Tensor:
    """(..., 135) features -> (..., 22, 3) SMPL22 joint positions (forward kinematics), metres;
    ``compiled``: by ``lab.geometry.skeleton_compiled`` (float32 on the CPU; equal to float32 rounding)."""

    r6 = x[..., TRANS_DIM:].unflatten(-1, (-1, 6))
    if compiled:
        return forward_kinematics_6d(SMPL22, r6, x[..., :TRANS_DIM])
    return forward_kinematics(SMPL22, rot6d_to_matrix(r6), x[..., :TRANS_DIM])


def foot_contact_loss(pred: Tensor, inputs: Tensor, real: Tensor, unit_m: float = 0.01,
                      reduction: str = "sum") -> Tensor:
    """Planted feet stay planted (the lab's contact term, ``TrainConfig.lambda_contact``).

    pred (B, T-1, 135) predictions of frames 2..T from ``inputs`` (B, T, 135) (what the model
    was fed: real frames, or its own rollout); real (B, T, 135) the real window. A foot joint j
    (``FOOT_JOINTS``) is *planted* at step t, c_{t,j} = 1, when the real foot moves less than
    ``CONTACT_STEP_M`` horizontally, c_{t,j} = [|p^real_{t+1,j} - p^real_{t,j}|_xy < 5 mm]. The
    loss is sum_{t,j} c_{t,j} |p^pred_{t+1,j} - p^in_{t,j}|_xy / ``unit_m``: how far the
    predicted foot slides from where the fed frame had it, in centimetres, summed per sequence
    (``reduction="sum"``) and averaged over the batch, or averaged over elements ("mean"). The
    labels carry no gradient.
    """
    f = list(FOOT_JOINTS)
    j_pred = _feature_joints(pred)[..., f, :]
    with torch.no_grad():
        j_in = _feature_joints(inputs[:, :-1])[..., f, :]
        pr = _feature_joints(real)[..., f, :2]
        planted = ((pr[:, 1:] - pr[:, :-1]).norm(dim=-1) < CONTACT_STEP_M).to(pred.dtype)  # (B, T-1, 4)
    slide = (j_pred[..., :2] - j_in[..., :2]).norm(dim=-1) / unit_m
    a = planted * slide
    return a.sum(dim=(1, 2)).mean() if reduction == "sum" else a.mean()


def joint_loss(pred: Tensor, target: Tensor, unit_m: float = 0.01, reduction: str = "sum") -> Tensor:
    """Every joint where the real one is (the lab's joint-position term, ``TrainConfig.lambda_joint``):
    pred, target (B, T-1, 135) predictions and their targets,

        L_joint = sum_t mean_j |J^pred_{t,j} - J^target_{t,j}| / ``unit_m``

    with J the 22 SMPL joints' positions (forward kinematics) and |.| the Euclidean norm, in
    centimetres, summed per sequence (``reduction="sum"``) and averaged over the batch, or averaged
    over elements ("mean"). Eq. 3 weighs each joint's 6D alike, whatever hangs below it; an error
    in the spine's rotation moves every joint above it, and the joint-position error of a
    forecast is what ``lab.eval.benchmark.one_step_errors`` scores.
    """
    return joint_losses([pred], target, unit_m, reduction)[0]


def joint_losses(preds: list[Tensor], target: Tensor, unit_m: float = 0.01, reduction: str = "sum",
                 compiled: bool = False) -> list[Tensor]:
    """``joint_loss`` of each of several predictions (B, T-1, 135) of one target -- the
    prediction and the forecast of ``TrainConfig.lambda_forecast`` -- with one forward-kinematics
    pass over the predictions stacked along the batch, and one over the target (apart, so that
    backward runs only where a gradient is wanted; the values are bit for bit those of separate
    calls: forward kinematics is frame by frame). ``compiled``: the forward kinematics of
    ``lab.geometry.skeleton_compiled`` (training's fast path)."""
    B = target.shape[0]
    joints = _feature_joints(torch.cat(preds) if len(preds) > 1 else preds[0], compiled)
    d = joints.unflatten(0, (len(preds), B)) - _feature_joints(target, compiled)
    err = torch.sqrt(d.pow(2).sum(-1) + 1e-12).mean(-1) / unit_m  # (P, B, T-1): the norm's gradient at 0 kept finite
    return list(err.sum(dim=2).mean(1) if reduction == "sum" else err.mean((1, 2)))
