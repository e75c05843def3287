"""Training any ``SequenceModel`` with teacher forcing (Sec. 3.3), nanoGPT style.

    clips  = lab.data.load_split("train", fps=30.0)          # list[Motion], world frame
    model  = TwoStreamVRNN(VRNNConfig())
    result = train(model, clips, TrainConfig(steps=2000))    # fits normalisation, trains
    save_checkpoint("m.pt", model, ...) / result.save("m.pt")

Data: each clip is taken into the paper's canonical frame (``lab.motion.canonical.canonicalize``),
turned into (T, 135) features, and its mirror image is added (augmentation). A batch is
``batch_size`` random sub-sequences of ``seq_len`` frames (clips drawn in proportion to their
length), optionally rotated about the vertical axis by a random angle (the model config's
``rotate_z``, a ``lab.motion.features.FeatureConfig`` choice; a
10-minute rollout turns to every heading, while 15 short clips cover only a few: without it
the root orientation leaves the training distribution).

The L1 of L_rec is measured in units of each feature's mean one-step change in the training
windows (``TrainConfig.rec_units="step"``, computed once per run; ``lab.losses`` explains why
raw units make the posterior collapse).

One step, as ``train`` runs it (each a public function, so a notebook can run one by hand):

    rec_scale = fit_statistics(model, clips, cfg)        # normalisation, L1 scale (own seeds)
    for step in range(cfg.steps):
        batch = draw_batch(model, clips, cfg, step, g)   # windows, own rollouts, noise
        parts, out = train_step(model, opt, batch, cfg, pose_prior, rec_scale)
                     # step_losses (forward, every term), backward, clip, optimiser step

Everything random (batches, rotations, the model's sampling noise) comes from one
``torch.Generator`` seeded with ``TrainConfig.seed`` and saved in checkpoints, so a run is
reproducible and a resumed run continues exactly as an uninterrupted one.

At scale: ``clips`` may be a ``lab.data.prepare.PreparedClips`` (a prepared AMASS or CMU folder,
windows read from a memory-mapped array) instead of a list, and a process started by torchrun
trains data-parallel with PyTorch's DistributedDataParallel (``lab.distributed`` says how the
global batch is shared); a single process without torchrun runs as it always has.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

import torch
from torch import Tensor
from tqdm.auto import tqdm

from . import distributed
from .data.prepare import PreparedClips, clip_features
from .generate import rollout_features
from .losses import (
    LossConfig,
    foot_contact_loss,
    joint_loss,
    joint_losses,
    reconstruction_loss,
    step_scale,
    total_loss,
)
from .losses.kl import kl_normal
from .models import CheckpointError, check_config, load_pose_prior, read_checkpoint, save_checkpoint
from .models.common import ModelOutput, heading_repr, integrate_heading_repr, rotate_features_z
from .models.validate import drop_removed_fields
from .motion import Motion
from .motion.features import FeatureConfig, floor_height_shift

__all__ = ["TrainConfig", "PRECISIONS", "TRAIN_PATHS", "TrainResult", "prepare_clips", "sample_batch",
           "refit_prior_process", "fit_statistics", "learning_rate", "Batch", "draw_batch", "step_losses", "train_step",
           "train", "TrainingDiverged",
           "own_rollout_targets"]


PRECISIONS = ("float32", "bfloat16")
TRAIN_PATHS = ("fast", "reference")
# Options the lab once had, each with the one value training now runs as: a checkpoint whose
# train_config recorded that value resumes (the field is dropped), any other is refused. Their
# last versions and what they measured: docs/history/OPTIONS.md.
REMOVED_OPTIONS = {"weight_decay": 0.0, "contact_labels": "real", "contact_windows": "all", "lambda_floor": 0.0}


class TrainingDiverged(FloatingPointError):
    """Raised when the loss or the gradient becomes NaN/inf."""


@dataclass
class TrainConfig(LossConfig):
    """Everything ``train`` does with a model: the loss's weights and modes (``LossConfig``'s
    fields, inherited: lambda_ts, lambda_kl, lambda_vp, kl_mode, reduction, rec_units), the
    optimiser, the batches and the lab's extra terms (the paper has none of them; why each
    exists: ``docs/PAPER_MAP.md``, Sec. 3.3). The model's own settings, its representation
    choices included (``lab.motion.features.FeatureConfig``), are its config's."""

    removed: ClassVar[dict] = REMOVED_OPTIONS  # read by train_config_from_dict

    steps: int = 2000
    batch_size: int = 32
    seq_len: int = 32  # frames per window (~1 s at 30 fps)
    lr: float = 1e-3
    lr_final: float = 1e-4  # cosine decay from lr to lr_final over ``steps``
    grad_clip: float = 10.0  # max global gradient norm: keeps a rare RNN gradient spike from throwing the weights
    seed: int = 0  # of the generator that draws batches, rotations and the model's noise
    mirror: bool = True  # add each clip's left/right mirror image
    fps: float = 30.0
    own_rollout: float = 0.0  # fraction of windows continued by the model's own rollout (``draw_batch``)
    own_rollout_ramp: float = 0.5  # that fraction ramps up from 0 over this fraction of the steps
    lambda_contact: float = 0.0  # weight of the foot-contact term (``lab.losses.foot_contact_loss``)
    lambda_forecast: float = 0.0  # weight of L_rec of the forecast from the past only (``model.predict``, eps = 0)
    lambda_joint: float = 0.0  # weight of the joint-position term (``lab.losses.joint_loss``)
    device: str = "cpu"
    precision: str = "float32"  # or "bfloat16": the forward pass and the loss under torch.autocast
    path: str = "fast"  # how a step is computed, not what: "fast" or "reference" (``step_losses``)

    def __post_init__(self):
        super().__post_init__()
        if self.precision not in PRECISIONS:
            raise ValueError(f"TrainConfig.precision must be one of {PRECISIONS}, got {self.precision!r}")
        if self.path not in TRAIN_PATHS:
            raise ValueError(f"TrainConfig.path must be one of {TRAIN_PATHS}, got {self.path!r}")

    def loss_config(self) -> LossConfig:
        return LossConfig(**{f.name: getattr(self, f.name) for f in dataclasses.fields(LossConfig)})


