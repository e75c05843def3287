"""The model's view of a motion: the representation choices its 135-D features are made with.

A model learns from, and generates, clips in their canonical frame (``lab.motion.canonical``) as
135-D features (``Motion.to_features``). Two choices change what those features say, and both
belong to the model that was trained with them, so ``FeatureConfig`` is the base of every
sequence model's config (``VRNNConfig``, ``QuaterNetConfig``, ``STCNConfig``) and a checkpoint
carries them in its ``model_config``:

- ``floor_height``: feature 2 is the pelvis height above the world floor (z = 0) instead of
  relative to the first frame's pelvis (the paper's canonical origin). ``floor_height_shift``
  applies it, the one place that does: to the prepared training clips (``lab.train.prepare_clips``,
  ``lab.data.prepare.PreparedClips``) and to a rollout's seed (``lab.generate``).
- ``rotate_z``: heading augmentation; each training window is turned about the vertical axis by
  a random angle (``lab.train.sample_batch``), so the model sees every heading.

The third choice, how the translation is fed (``trans_input``: per-frame velocity, velocity in
the heading frame, or absolute position), is made inside the model's step from these features
and lives in each model's own config.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

from torch import Tensor

__all__ = ["FeatureConfig", "FEATURE_FIELDS", "floor_height_shift"]


@dataclass
class FeatureConfig:
    """The representation choices a sequence model is trained and rolled out with (its config
    inherits these fields; see the module docstring)."""

    # Keep the pelvis height above the floor in feature 2 instead of the height relative to the
    # clip's first-frame pelvis. Why: crawl and get-up clips start lying (pelvis 0.1-0.2 m) and
    # roll starts standing, so with the canonical origin z = 0 means "standing" in some clips and
    # "lying" in others and the model cannot tie the pelvis height to the pose; its long rollouts
    # then float or sink. Off by default (the paper's frame); the shipped model turns it on.
    floor_height: bool = False
    # Heading augmentation: turn each training window about Z by a uniform random angle (the
    # pelvis position and the root orientation turn; the local joints do not).
    rotate_z: bool = True


FEATURE_FIELDS = tuple(f.name for f in fields(FeatureConfig))  # for checkpoints written before it


def floor_height_shift(feats: Tensor, origin_z: float, floor_height: bool) -> float:
    """Take canonical features to the model's space, in place: with ``floor_height``, add the
    clip's first-frame pelvis height ``origin_z`` (metres, world z) to feature 2, the pelvis z.

    feats: (..., T, 135) canonical features of one clip. Returns the height added (0.0 without
    ``floor_height``), which ``lab.generate.to_world`` subtracts again.
    """
    lift = float(origin_z) if floor_height else 0.0
    if lift:
        feats[..., 2] += lift
    return lift
