"""``PosePrior``: a VAE over single body poses with VPoser v2's architecture (Pavlakos et al. 2019).

The paper's pose-naturalness loss (Eq. 4) is L_vp = |phi(Theta_hat^p)|^2 with phi the encoder
*mean* of a pre-trained VPoser, applied to the predicted poses without the root (21 joints).
VPoser's weights are licence-gated, so the lab trains the same architecture on its own samples
(``train_pose_prior``) and ships a small checkpoint (``lab/pretrained/pose_prior.pt``). A user
who has VPoser v2 weights can load them with ``PosePrior.load_vposer_state_dict``.

Architecture (VPoser v2; ``hidden`` = 512 there, smaller in the shipped prior):

    encoder  BatchFlatten -> BatchNorm1d(63) -> Linear(63, h) -> LeakyReLU -> Dropout
             -> Linear(h, h) -> [Linear(h, 32) = mean, softplus(Linear(h, 32)) = scale]
    decoder  Linear(32, h) -> LeakyReLU -> Dropout -> Linear(h, h) -> LeakyReLU
             -> Linear(h, 21 * 6) -> 6D -> rotation matrix

Input: axis-angle of the 21 body joints (root excluded), (N, 63) or (N, 21, 3), radians.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import torch
from torch import Tensor, nn
from tqdm.auto import tqdm

from ..geometry.rotations import axis_angle_to_matrix, matrix_to_axis_angle, rot6d_to_matrix
from ..utils import atomic_path
from .validate import (
    build_checked,
    check_sha,
    check_shipped,
    config_from_dict,
    load_file,
    require,
    state_sha256,
)

__all__ = ["PosePriorConfig", "PosePrior", "train_pose_prior", "pose_prior_loss", "save_pose_prior", "load_pose_prior"]

NUM_BODY_JOINTS = 21


@dataclass
class PosePriorConfig:
    hidden: int = 128  # VPoser v2 uses 512
    latent: int = 32
    dropout: float = 0.1


class PosePrior(nn.Module):
    """VPoser-architecture VAE over 21-joint body poses (see the module docstring)."""

    def __init__(self, config: PosePriorConfig | None = None):
        super().__init__()
        self.config = c = config or PosePriorConfig()
        n_in = NUM_BODY_JOINTS * 3
        self.encoder_net = nn.Sequential(
            nn.Flatten(),
            nn.BatchNorm1d(n_in),
            nn.Linear(n_in, c.hidden),
            nn.LeakyReLU(),
            nn.Dropout(c.dropout),
            nn.Linear(c.hidden, c.hidden),
        )
        self.mu = nn.Linear(c.hidden, c.latent)
        self.logscale = nn.Linear(c.hidden, c.latent)  # softplus of it is the scale
        self.decoder_net = nn.Sequential(
            nn.Linear(c.latent, c.hidden),
            nn.LeakyReLU(),
            nn.Dropout(c.dropout),
            nn.Linear(c.hidden, c.hidden),
            nn.LeakyReLU(),
            nn.Linear(c.hidden, NUM_BODY_JOINTS * 6),
        )

    def encode(self, pose_aa: Tensor) -> tuple[Tensor, Tensor]:
        """(N, 63) or (N, 21, 3) axis-angle -> (mean (N, latent), scale (N, latent))."""
        h = self.encoder_net(pose_aa.reshape(-1, NUM_BODY_JOINTS * 3))
        return self.mu(h), nn.functional.softplus(self.logscale(h))

    def decode(self, z: Tensor) -> Tensor:
        """(N, latent) -> (N, 21, 3, 3) rotation matrices."""
        return rot6d_to_matrix(self.decoder_net(z).reshape(-1, NUM_BODY_JOINTS, 6))

    def forward(self, pose_aa: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        mean, scale = self.encode(pose_aa)
        z = mean + scale * torch.randn_like(mean)
        return self.decode(z), mean, scale

    def load_vposer_state_dict(self, sd: dict) -> None:
        """Load real VPoser v2 weights (a user's own, e.g. ``V02_05`` ``.ckpt`` state dict with
        keys ``vp_model.encoder_net.*`` / ``vp_model.decoder_net.*``). Requires hidden=512."""
        sd = {k.removeprefix("vp_model."): v for k, v in sd.items()}
        mapped = {}
        for k, v in sd.items():
            if k.startswith("encoder_net.") and ".mu." in k:  # NormalDistDecoder's mean head
                mapped["mu." + k.split(".")[-1]] = v
            elif k.startswith("encoder_net.") and ".logvar." in k:  # its (softplus) scale head
                mapped["logscale." + k.split(".")[-1]] = v
            elif k.startswith(("encoder_net.", "decoder_net.")):
                mapped[k] = v
        # Module indices inside the Sequentials may differ between VPoser releases, so match
        # the tensors in order and let load_state_dict check every shape (best effort: the lab
        # cannot test this against real VPoser weights, which it does not have).
        own = [k for k in self.state_dict() if k.startswith(("encoder_net.", "decoder_net."))]
        theirs = [k for k in mapped if k.startswith(("encoder_net.", "decoder_net."))]
        if len(own) != len(theirs):
            raise ValueError(f"VPoser state dict does not match PosePrior({self.config}): "
                             f"{len(theirs)} vs {len(own)} tensors")
        fixed = {o: mapped[t] for o, t in zip(own, theirs)}
        fixed.update({k: v for k, v in mapped.items() if k.startswith(("mu.", "logscale."))})
        self.load_state_dict(fixed)


def pose_prior_loss(prior: PosePrior, pose6d: Tensor) -> Tensor:
    """Eq. 4 per frame: |phi(Theta^p)|^2 for predicted 6D poses (..., 22*6) incl. the root.

    The root (joint 0) is dropped; 6D -> matrix -> axis-angle -> the prior's encoder mean.
    Returns (...) squared norms. The prior must be in eval mode (BatchNorm running statistics);
    gradients flow to ``pose6d`` only if the caller lets them.
    """
    lead = pose6d.shape[:-1]
    R = rot6d_to_matrix(pose6d.reshape(-1, 22, 6)[:, 1:])
    mean, _ = prior.encode(matrix_to_axis_angle(R))
    return (mean * mean).sum(-1).reshape(lead)


def train_pose_prior(
    poses_aa: Tensor,
    config: PosePriorConfig | None = None,
    steps: int = 3000,
    batch_size: int = 256,
    lr: float = 1e-3,
    kl_weight: float = 5e-3,
    seed: int = 0,
    progress: bool = True,
) -> tuple[PosePrior, list[float]]:
    """Train a PosePrior on (N, 21, 3) axis-angle body poses.

    Loss per pose: mean over joints of the geodesic-free matrix error |R_hat - R|^2 (Frobenius)
    plus ``kl_weight`` x KL(q(z|x) || N(0, I)) summed over latent dims (as VPoser's training).
    Returns the prior in eval mode and the loss curve.
    """

    g = torch.Generator().manual_seed(seed)
    torch.manual_seed(seed)
    prior = PosePrior(config)
    opt = torch.optim.Adam(prior.parameters(), lr=lr)
    target = axis_angle_to_matrix(poses_aa)
    losses = []
    prior.train()
    for _ in tqdm(range(steps), desc="pose prior", disable=not progress):
        idx = torch.randint(0, poses_aa.shape[0], (batch_size,), generator=g)
        R_hat, mean, scale = prior(poses_aa[idx])
        rec = ((R_hat - target[idx]) ** 2).sum((-1, -2)).mean()
        var = scale * scale
        kl = 0.5 * (var + mean * mean - 1 - torch.log(var + 1e-12)).sum(-1).mean()
        loss = rec + kl_weight * kl
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        losses.append(loss.item())
    prior.eval()
    return prior, losses


def save_pose_prior(prior: PosePrior, path) -> None:
    """Write ``prior`` to ``path`` atomically, with the sha256 of its weights."""

    state = {k: v.detach().cpu() for k, v in prior.state_dict().items()}
    with atomic_path(path) as tmp:
        torch.save({"config": asdict(prior.config), "state_dict": state, "state_sha256": state_sha256(state)}, tmp)


def load_pose_prior(path=None) -> PosePrior:
    """Load a PosePrior saved by ``save_pose_prior`` (default: the shipped one), in eval mode,
    with gradients disabled for its parameters (it is a fixed loss network).

    The file is validated like every checkpoint (``lab.models.validate``): a damaged or foreign
    one raises ``CheckpointError`` naming it; the shipped one must match its recorded sha256.
    """

    shipped = path is None
    path = Path(path) if path is not None else Path(__file__).resolve().parents[1] / "pretrained" / "pose_prior.pt"
    if not path.exists():
        raise FileNotFoundError(f"pose prior checkpoint {path} not found (make pretrained builds it)")
    if shipped:
        check_shipped(path)
    ck = load_file(path, "pose prior checkpoint")
    require(path, ck, {"config": dict, "state_dict": dict})
    prior = build_checked(path, PosePrior, config_from_dict(path, PosePriorConfig, ck["config"]), ck["state_dict"])
    check_sha(path, ck, ck["state_dict"])
    prior.eval()
    for p in prior.parameters():
        p.requires_grad_(False)
    return prior
