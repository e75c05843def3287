"""Autoregressive generation ("perpetual motion") with any ``SequenceModel`` (Sec. 3.3).

``rollout`` takes a seed (one frame or a prefix) in any world frame, takes it into the
canonical frame of its first frame, warms the model up on the prefix, then feeds each output
back as the next input. For the paper's VRNN, z is drawn from the *inference posterior* computed
on the model's own previous outputs (there is no separate prior). All samples run as one batch,
under ``torch.inference_mode``; the result goes back to the seed's original world frame.

Two loops run a rollout (``generation_path`` says which one a call gets): the *reference*, the
model's own ``step`` in torch, and, for the shipped model's family, the *compiled* loop of
``lab.models.vrnn_compiled`` -- the same computation in machine code, the fastest at small
batches (``benchmarks/generation_speed.py`` measures both). They agree to float32 rounding on the
first frames (``tests/test_generate.py``). ``rollout`` takes the compiled loop where it runs and
the batch is small (``path="auto"``); ``rollout_features``, which training's own-rollout windows
call, keeps the reference unless asked, so training does not depend on it.

``rollout`` also applies ``lab.motion.gravity.GRAVITY`` to every generated frame before it is fed back
(a body cannot hover for longer than a real jump, nor sink into the floor); ``gravity=None``
gives the model's raw output. ``rollout_features`` applies it only when given one.
"""

from __future__ import annotations

import numbers

import numpy as np
import torch
from tqdm.auto import tqdm

from .models.common import lowest_joint_drop
from .models.vrnn_compiled import CompiledRollout, supports
from .motion import Motion
from .motion.canonical import canonicalize
from .motion.features import floor_height_shift
from .motion.gravity import GRAVITY, Fall, Gravity

__all__ = ["check_seed", "generation_path", "model_fps", "rollout", "rollout_features", "sample_seed", "seed_features",
           "to_world", "PATHS"]

_ROTATION_TOL = 1e-3  # |R^T R - I| of a seed's rotations; float32 rounding leaves ~1e-6
_CHUNK = 1024  # noise is drawn this many steps at a time (one RNG call, not one per step)
PATHS = ("auto", "reference", "compiled")
# The largest batch "auto" runs on the compiled loop, which steps its samples in blocks of 8
# where torch batches its matmuls over them all: above it the reference is faster
# (``benchmarks/generation_speed.py`` prints where they cross). With gravity the reference pays
# torch's forward kinematics at every frame, the compiled loop's gravity is part of its step.
COMPILED_MAX_BATCH = 16
GRAVITY_MAX_BATCH = 64


def model_fps(model, default: float) -> float:
    """The frame rate ``model`` was trained at (its checkpoint's ``train_config["fps"]``), or
    ``default`` for a model without one."""
    info = getattr(model, "checkpoint_info", None) or {}
    tc = info.get("train_config") or {}
    return float(tc.get("fps", default))


def generation_path(model, batch: int, device: str | torch.device = "cpu", dtype: torch.dtype = torch.float32,
                    path: str = "auto", gravity: bool = False) -> str:
    """Which loop ``rollout_features(..., path=path)`` runs: "compiled" or "reference".

    "auto" is "compiled" where ``lab.models.vrnn_compiled`` runs the model (``supports``), on the
    CPU in float32, with at most ``COMPILED_MAX_BATCH`` samples (``GRAVITY_MAX_BATCH`` where the
    rollout applies ``gravity``); "reference" otherwise. Asking for "compiled" where it cannot
    run is a ValueError that says why.
    """
    if path not in PATHS:
        raise ValueError(f"rollout: path must be one of {PATHS}, got {path!r}")
    if path == "reference":
        return path
    reason = supports(model)
    if reason is None and torch.device(device).type != "cpu":
        reason = f"the compiled loop runs on the CPU, not {device}"
    if reason is None and dtype != torch.float32:
        reason = f"the compiled loop runs in float32, not {dtype}"
    if path == "compiled":
        if reason is not None:
            raise ValueError(f"rollout: {reason}")
        return path
    largest = GRAVITY_MAX_BATCH if gravity else COMPILED_MAX_BATCH
    return "compiled" if reason is None and batch <= largest else "reference"