@dataclass
class TrainResult:
    model: torch.nn.Module
    config: TrainConfig
    history: dict[str, list[float]] = field(default_factory=dict)
    optimizer: torch.optim.Optimizer | None = None
    generator: torch.Generator | None = None
    step: int = 0

    def save(self, path) -> None:
        save_checkpoint(path, self.model, train_config=self.config, optimizer=self.optimizer,
                        step=self.step, history=self.history, generator=self.generator)


# ----------------------------------------------------------------------------------- data
def prepare_clips(motions: list[Motion], fps: float = 30.0, mirror: bool = True,
                  floor_height: bool = False) -> list[Tensor]:
    """Motions (any world frame) -> list of (T, 135) float32 canonical feature tensors.

    Each clip is resampled to ``fps``, canonicalised at its first frame, and (if ``mirror``)
    its left/right mirror image, canonicalised the same way, is appended. With ``floor_height``
    the pelvis z feature is the height above the world floor (z = 0) rather than relative to the
    first-frame pelvis (``lab.motion.features``; ``train`` passes its model's ``config.floor_height``).
    """
    out = []
    for m in motions:
        if not isinstance(m, Motion):
            raise TypeError(f"prepare_clips expects lab.motion.Motion clips, got {type(m).__name__}")
        feats, origin_z = clip_features(m, fps, mirror)  # the one conversion, shared with ``lab.data.prepare``
        for f, z in zip(feats, origin_z):
            f = torch.from_numpy(f)
            floor_height_shift(f, z, floor_height)
            out.append(f)
    return out


