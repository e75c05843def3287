"""The lab's shipped pretrained models (trained by ``python -m lab.pretrained.train_shipped``).

- ``pose_prior.pt``: the ``PosePrior`` (VPoser architecture, 21 joints, 32-D latent) used by
  the L_vp loss; ``lab.models.load_pose_prior()`` loads it.
- ``vrnn_c_ares_gru.pt``: the C-model (two-stream VRNN, GRU, Charbonnier KL; the recipe is
  ``train_shipped.MODEL_CONFIG`` and ``TRAIN_CONFIG``) trained on the training split;
  ``lab.models.load_pretrained()`` loads it ready for ``lab.generate.rollout``.

How they were made (command, seeds, configuration, time, machine, final losses, versions) is
recorded in ``README.md`` next to them, written by the training script itself.
"""

from pathlib import Path

PRETRAINED_DIR = Path(__file__).resolve().parent
POSE_PRIOR_PATH = PRETRAINED_DIR / "pose_prior.pt"
C_MODEL_PATH = PRETRAINED_DIR / "vrnn_c_ares_gru.pt"

__all__ = ["PRETRAINED_DIR", "POSE_PRIOR_PATH", "C_MODEL_PATH"]