@torch.inference_mode()
def rollout_features(model, prefix: torch.Tensor, n_frames: int, generator: torch.Generator | list[torch.Generator],
                     progress: bool = False, path: str = "reference", gravity: Gravity | None = None,
                     floor=None) -> torch.Tensor:
    """Canonical-frame rollout: prefix (B, P, 135) -> generated (B, n_frames, 135).

    The prefix frames, with the features the model's training data held constant set to their
    training values (``SequenceModel.conform_seed``), are fed teacher-forced (``model.warm_up``);
    then ``n_frames`` steps.
    ``generator``: one ``torch.Generator`` for the whole batch, or a list of B generators, one
    per sample (then sample k's noise does not depend on how many samples run beside it).
    ``path``: "reference" (``model.step``), "compiled" or "auto" (``generation_path``).
    The loops draw the same noise; the compiled one takes over after the first generated frame.
    ``gravity``: a ``lab.motion.gravity.Gravity`` applied to every generated frame before it is fed
    back (None: the model's raw output), with ``floor`` (B,) the floor's height in the model's
    feature space (default 0: a model that sees the pelvis height above the floor).
    """
    prefix = model.conform_seed(prefix)
    B, P, _ = prefix.shape
    dev = prefix.device
    nd = model.noise_dim
    if isinstance(generator, (list, tuple)) and len(generator) != B:
        raise ValueError(f"rollout_features: {len(generator)} generators for a batch of {B}")
    loop = generation_path(model, B, dev, prefix.dtype, path, gravity=gravity is not None)
    fast_loop = loop != "reference"

    def noise(n):
        if not nd:
            return None
        # drawn where the generator lives (a CPU generator for a CUDA rollout), then moved
        if isinstance(generator, (list, tuple)):
            return torch.stack([torch.randn(n, nd, generator=gk, device=gk.device, dtype=prefix.dtype)
                                for gk in generator], 1).to(dev)
        return torch.randn(n, B, nd, generator=generator, device=generator.device, dtype=prefix.dtype).to(dev)

    floor = np.zeros(B, dtype=np.float32) if floor is None else np.asarray(floor, dtype=np.float32).reshape(B)
    fall = Fall(gravity, model_fps(model, 30.0), B) if gravity is not None else None

    def falls(x):  # the reference loop's gravity: heights by torch FK; a new tensor where a body falls
        drop = fall((x[:, 2] - lowest_joint_drop(x)).cpu().numpy() - floor)
        if drop is None:
            return x
        x = x.clone()  # (a new tensor: the model's cached representation of x no longer applies)
        x[:, 2] -= torch.from_numpy(drop).to(x)
        return x

    state = model.warm_up(prefix, noise(P - 1) if P > 1 else None)
    x = prefix[:, -1]
    out = torch.empty(n_frames, B, prefix.shape[-1], device=dev, dtype=prefix.dtype)
    bar = tqdm(total=n_frames, desc=f"rollout ({loop} loop)", disable=not progress,
               mininterval=1.0)
    fast = None
    for start in range(0, n_frames, _CHUNK):
        n = min(_CHUNK, n_frames - start)
        eps = noise(n)
        if not fast_loop:
            for j in range(n):
                x, state = model.step(x, state, eps[j] if eps is not None else None)
                if fall is not None:
                    x = falls(x)
                out[start + j] = x
        else:
            done = 0
            if fast is None:  # the first step in torch makes the state the fast loop continues from
                x, state = model.step(x, state, eps[0])
                if fall is not None:
                    x = falls(x)
                out[start], done = x, 1
                fast = CompiledRollout(model, x, state, fall, floor)
            out[start + done:start + n] = torch.from_numpy(fast.run(eps[done:].numpy()))
        bar.update(n)
    bar.close()
    return out.transpose(0, 1)


