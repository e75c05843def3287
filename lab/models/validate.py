"""One validation for every checkpoint the lab reads (``load_checkpoint``, ``load_pretrained``,
``load_pose_prior``, ``train(resume=...)``): a file that is not what it claims is one
``CheckpointError`` naming the file and the problem, before any weights are used.

What is checked, in order (each step guards the next):

1. the file loads with ``torch.load(..., weights_only=True)`` (no pickled code ever runs);
2. the required keys are there, with the right kinds of value;
3. every config field has its dataclass type (an ``int`` field gets an int, ...) and a sane
   size, and the config builds;
4. the model is first built on PyTorch's ``meta`` device (shapes, no memory), so an absurd
   config (``pose_hidden=200000``: 480 GB) is refused by its parameter count, not by the OOM
   killer;
5. the stored tensors have exactly the model's names and shapes, are finite, and the
   normalisation ``feat_std`` is positive;
6. the ``state_sha256`` stored by ``save_checkpoint`` matches the weights (bytes flipped in
   the file change it), and the shipped files match the sha256 recorded in
   ``lab/pretrained/README.md``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import re
from pathlib import Path

import torch

__all__ = ["CheckpointError", "MAX_PARAMETERS", "load_file", "config_from_dict", "drop_removed_fields", "build_checked",
           "state_sha256", "check_train_state", "check_shipped"]

# 50 M float32 parameters = 200 MB; the paper-scale C-model has 21 M.
MAX_PARAMETERS = 50_000_000
_MAX_WIDTH = 65_536  # any single int field (a width, a depth, a latent size)
_MAX_FPS = 1000.0


class CheckpointError(ValueError):
    """A checkpoint file that cannot be used: unreadable, wrong format, unknown class, bad config,
    weights that do not fit, are not finite or do not match their checksum."""

    def __init__(self, path, problem: str | None = None):
        # CheckpointError(path, problem) -> "path: problem"; CheckpointError(message) for errors
        # that concern no file (a model class that is not registered)
        self.path, self.problem = (None, str(path)) if problem is None else (str(path), problem)
        super().__init__(self.problem if problem is None else f"{path}: {problem}")


def load_file(path: Path, what: str = "lab checkpoint") -> dict:
    """``torch.load`` with ``weights_only=True``; every failure (truncated zip, pickled objects
    weights_only refuses, raw UnpicklingError, random bytes) becomes a CheckpointError."""
    if not path.exists():
        raise FileNotFoundError(f"checkpoint {path} not found")
    if path.is_dir():
        raise CheckpointError(path, "is a folder, not a checkpoint file")
    try:
        ck = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # noqa: BLE001 - whatever torch/pickle/zipfile raise, the message says which file
        raise CheckpointError(path, f"cannot be read as a {what} with weights_only=True "
                                    f"({type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''})") from None
    if not isinstance(ck, dict):
        raise CheckpointError(path, f"not a {what} (holds a {type(ck).__name__}, not a dict)")
    return ck


def require(path: Path, ck: dict, keys: dict[str, type | tuple[type, ...]]) -> None:
    """Each key present with a value of the given type(s)."""
    for key, kinds in keys.items():
        if key not in ck:
            raise CheckpointError(path, f"missing key {key!r} (a damaged or foreign file?)")
        if not isinstance(ck[key], kinds):
            raise CheckpointError(path, f"key {key!r} holds a {type(ck[key]).__name__}")


def config_from_dict(path: Path, config_class: type, raw) -> object:
    """``config_class(**raw)`` after checking every field's type and size (missing fields take
    their defaults, so older checkpoints still load; unknown ones are refused). A field the lab
    removed (``config_class.removed``: name -> the value its models now run as) is dropped if it
    holds that value and refused otherwise."""
    if not isinstance(raw, dict):
        raise CheckpointError(path, f"the model config is a {type(raw).__name__}, not a dict")
    raw = drop_removed_fields(path, config_class, raw)
    fields = {f.name: f for f in dataclasses.fields(config_class)}
    unknown = sorted(set(raw) - set(fields))
    if unknown:
        raise CheckpointError(path, f"unknown {config_class.__name__} fields {unknown}")
    for name, value in raw.items():
        default = fields[name].default
        problem = _field_problem(value, default)
        if problem:
            raise CheckpointError(path, f"{config_class.__name__}.{name} = {value!r}: {problem}")
    try:
        return config_class(**raw)
    except (TypeError, ValueError) as e:
        raise CheckpointError(path, f"invalid {config_class.__name__}: {e}") from None


def drop_removed_fields(path, config_class: type, raw: dict) -> dict:
    """``raw`` without the fields ``config_class.removed`` lists (name -> the one value the lab
    kept), each of which must hold that value: CheckpointError naming the file otherwise."""
    removed = getattr(config_class, "removed", {})
    for name in sorted(set(raw) & set(removed)):
        if raw[name] != removed[name] or type(raw[name]) is not type(removed[name]):
            raise CheckpointError(path, f"{config_class.__name__}.{name} = {raw[name]!r}: the lab removed this option "
                                  f"and runs only {name}={removed[name]!r} (docs/history/OPTIONS.md)")
    return {k: v for k, v in raw.items() if k not in removed}


def _field_problem(value, default) -> str | None:
    """Why ``value`` cannot stand where the dataclass default is ``default`` (None if it can)."""
    if isinstance(default, bool):
        return None if isinstance(value, bool) else "must be true or false"
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            return "must be an integer"
        return None if 0 <= value <= _MAX_WIDTH else f"must be in 0..{_MAX_WIDTH}"
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return "must be a number"
        return None if math.isfinite(value) else "must be finite"
    if isinstance(default, str):
        return None if isinstance(value, str) else "must be a string"
    return None  # a field without a plain default: the config's own checks decide


def build_checked(path: Path, cls: type, cfg, state) -> torch.nn.Module:
    """``cls(cfg)`` with ``state`` loaded, after checking the weights on a meta-device copy."""
    try:
        with torch.device("meta"):
            shape_model = cls(cfg)
    except Exception as e:  # noqa: BLE001 - a config the dataclass accepted but the layers do not
        raise CheckpointError(path, f"cannot build {cls.__name__}({cfg}): {e}") from None
    n = sum(p.numel() for p in shape_model.parameters())
    if n > MAX_PARAMETERS:
        raise CheckpointError(path, f"{cls.__name__}({cfg}) would have {n:,} parameters "
                                    f"(over {MAX_PARAMETERS:,}); refusing to allocate {4 * n / 1e9:.1f} GB")
    check_state(path, shape_model.state_dict(), state)
    model = cls(cfg)
    try:
        model.load_state_dict(state)
    except RuntimeError as e:  # pragma: no cover - check_state already compared names and shapes
        raise CheckpointError(path, f"weights do not fit {cls.__name__}: {e}") from None
    return model


def check_state(path: Path, expected: dict, state) -> None:
    """Names, shapes and finiteness of the stored tensors; ``feat_std`` positive."""
    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise CheckpointError(path, "state_dict is not a dict of tensors")
    missing, extra = sorted(set(expected) - set(state)), sorted(set(state) - set(expected))
    if missing or extra:
        raise CheckpointError(path, f"weights do not fit the config: missing {missing[:4]}, unexpected {extra[:4]}")
    for name, want in expected.items():
        got = state[name]
        if tuple(got.shape) != tuple(want.shape):
            raise CheckpointError(path, f"weight {name!r} has shape {tuple(got.shape)}; the config needs "
                                        f"{tuple(want.shape)}")
        if got.is_floating_point() and not torch.isfinite(got).all():
            raise CheckpointError(path, f"weight {name!r} contains NaN or inf")
    if "feat_std" in state and not (state["feat_std"] > 0).all():
        raise CheckpointError(path, "feat_std (the feature normalisation) has entries <= 0: "
                                    "every output would be NaN or inf")


def state_sha256(state: dict) -> str:
    """sha256 over the names, dtypes, shapes and bytes of ``state``'s tensors (sorted by name)."""
    h = hashlib.sha256()
    for name in sorted(state):
        t = state[name].detach().cpu().contiguous()
        h.update(f"{name}|{t.dtype}|{tuple(t.shape)}|".encode())
        h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes())
    return h.hexdigest()


