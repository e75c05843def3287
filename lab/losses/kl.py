"""KL terms of the paper's loss and the Charbonnier penalty (Sec. 3.3, Eq. 5-7).

The paper replaces the usual KL to a standard normal prior by

    Psi(KL(q || N(0, I))),    Psi(s) = sqrt(1 + s^2) - 1     (Charbonnier penalty)

and applies it *per sequence*, to the KL summed over time (Eq. 7). The first author's later
code (GAMMA, Zhang & Tang 2022) applies Psi instead to the KL *averaged* over batch, time and
latent dimension. Both live here as modes of :func:`kl_loss`, next to the plain KL (summed per
sequence, or averaged per element as the later code's counterpart), so the notebooks and the
models can compare them on equal terms.

Shapes: ``B`` batch, ``T`` time steps, ``D`` latent dimensions.
"""

from __future__ import annotations

import torch
from torch import Tensor

__all__ = [
    "charbonnier",
    "charbonnier_naive",
    "charbonnier_grad",
    "kl_normal",
    "kl_loss",
    "KL_MODES",
    "PAPER_KL_MODES",
    "kl_per_dim",
    "active_units",
]

KL_MODES = ("standard", "charbonnier_sequence", "charbonnier_mean", "standard_mean")
# the standard KL and the paper's two Charbonnier forms (Eq. 7 and the later code's), which
# notebooks 04 and 04b compare; "standard_mean" is the per-element form's control (lab.runs.experiments)
PAPER_KL_MODES = KL_MODES[:3]


def charbonnier(s: Tensor) -> Tensor:
    """Charbonnier penalty Psi(s) = sqrt(1 + s^2) - 1, elementwise and differentiable.

    Computed as s^2 / (sqrt(1 + s^2) + 1), which is the same number algebraically
    (multiply by the conjugate) but avoids the cancellation in ``sqrt(1 + s^2) - 1``:
    for |s| < ~1e-8 (float64) or ~1e-4 (float32), 1 + s^2 rounds to 1 and the naive
    formula returns exactly 0, while Psi(s) ~ s^2 / 2 is representable.
    Written as |s| * (|s| / (hypot(1, s) + 1)) so that s^2 is never formed: no overflow for
    huge s (where Psi(s) ~ |s| - 1) and no extra underflow for tiny s (where Psi(s) ~ s^2/2).
    """
    a = s.abs()
    return a * (a / (torch.hypot(torch.ones_like(s), s) + 1))


def charbonnier_naive(s: Tensor) -> Tensor:
    """The textbook formula sqrt(1 + s^2) - 1. Kept only to show why it is *not* used."""
    return torch.sqrt(1 + s * s) - 1


def charbonnier_grad(s: Tensor) -> Tensor:
    """Analytic derivative Psi'(s) = s / sqrt(1 + s^2).

    Note the sign: positive for s > 0. (The paper prints -s/sqrt(1+s^2), a typo: Psi is
    increasing on s >= 0.) 0 <= Psi'(s) < 1, so Psi(KL) pushes on the KL with weight Psi'(KL),
    which is ~KL when the KL is small and ~1 when it is large.
    """
    return s / torch.hypot(torch.ones_like(s), s)  # hypot: no overflow of s^2


def kl_normal(mu: Tensor, logvar: Tensor) -> Tensor:
    """Elementwise KL( N(mu, exp(logvar)) || N(0, 1) ) = 0.5 (exp(logvar) + mu^2 - 1 - logvar).

    Args:
        mu, logvar: tensors of the same (broadcastable) shape, e.g. (B, T, D).
    Returns:
        Tensor of the broadcast shape, no reduction. Each entry is >= 0 and in nats.
    """
    return 0.5 * (torch.exp(logvar) + mu * mu - 1.0 - logvar)


def kl_loss(mu: Tensor, logvar: Tensor, mode: str = "charbonnier_sequence") -> Tensor:
    """KL term of the loss for a batch of diagonal-Gaussian latent sequences.

    Args:
        mu, logvar: (B, T, D) posterior means and log-variances of q(z_t | ...).
        mode: one of

            ``"standard"``: sum_{t,d} KL_{b,t,d}, averaged over the batch. The usual VAE term
                (KL to N(0, I)), in nats per sequence.
            ``"charbonnier_sequence"`` (**default**, the paper's Eq. 7): Psi applied per
                sequence to the KL summed over time and dimensions, then averaged over the
                batch: mean_b Psi(sum_{t,d} KL_{b,t,d}). Same scale as "standard" (nats per
                sequence); always <= it, and ~ (standard - 1) once the KL per sequence is >> 1.
            ``"charbonnier_mean"`` (first author's later code): Psi of the KL averaged over
                batch, time and dimensions: Psi(mean_{b,t,d} KL_{b,t,d}). A *per-element*
                scale, ~T*D times smaller than the others before Psi, and Psi then shrinks
                it further when that mean is < 1.
            ``"standard_mean"``: the plain KL averaged over batch, time and dimensions: what
                ``"charbonnier_mean"`` is without Psi (its counterpart in a comparison).
    Returns:
        scalar tensor.
    """
    if mu.dim() != 3 or mu.shape != logvar.shape:
        raise ValueError(
            f"kl_loss expects mu and logvar shaped (B, T, D) and equal; got {tuple(mu.shape)} "
            f"and {tuple(logvar.shape)}"
        )
    kl = kl_normal(mu, logvar)  # (B, T, D)
    if mode == "standard":
        return kl.sum(dim=(1, 2)).mean()
    if mode == "charbonnier_sequence":
        return charbonnier(kl.sum(dim=(1, 2))).mean()
    if mode == "charbonnier_mean":
        return charbonnier(kl.mean())
    if mode == "standard_mean":
        return kl.mean()
    raise ValueError(f"unknown kl_loss mode {mode!r}; expected one of {KL_MODES}")


def kl_per_dim(mu: Tensor, logvar: Tensor) -> Tensor:
    """KL to N(0, 1) of each latent dimension, averaged over all leading dims.

    Args:
        mu, logvar: (..., D).
    Returns:
        (D,) nats per dimension per time step. Dimensions near 0 are collapsed.
    """
    return kl_normal(mu, logvar).reshape(-1, mu.shape[-1]).mean(dim=0)


def active_units(mu: Tensor, threshold: float = 1e-2) -> int:
    """Number of active latent units (Burda et al. 2016, "Importance Weighted Autoencoders").

    A unit d is active if A_d = Cov_x( E_{q(z|x)}[z_d] ) > threshold, i.e. if the posterior
    mean of z_d actually varies with the data. A collapsed unit has q(z_d | x) = N(0, 1) for
    every x, so its mean is constant and A_d = 0.

    Args:
        mu: (N, D) or (B, T, D) posterior means; leading dims are flattened into samples
            (for sequences, each (sequence, time step) counts as one sample).
        threshold: activity threshold (Burda et al. use 1e-2).
    Returns:
        int, number of units with variance above the threshold.
    """
    if mu.dim() < 2:
        raise ValueError(f"active_units expects mu shaped (N, D) or (B, T, D); got {tuple(mu.shape)}")
    flat = mu.detach().reshape(-1, mu.shape[-1])
    if flat.shape[0] < 2:
        raise ValueError("active_units needs at least 2 samples to estimate a variance")
    activity = flat.var(dim=0, unbiased=False)  # (D,)
    return int((activity > threshold).sum().item())