def _rotate_z(x: Tensor, angle: Tensor) -> Tensor:
    """Rotate (B, T, 135) features about the vertical axis by angle (B,) radians (the pelvis
    position and the root orientation turn; local joints do not)."""
    return rotate_features_z(x, torch.cos(angle)[:, None], torch.sin(angle)[:, None])


@torch.no_grad()
def refit_prior_process(model, clips: list[Tensor] | PreparedClips, cfg: TrainConfig) -> dict[str, Tensor]:
    """Fit ``model``'s generation prior (``prior_process="fitted"``, with its config's
    ``prior_timescale``) to its posterior's codes on 512 windows of ``clips`` (the prepared
    training clips, ``prepare_clips``), drawn as ``train`` draws them after its last step: a
    generator of its own (seed + 3), so the training one stays where a resumed run expects it.
    Returns the fitted parameters."""
    windows = sample_batch(clips, 512, cfg.seq_len, torch.Generator().manual_seed(cfg.seed + 3), model.config.rotate_z)
    return model.fit_prior_process(windows.to(next(model.parameters()).device))


def sample_batch(clips: list[Tensor] | PreparedClips, batch_size: int, seq_len: int, generator: torch.Generator,
                 rotate_z: bool = True, rows: slice | None = None) -> Tensor:
    """(batch_size, seq_len, 135) random sub-sequences; clips drawn in proportion to the number
    of windows they contain, starts uniform; each rotated about Z if ``rotate_z``.

    ``clips``: (T, 135) tensors, or a ``PreparedClips`` (only the drawn windows are read).
    ``rows``: build only these rows of the batch (a distributed rank's share; the draws are the
    whole batch's either way, so every rank's generator stays in step).
    """
    if isinstance(clips, PreparedClips):  # tens of thousands of clips: the counts are kept
        lens = clips.window_counts(seq_len)
    else:
        lens = torch.tensor([len(c) - seq_len + 1 for c in clips], dtype=torch.float64)
    if (lens <= 0).all():
        raise ValueError(f"no clip has {seq_len} frames (longest: {int(lens.max()) + seq_len - 1}); lower seq_len")
    w = lens.clamp_min(0)
    ci = torch.multinomial(w, batch_size, replacement=True, generator=generator)
    u = torch.rand(batch_size, generator=generator, dtype=torch.float64)
    ang = torch.rand(batch_size, generator=generator) * (2 * math.pi)
    if rows is not None:
        ci, u, ang = ci[rows], u[rows], ang[rows]
    if isinstance(clips, PreparedClips):
        batch = torch.stack([clips.window(i, int(uu * lens[i]), seq_len) for i, uu in zip(ci.tolist(), u)])
    else:
        starts = [(i, int(uu * lens[i])) for i, uu in zip(ci.tolist(), u)]
        batch = torch.stack([clips[i][s : s + seq_len] for i, s in starts])
    return _rotate_z(batch, ang) if rotate_z else batch


def own_rollout_targets(real: Tensor, inputs: Tensor) -> Tensor:
    """Targets for windows whose inputs are (partly) the model's own output: (B, T, 135) each.

    target_{t+1} = the real frame t+1 as seen from the input frame t: the real local joint
    rotations and pelvis height, the real step and heading change (``heading_repr``) applied
    at the input frame's position and heading. Where inputs are real, target_{t+1} = real_{t+1};
    where a generated body has drifted, it is asked for the real next pose and the real relative
    root motion rather than to jump back to the real path. Returns targets of frames 1..T-1,
    (B, T-1, 135).
    """
    return integrate_heading_repr(heading_repr(real)[:, 1:], inputs[:, :-1])


