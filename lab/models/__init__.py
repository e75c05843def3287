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
    model_config  dataclasses.asdict(model.config)      (plain values)
    state_dict    model.state_dict()                    (includes feat_mean/feat_std buffers)
    data_stats    {"feat_mean": [135 floats], "feat_std": [135 floats]}   (plain data copy)
    train_config  dataclasses.asdict(TrainConfig) or None
    step, history {name: [floats]}, optimizer (state dict or None), rng_state (uint8 tensor or None)
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import torch

from ..utils import atomic_path
from .common import MODEL_REGISTRY, ModelOutput, SequenceModel, register_model
from .pose_prior import PosePrior, PosePriorConfig, load_pose_prior, save_pose_prior
from .vrnn import TwoStreamVRNN, VRNNConfig

try:  # the evaluation engineer's baselines (Q, VQ, S) register themselves on import
    from . import baselines  # noqa: F401
except ImportError:  # pragma: no cover
    pass

__all__ = [
    "MODEL_REGISTRY", "ModelOutput", "SequenceModel", "register_model",
    "TwoStreamVRNN", "VRNNConfig", "PosePrior", "PosePriorConfig", "load_pose_prior", "save_pose_prior",
    "save_checkpoint", "load_checkpoint", "check_config", "load_pretrained", "PRETRAINED_DIR",
    "CheckpointError",
]

FORMAT = "perpetual-motion-lab/1"
PRETRAINED_DIR = Path(__file__).resolve().parents[1] / "pretrained"
PRETRAINED_MODEL = PRETRAINED_DIR / "vrnn_c_ares_gru.pt"


class CheckpointError(ValueError):
    """A checkpoint file that cannot be used: wrong format, unknown class, config mismatch."""


def save_checkpoint(path, model: SequenceModel, train_config=None, optimizer=None, step: int = 0,
                    history: dict | None = None, generator: torch.Generator | None = None) -> None:
    """Write ``model`` (and optionally the training state for resuming) to ``path``."""
    name = type(model).__name__
    if MODEL_REGISTRY.get(name) is not type(model):
        raise CheckpointError(f"{name} is not in lab.models.MODEL_REGISTRY; decorate it with @register_model")
    ck = {
        "format": FORMAT,
        "model_class": name,
        "model_config": dataclasses.asdict(model.config),
        "state_dict": {k: v.detach().cpu() for k, v in model.state_dict().items()},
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


def _read(path) -> dict:
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"checkpoint {path} not found")
    try:
        ck = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # corrupted file, or pickled objects that weights_only refuses
        raise CheckpointError(f"{path}: cannot be read as a lab checkpoint with weights_only=True ({e})") from e
    if not isinstance(ck, dict) or ck.get("format") != FORMAT:
        raise CheckpointError(f"{path}: not a lab checkpoint (format {ck.get('format') if isinstance(ck, dict) else type(ck)})")
    return ck


def check_config(ck: dict, model: SequenceModel) -> None:
    """Raise CheckpointError if the checkpoint ``ck`` was written for another class or config."""
    if ck.get("model_class") != type(model).__name__:
        raise CheckpointError(f"checkpoint holds a {ck.get('model_class')}, not a {type(model).__name__}")
    mine = dataclasses.asdict(model.config)
    theirs = ck["model_config"]
    diff = {k: (theirs.get(k), mine.get(k)) for k in set(mine) | set(theirs) if theirs.get(k) != mine.get(k)}
    if diff:
        lines = ", ".join(f"{k}: checkpoint {a!r} vs model {b!r}" for k, (a, b) in sorted(diff.items()))
        raise CheckpointError(f"checkpoint config does not match the model's ({lines})")


def load_checkpoint(path, config=None, device: str | torch.device = "cpu") -> SequenceModel:
    """Rebuild any registered model from a lab checkpoint, in eval mode on ``device``.

    ``config``: if given, the checkpoint's config must equal it (else CheckpointError).
    """
    ck = _read(path)
    cls = MODEL_REGISTRY.get(ck["model_class"])
    if cls is None:
        raise CheckpointError(f"{path}: unknown model class {ck['model_class']!r}; registered: {sorted(MODEL_REGISTRY)}")
    cfg = cls.config_class(**ck["model_config"])
    model = cls(cfg)
    if config is not None:
        if dataclasses.asdict(config) != ck["model_config"]:
            check_config(ck, cls(config))
    try:
        model.load_state_dict(ck["state_dict"])
    except RuntimeError as e:
        raise CheckpointError(f"{path}: weights do not fit {cls.__name__}({cfg}): {e}") from e
    model.checkpoint_info = {k: ck.get(k) for k in ("train_config", "step", "history")}
    return model.to(device).eval()


def load_pretrained(device: str | torch.device = "cpu") -> SequenceModel:
    """The shipped C-model (alpha-residual, GRU), trained by ``python -m lab.pretrained.train_shipped``."""
    if not PRETRAINED_MODEL.exists():
        raise FileNotFoundError(f"{PRETRAINED_MODEL} missing; run `make pretrained` to train it")
    return load_checkpoint(PRETRAINED_MODEL, device=device)
