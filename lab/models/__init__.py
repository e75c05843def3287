"""Sequence models of the lab, their registry, and checkpoints.

- ``TwoStreamVRNN`` / ``VRNNConfig``: the paper's C-model (``lab.models.vrnn``).
- ``PosePrior``: a VPoser-architecture pose VAE for the L_vp loss (``lab.models.pose_prior``).
- ``SequenceModel``, ``ModelOutput``: the interface every model implements (``lab.models.common``).
- ``MODEL_REGISTRY``: class name -> class, for ``load_checkpoint``. New models register with
  ``@register_model`` (``lab.models.baselines`` is imported here when it exists).
- ``save_checkpoint`` / ``load_checkpoint`` / ``load_pretrained``.

Checkpoint format (a dict, loadable with ``torch.load(..., weights_only=True)``)::

    format        "perpetual-motion-lab/1"
    model_class   registry name, e.g. "TwoStreamVRNN"
    model_config  dataclasses.asdict(model.config)      (plain values; floor_height and rotate_z,
                  the representation choices, are train_config's in older checkpoints and are moved
                  here on load)
    state_dict    model.state_dict()                    (includes feat_mean/feat_std buffers)
    state_sha256  lab.models.validate.state_sha256(state_dict)   (absent in older files)
    data_stats    {"feat_mean": [135 floats], "feat_std": [135 floats]}   (plain data copy)
    train_config  dataclasses.asdict(TrainConfig) or None
    step, history {name: [floats]}, optimizer (state dict or None), rng_state (uint8 tensor or None)
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import torch

from ..motion.features import FEATURE_FIELDS
from ..utils import atomic_path
from . import baselines, motion_vae  # noqa: E402, F401  (the other models register themselves on import)
from .common import MODEL_REGISTRY, ModelOutput, SequenceModel, register_model
from .motion_vae import MotionVAE, MotionVAEConfig
from .pose_prior import PosePrior, PosePriorConfig, load_pose_prior, save_pose_prior
from .validate import (
    CheckpointError,
    build_checked,
    check_sha,
    check_shipped,
    check_train_state,
    config_from_dict,
    load_file,
    require,
    state_sha256,
)
from .vrnn import TwoStreamVRNN, VRNNConfig

__all__ = [
    "MODEL_REGISTRY", "ModelOutput", "SequenceModel", "register_model",
    "TwoStreamVRNN", "VRNNConfig", "MotionVAE", "MotionVAEConfig", "PosePrior", "PosePriorConfig", "load_pose_prior",
    "save_pose_prior",
    "save_checkpoint", "load_checkpoint", "check_config", "load_pretrained", "PRETRAINED_DIR",
    "CheckpointError", "read_checkpoint",
]

FORMAT = "perpetual-motion-lab/1"
PRETRAINED_DIR = Path(__file__).resolve().parents[1] / "pretrained"
PRETRAINED_MODEL = PRETRAINED_DIR / "vrnn_c_ares_gru.pt"


def save_checkpoint(path, model: SequenceModel, train_config=None, optimizer=None, step: int = 0,
                    history: dict | None = None, generator: torch.Generator | None = None) -> None:
    """Write ``model`` (and optionally the training state for resuming) to ``path``, atomically,
    with the sha256 of its weights (``state_sha256``) so a damaged file is caught on load."""
    name = type(model).__name__
    if MODEL_REGISTRY.get(name) is not type(model):
        raise CheckpointError(f"{name} is not in lab.models.MODEL_REGISTRY; decorate it with @register_model")
    state = {k: v.detach().cpu() for k, v in model.state_dict().items()}
    ck = {
        "format": FORMAT,
        "model_class": name,
        "model_config": dataclasses.asdict(model.config),
        "state_dict": state,
        "state_sha256": state_sha256(state),
        "data_stats": {"feat_mean": model.feat_mean.tolist(), "feat_std": model.feat_std.tolist()},
        "train_config": dataclasses.asdict(train_config) if train_config is not None else None,
        "step": int(step),
        "history": {k: [float(x) for x in v] for k, v in (history or {}).items()},
        "optimizer": optimizer.state_dict() if optimizer is not None else None,
        "rng_state": generator.get_state() if generator is not None else None,
    }
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:  # `train --resume a.pt --out a.pt` must never lose a.pt
        torch.save(ck, tmp)


def read_checkpoint(path) -> tuple[dict, SequenceModel]:
    """Read and validate a lab checkpoint (see ``lab.models.validate``): the raw dict and the
    model rebuilt from it (train mode, CPU). Every problem is a CheckpointError naming the file."""
    path = Path(path)
    ck = load_file(path)
    if ck.get("format") != FORMAT:
        raise CheckpointError(path, f"not a lab checkpoint (format {ck.get('format')!r}, expected {FORMAT!r})")
    require(path, ck, {"model_class": str, "model_config": dict, "state_dict": dict})
    cls = MODEL_REGISTRY.get(ck["model_class"])
    if cls is None:
        raise CheckpointError(path, f"unknown model class {ck['model_class']!r}; registered: {sorted(MODEL_REGISTRY)}")
    check_train_state(path, ck)
    ck["model_config"] = _moved_feature_fields(ck)
    cfg = config_from_dict(path, cls.config_class, ck["model_config"])
    ck["model_config"] = dataclasses.asdict(cfg)  # as this lab reads it: removed options dropped, defaults filled
    model = build_checked(path, cls, cfg, ck["state_dict"])
    check_sha(path, ck, ck["state_dict"])
    return ck, model


def _moved_feature_fields(ck: dict) -> dict:
    """The checkpoint's model config, with the representation choices (``FEATURE_FIELDS``) that
    older checkpoints (the shipped one among them) recorded in their train_config moved in."""
    raw, tc = dict(ck["model_config"]), ck.get("train_config")
    if isinstance(tc, dict):
        raw.update({k: tc[k] for k in FEATURE_FIELDS if k in tc and k not in raw})
    return raw


def check_config(ck: dict, model: SequenceModel, path=None) -> None:
    """Raise CheckpointError if the checkpoint ``ck`` was written for another class or config."""
    where = f"{path}: " if path is not None else ""
    if ck.get("model_class") != type(model).__name__:
        raise CheckpointError(f"{where}checkpoint holds a {ck.get('model_class')}, not a {type(model).__name__}")
    mine = dataclasses.asdict(model.config)
    theirs = dataclasses.asdict(config_from_dict(Path(path or "checkpoint"), type(model.config), ck["model_config"]))
    diff = {k: (theirs.get(k), mine.get(k)) for k in set(mine) | set(theirs) if theirs.get(k) != mine.get(k)}
    if diff:
        lines = ", ".join(f"{k}: checkpoint {a!r} vs model {b!r}" for k, (a, b) in sorted(diff.items()))
        raise CheckpointError(f"{where}checkpoint config does not match the model's ({lines})")


def load_checkpoint(path, config=None, device: str | torch.device = "cpu") -> SequenceModel:
    """Rebuild any registered model from a lab checkpoint, in eval mode on ``device``.

    ``config``: if given, the checkpoint's config must equal it (else CheckpointError).
    Any damaged, foreign or implausible file raises CheckpointError naming it (``lab.models.validate``).
    """
    ck, model = read_checkpoint(path)
    if config is not None and dataclasses.asdict(config) != dataclasses.asdict(model.config):
        check_config(ck, type(model)(config), path)
    model.checkpoint_info = {k: ck.get(k) for k in ("train_config", "step", "history")}
    return model.to(device).eval()


def load_pretrained(device: str | torch.device = "cpu") -> SequenceModel:
    """The shipped C-model (GRU, alpha-residual about a fitted linear forecast), trained by
    ``python -m lab.pretrained.train_shipped``."""
    if not PRETRAINED_MODEL.exists():
        raise FileNotFoundError(f"{PRETRAINED_MODEL} missing; run `make pretrained` to train it")
    check_shipped(PRETRAINED_MODEL)  # the recorded sha256: a damaged file must not load silently
    return load_checkpoint(PRETRAINED_MODEL, device=device)