def _own_rollout_inputs(model, x: Tensor, n: int, g: torch.Generator) -> Tensor:
    """x (B, T, 135) with its first ``n`` windows continued by the model's own rollout after a
    real prefix of P frames (P uniform in 1..T // 2)."""

    T = x.shape[1]
    P = int(torch.randint(1, T // 2 + 1, (1,), generator=g))
    was_training = model.training
    model.eval()
    gen = rollout_features(model, x[:n, :P], T - P, g)
    model.train(was_training)
    own = torch.cat([x[:n, :P], gen.clone()], dim=1)  # clone: out of inference mode
    return torch.cat([own, x[n:]], dim=0)


def _own_fraction(cfg: TrainConfig, step: int) -> float:
    ramp = cfg.own_rollout_ramp * cfg.steps
    return cfg.own_rollout * (min(step / ramp, 1.0) if ramp > 0 else 1.0)


# ------------------------------------------------------------------------------ training
def learning_rate(cfg: TrainConfig, step: int) -> float:
    """The learning rate of step ``step``: cosine from ``cfg.lr`` down to ``cfg.lr_final`` over ``cfg.steps``."""
    t = min(step / max(cfg.steps, 1), 1.0)
    return cfg.lr_final + 0.5 * (cfg.lr - cfg.lr_final) * (1 + math.cos(math.pi * t))


# ---------------------------------------------------------------------------- one step
def fit_statistics(model, clips: list[Tensor] | PreparedClips, cfg: TrainConfig,
                   normalization: bool = True) -> Tensor | None:
    """What ``train`` fits from the data before its first step, each from 512 windows drawn by a
    generator of its own (seed + 1, seed + 2), so that the training generator stays untouched:

    - the model's normalisation (``model.fit_normalization``), on augmented windows: with
      the model's rotate_z the root orientation and the horizontal velocity spread over every heading,
      which the raw clips' statistics would not cover (skipped if not ``normalization``: a
      resumed run has its own);
    - returned: the per-feature scale of L_rec in "step" units (``lab.losses.step_scale``,
      (135,)), a fixed function of the data and the seed, so a resumed run recomputes the same;
      None if ``cfg.rec_units`` is not "step".

    Call it to score a model the way ``train`` will score it before training starts (notebook 05).
    """
    rotate_z = _features(model).rotate_z
    if normalization:
        windows = sample_batch(clips, 512, cfg.seq_len, torch.Generator().manual_seed(cfg.seed + 1), rotate_z)
        model.fit_normalization(list(windows))
    if cfg.rec_units != "step":
        return None
    return step_scale(sample_batch(clips, 512, cfg.seq_len, torch.Generator().manual_seed(cfg.seed + 2), rotate_z))


def _features(model) -> FeatureConfig:
    """``model``'s representation choices (its config is a ``FeatureConfig``); the defaults for
    ``model=None``, the L1 scale of an evaluation fitted before any model (``lab.runs.experiments``)."""
    return FeatureConfig() if model is None else model.config


@dataclass
class Batch:
    """One step's data. x (B, T, 135) the inputs: real windows, the first ``n_own`` of them
    continued by the model's own rollout; target (B, T-1, 135) what each input frame should be
    followed by (``own_rollout_targets``); real (B, T, 135) the real windows; eps (B, T-1,
    noise_dim) the step's noise, or None for a model without latents."""

    x: Tensor
    target: Tensor
    real: Tensor
    n_own: int
    eps: Tensor | None


def draw_batch(model, clips: list[Tensor] | PreparedClips, cfg: TrainConfig, step: int, generator: torch.Generator,
               device: str | torch.device = "cpu") -> Batch:
    """Step ``step``'s batch, drawn from ``generator`` as ``train`` draws it: the windows
    (``sample_batch``), the own-rollout windows (``TrainConfig.own_rollout``, ramped), the noise.
    Under torchrun, this rank's rows of the global batch (``lab.distributed``)."""
    ctx = distributed.context()
    rows = slice(0, cfg.batch_size) if ctx is None else ctx.rows(cfg.batch_size)
    x = sample_batch(clips, cfg.batch_size, cfg.seq_len, generator, model.config.rotate_z,
                     rows=None if ctx is None else rows).to(device)
    real, target = x, x[:, 1:]
    n_own = int(round(_own_fraction(cfg, step) * x.shape[0]))
    if n_own:
        g_own = generator if ctx is None else distributed.rank_generator(cfg.seed, step, ctx.rank)
        x = _own_rollout_inputs(model, x, n_own, g_own)
        target = own_rollout_targets(real, x)
    eps = None
    if model.noise_dim:  # the whole batch's noise, this rank's rows (all of it in one process)
        eps = torch.randn(cfg.batch_size, x.shape[1] - 1, model.noise_dim, generator=generator)[rows].to(device)
    return Batch(x, target, real, n_own, eps)


def step_losses(model, batch: Batch, cfg: TrainConfig, pose_prior=None, rec_scale: Tensor | None = None,
                net=None) -> tuple[dict[str, Tensor], ModelOutput]:
    """The forward pass and every loss term of ``cfg`` on one batch: ({"loss": the total, and
    each term}, the model's output). ``net``: the module to call (DDP's wrapper under torchrun;
    default ``model``). ``TrainConfig.path`` chooses how, not what, is computed."""
    net = model if net is None else net
    x, target, eps = batch.x, batch.target, batch.eps
    cpu = next(model.parameters()).device.type == "cpu"
    fast = cfg.path == "fast"
    joint_forecast = fast and cfg.lambda_forecast > 0 and getattr(model, "decodes_forecast", False)
    compiled_fk = fast and cpu and cfg.precision == "float32"
    autocast = (torch.autocast("cpu" if cpu else "cuda", dtype=torch.bfloat16) if cfg.precision == "bfloat16"
                else contextlib.nullcontext())
    with autocast:
        out = net(x, eps=eps, forecast=True) if joint_forecast else net(x, eps=eps)
        parts = total_loss(out, target, cfg.loss_config(), pose_prior, scale=rec_scale)
        if cfg.lambda_contact > 0:
            parts["contact"] = foot_contact_loss(out.pred, x, batch.real, reduction=cfg.reduction)
            parts["loss"] = parts["loss"] + cfg.lambda_contact * parts["contact"]
        if cfg.lambda_forecast > 0:  # the one-step forecast at the prior's mean (eps = 0)
            forecast = out.extras["forecast"] if joint_forecast else \
                model.predict(x, eps=torch.zeros_like(eps) if eps is not None else None)
        if cfg.lambda_joint > 0:  # the prediction's joint term, and the forecast's with it
            scored = [out.pred, forecast] if cfg.lambda_forecast > 0 else [out.pred]
            joint = joint_losses(scored, target, reduction=cfg.reduction, compiled=compiled_fk) if fast else \
                [joint_loss(p, target, reduction=cfg.reduction) for p in scored]
            parts["joint"] = joint[0]
            parts["loss"] = parts["loss"] + cfg.lambda_joint * parts["joint"]
        if cfg.lambda_forecast > 0:
            parts["forecast"] = reconstruction_loss(forecast, target, cfg.lambda_ts, cfg.reduction, rec_scale)["rec"]
            if cfg.lambda_joint > 0:
                parts["forecast"] = parts["forecast"] + cfg.lambda_joint * joint[1]
            parts["loss"] = parts["loss"] + cfg.lambda_forecast * parts["forecast"]
    return parts, out


def train_step(model, optimizer: torch.optim.Optimizer, batch: Batch, cfg: TrainConfig, pose_prior=None,
               rec_scale: Tensor | None = None, net=None, step: int = 0) -> tuple[dict[str, float], ModelOutput]:
    """One step of ``train``: forward and loss (``step_losses``), backward, gradient clipping
    (``cfg.grad_clip``), the optimiser's step. Returns ({each loss term, "grad_norm", and the raw
    KL of each stream "kl_raw_i" (nats per sequence)} as floats, the model's output).

    Raises TrainingDiverged (on every rank at once under torchrun) if the loss or the gradient
    norm is not finite; ``step`` only names the step in that message.
    """
    parts, out = step_losses(model, batch, cfg, pose_prior, rec_scale, net)
    loss = parts["loss"]
    finite = bool(torch.isfinite(loss))
    if distributed.context() is not None:  # every rank stops, or none (a lone rank's raise leaves the others waiting)
        finite = distributed.all_ranks(finite)
    if not finite:
        bad = {k: float(v.detach()) for k, v in parts.items()}
        raise TrainingDiverged(
            f"non-finite loss at step {step}: {bad}. Lower TrainConfig.lr (now {cfg.lr}) or grad_clip, or check "
            f"the data for NaN (any non-finite input: {not torch.isfinite(batch.x).all().item()})."
        )
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    gnorm = torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip)
    if not torch.isfinite(gnorm):
        raise TrainingDiverged(f"non-finite gradient norm at step {step} (loss {loss.item():.4g}); "
                               "lower the learning rate")
    optimizer.step()
    rec = {k: float(v.detach()) for k, v in parts.items()}
    rec["grad_norm"] = float(gnorm)
    for i, (mu, lv) in enumerate(out.posteriors):  # raw KL (nats per sequence) per stream
        rec[f"kl_raw_{i}"] = float(kl_normal(mu, lv).detach().sum((1, 2)).mean())
    return rec, out


def train(model, clips, config: TrainConfig | None = None, pose_prior=None, resume: str | Path | None = None,
          progress: bool = True, callback=None, until: int | None = None) -> TrainResult:
    """Train ``model`` (any ``SequenceModel``) on ``clips`` for ``config.steps`` steps.

    In a process started by torchrun (``lab.distributed.init_from_env`` called first) the
    ranks train one model data-parallel on shares of each global batch (``lab.distributed``);
    otherwise this is the single-process loop, unchanged.

    Args:
        clips: list of ``Motion`` (world frame; canonicalised and mirrored here), of already
            prepared (T, 135) canonical feature tensors (``prepare_clips`` with the model config's
            floor_height: tensors cannot say which they were made with), or a
            ``lab.data.prepare.PreparedClips`` (opened with this config's fps and mirror, and the
            model config's floor_height; checked).
        pose_prior: a ``PosePrior`` for L_vp; ``None`` with lambda_vp > 0 loads the shipped one.
        resume: a checkpoint written by ``save_checkpoint``/``TrainResult.save``; model weights,
            optimiser, generator state, step and history are restored and training continues
            to ``config.steps``. The checkpoint's model config must equal ``model.config``.
        callback: optional ``f(step, parts_dict)`` called after every step.
        until: stop after this many steps in total (the lr schedule still spans ``config.steps``);
            for interrupting a run that is later resumed.
    Returns:
        TrainResult with the model (trained in place, left in eval mode) and loss history.
    Raises:
        TrainingDiverged if the loss or gradient norm becomes non-finite.
    """

    cfg = config or TrainConfig()
    ctx = distributed.context()  # None: one process, as always
    device = torch.device(cfg.device) if ctx is None else ctx.device(cfg.device)
    if isinstance(clips, PreparedClips):
        _check_prepared(clips, cfg, model.config)
    else:
        if clips and isinstance(clips[0], Motion):
            clips = prepare_clips(clips, cfg.fps, cfg.mirror, model.config.floor_height)
        clips = [c.float() for c in clips]
    if not len(clips):
        raise ValueError("train: no clips")
    if ctx is not None and cfg.lambda_forecast > 0:
        raise ValueError("lambda_forecast > 0 is not supported in distributed training (its second forward "
                         "pass bypasses DistributedDataParallel); train it in one process")
    model.to(device)
    if pose_prior is None and cfg.lambda_vp > 0:
        pose_prior = load_pose_prior()
    if pose_prior is not None:
        pose_prior.to(device).eval()

    g = torch.Generator().manual_seed(cfg.seed)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    history: dict[str, list[float]] = {}
    step = 0
    if resume is not None:
        ck, _ = read_checkpoint(resume)  # validated like load_checkpoint: CheckpointError names the file
        check_config(ck, model, resume)
        model.load_state_dict(ck["state_dict"])
        try:
            if ck.get("optimizer") is not None:
                opt.load_state_dict(ck["optimizer"])
            if ck.get("rng_state") is not None:
                g.set_state(ck["rng_state"])
        except (ValueError, RuntimeError, KeyError, TypeError) as e:
            raise CheckpointError(resume, f"cannot restore the training state ({e})") from None
        history = {k: list(v) for k, v in ck.get("history", {}).items()}
        step = int(ck.get("step", 0))
    rec_scale = fit_statistics(model, clips, cfg, normalization=resume is None)
    if rec_scale is not None:
        rec_scale = rec_scale.to(device)
    if getattr(model.config, "prior_process", "white") == "fitted":
        # the model trains, and rolls its own windows out, with the N(0, I) prior; the process is
        # fitted after the loop. A checkpoint of a stopped run (``until``) carries its fit: reset
        # so that the resumed run draws as the uninterrupted one
        model.reset_prior_process()
    model.train()

    # the module whose forward trains: under torchrun, DDP (it broadcasts rank 0's weights and
    # buffers now, and averages the gradients in every backward)
    net = model if ctx is None else torch.nn.parallel.DistributedDataParallel(
        model, device_ids=[device.index] if device.type == "cuda" else None)
    end = cfg.steps if until is None else min(until, cfg.steps)
    quiet = not progress or (ctx is not None and not ctx.main)
    bar = tqdm(range(step, end), desc=f"train {type(model).__name__}", disable=quiet,
               initial=step, total=cfg.steps)
    for step in bar:
        for group in opt.param_groups:
            group["lr"] = learning_rate(cfg, step)
        batch = draw_batch(model, clips, cfg, step, g, device)
        rec, _ = train_step(model, opt, batch, cfg, pose_prior, rec_scale, net=net, step=step)
        if ctx is not None:  # the global batch's figures: the mean of the ranks' equal shares
            rec = distributed.mean_over_ranks(rec)
        for k, v in rec.items():
            history.setdefault(k, []).append(v)
        if step % 10 == 0:
            bar.set_postfix(loss=f"{rec['loss']:.3g}", rec=f"{rec['rec']:.3g}", kl=f"{rec['kl']:.3g}")
        if callback is not None and (ctx is None or ctx.main):
            callback(step, rec)
    model.eval()
    if getattr(model.config, "prior_process", "white") == "fitted":
        refit_prior_process(model, clips, cfg)
    # what load_checkpoint would attach, so rollout() of the in-memory model reads the same
    # fps as rollout() of its saved checkpoint
    model.checkpoint_info = {"train_config": dataclasses.asdict(cfg), "step": end, "history": history}
    return TrainResult(model, cfg, history, opt, g, end)


def _check_prepared(clips: PreparedClips, cfg: TrainConfig, features: FeatureConfig) -> None:
    """A prepared folder must have been opened with the settings the model trains with."""
    checks = (("fps", clips.fps, cfg.fps, "TrainConfig"), ("mirror", clips.mirror, cfg.mirror, "TrainConfig"),
              ("floor_height", clips.floor_height, features.floor_height, type(features).__name__))
    for name, have, want, where in checks:
        if have != want:
            raise ValueError(f"{clips.path}: opened with {name}={have!r}, but {where}.{name} is {want!r}"
                             + ("; prepare the folder again with --fps" if name == "fps" else ""))


def train_config_from_dict(d: dict, path="train_config") -> TrainConfig:
    """A checkpoint's train_config as a ``TrainConfig``: fields the lab removed are dropped if
    they hold the value it runs as (``REMOVED_OPTIONS``; CheckpointError naming ``path``
    otherwise), the representation choices that older checkpoints recorded here (now the model
    config's) are ignored."""
    d = drop_removed_fields(path, TrainConfig, d)
    names = {f.name for f in dataclasses.fields(TrainConfig)}
    return TrainConfig(**{k: v for k, v in d.items() if k in names})


__all__ += ["train_config_from_dict"]