def check_sha(path: Path, ck: dict, state: dict) -> None:
    """The stored ``state_sha256`` (written since this check exists) against the weights."""
    stored = ck.get("state_sha256")
    if stored is None:
        return  # an older checkpoint: the checks above are all there is
    if stored != state_sha256(state):
        raise CheckpointError(path, "the weights do not match their sha256 (the file was damaged "
                                    "or edited after it was written)")


def check_train_state(path: Path, ck: dict) -> None:
    """The training part: train_config (a dict with a sane fps), step, history."""
    tc = ck.get("train_config")
    if tc is not None:
        if not isinstance(tc, dict):
            raise CheckpointError(path, f"train_config is a {type(tc).__name__}, not a dict")
        fps = tc.get("fps", 30.0)
        if isinstance(fps, bool) or not isinstance(fps, (int, float)) or not 0 < fps <= _MAX_FPS:
            raise CheckpointError(path, f"train_config fps = {fps!r}; expected a number in (0, {_MAX_FPS:g}]")
    step = ck.get("step", 0)
    if isinstance(step, bool) or not isinstance(step, int) or step < 0:
        raise CheckpointError(path, f"step = {step!r}; expected an integer >= 0")
    hist = ck.get("history", {})
    if not isinstance(hist, dict) or not all(isinstance(v, list) for v in hist.values()):
        raise CheckpointError(path, "history is not a dict of lists")
    rng = ck.get("rng_state")
    if rng is not None and not (isinstance(rng, torch.Tensor) and rng.dtype == torch.uint8):
        raise CheckpointError(path, "rng_state is not a uint8 tensor")


def check_shipped(path: Path) -> None:
    """A shipped file's sha256 against the one ``train_shipped`` recorded in its README."""
    readme = path.parent / "README.md"
    m = re.search(rf"^## {re.escape(path.name)}\b.*?sha256 `([0-9a-f]{{64}})`", readme.read_text(), re.S | re.M) \
        if readme.exists() else None
    if m is None:
        raise CheckpointError(path, f"no sha256 recorded for it in {readme}")
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    if digest != m.group(1):
        raise CheckpointError(path, f"sha256 {digest[:12]}... differs from the {m.group(1)[:12]}... recorded in "
                                    f"{readme.name}: the shipped file is damaged (reinstall, or `make pretrained`)")