def rollout(model, seed_motion: Motion, n_frames: int, n_samples: int = 1, seed: int | None = None,
            device: str | torch.device | None = None, progress: bool = False, path: str = "auto",
            gravity: Gravity | None = GRAVITY) -> list[Motion]:
    """Generate ``n_samples`` continuations of ``seed_motion``, each ``n_frames`` new frames.

    Args:
        model: a trained ``SequenceModel`` (e.g. ``lab.models.load_pretrained()``).
        seed_motion: ``Motion`` with P >= 1 frames, any world frame (Z up); resampled to the
            model's training fps if it differs.
        n_frames: frames to generate after the seed.
        seed: integer for reproducible noise (same seed -> same motion); None -> random.
        device: where to run (default: the model's device).
        path: "auto" (the compiled loop where it runs and is faster, else the reference),
            "reference" or "compiled";
            ``generation_path(model, n_samples, device, gravity=gravity is not None)`` says which
            "auto" takes, and the progress bar names it.
        gravity: ``lab.motion.gravity.GRAVITY`` (default): a body that stays in the air longer than a
            real jump falls (``lab.motion.gravity``; the lab's constraint, not the paper's); None: the
            model's raw output.
    Returns:
        list of ``n_samples`` Motions of P + n_frames frames each (the seed frames first,
        unchanged, then the generated ones), in the seed's original world frame.
    """
    if not isinstance(seed_motion, Motion) or len(seed_motion) < 1:
        raise ValueError("rollout needs a seed Motion with at least one frame")
    n_frames, n_samples = _count("n_frames", n_frames), _count("n_samples", n_samples)
    check_seed(seed_motion)
    if seed is not None:
        seed = _count("seed", seed, minimum=0)
    model.eval()
    p = next(model.parameters())
    device = torch.device(device) if device is not None else p.device
    model.to(device)
    fps = model_fps(model, seed_motion.fps)
    seed_m = seed_motion.to(torch.float32)
    if seed_m.fps != fps:
        seed_m = seed_m.resample(fps)
    feats0, frame, lift = seed_features(model, seed_m)
    prefix = feats0.to(device=device, dtype=p.dtype)[None].expand(n_samples, -1, -1).contiguous()
    base = int(seed) if seed is not None else int(torch.randint(0, 2**62, ()).item())
    gens = [torch.Generator(device=device).manual_seed(sample_seed(base, k)) for k in range(n_samples)]
    floor = [lift - float(frame.origin[2])] * n_samples  # the world floor z = 0 in model space
    gen = rollout_features(model, prefix, n_frames, gens, progress=progress, path=path, gravity=gravity,
                           floor=floor).float().cpu()
    return [to_world(torch.cat([prefix[k].float().cpu(), gen[k]], 0), seed_m, frame, lift,
                     name=f"{seed_motion.name} sample {k}".strip())
            for k in range(n_samples)]


def sample_seed(seed: int, k: int) -> int:
    """The noise seed of sample k of a rollout seeded with ``seed`` (independent of how many
    samples are drawn; numpy's SeedSequence mixes the pair so nearby seeds give unrelated noise)."""
    return int(np.random.SeedSequence([seed, k]).generate_state(1, np.uint64)[0] >> 1)


def check_seed(seed_motion: Motion, who: str = "rollout") -> None:
    """A seed a model can continue, else a ValueError naming the motion, the frame and the joint:
    finite (one NaN spreads through the recurrent state into every generated frame) and with
    rotation matrices that are rotations (``2 R`` would be read as a pose no body has)."""
    if not (torch.isfinite(seed_motion.trans).all() and torch.isfinite(seed_motion.rot).all()):
        raise ValueError(f"{who}: seed motion {seed_motion.name!r} contains NaN or inf")
    R = seed_motion.rot.double()
    off = (R.transpose(-1, -2) @ R - torch.eye(3, dtype=R.dtype)).abs().amax((-1, -2))  # (T, J)
    det = torch.linalg.det(R)
    bad = (off > _ROTATION_TOL) | (det <= 0)
    if bad.any():
        t, j = (int(i) for i in torch.nonzero(bad)[0])
        raise ValueError(f"{who}: seed motion {seed_motion.name!r}, frame {t}, joint {seed_motion.skeleton.names[j]}: "
                         f"rot is not a rotation matrix (|R^T R - I| = {float(off[t, j]):.3g}, "
                         f"det {float(det[t, j]):.3g})")


def _count(name: str, value, minimum: int = 1) -> int:
    """``value`` as an int >= ``minimum``; 10.5, True, "3" or -1 are a ValueError naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < minimum:
        raise ValueError(f"rollout: {name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def seed_features(model, seed_m: Motion):
    """A seed motion (at the model's fps) -> (its (P, 135) model-space features, the
    CanonicalFrame of its first frame, the height ``lift`` added to the pelvis z).

    Model space is the canonical frame, except that a model whose config has ``floor_height``
    sees the pelvis height above the floor (lift = the first frame's pelvis height; 0
    otherwise; ``lab.motion.features``). ``to_world`` undoes it.
    """
    canon, frame = canonicalize(seed_m)
    feats = canon.to_features()
    lift = floor_height_shift(feats, float(frame.origin[2]), model.config.floor_height)
    return feats, frame, lift


def to_world(feats: torch.Tensor, seed_m: Motion, frame, lift: float, name: str) -> Motion:
    """(P + N, 135) model-space features (seed frames first) -> a Motion in the seed's world
    frame, with the seed frames copied bit-exact (canonicalise/invert round-trips to ~1e-7)."""
    feats = feats.clone()
    feats[:, 2] -= lift
    m = frame.invert(Motion.from_features(feats, seed_m.fps, seed_m.skeleton, name=name))
    m.trans[: len(seed_m)] = seed_m.trans
    m.rot[: len(seed_m)] = seed_m.rot
    return m
