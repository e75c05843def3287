"""A latent process for generation that moves like the posterior's codes (the lab's option).

A conditional VAE whose posterior sees the next frame (``VRNNConfig.posterior_sees_next``) is
trained with an N(0, I) prior for each frame's z on its own, but the codes its posterior gives
real motion are not independent from frame to frame: the codes of a walk change slowly through
the walk (notebook 06 measures their autocorrelation), and a few dimensions (the step) are nearly
deterministic. Drawing a fresh
z ~ N(0, I) every frame hands the decoder a different walk's code each frame: rollouts then
jitter, and the feet slide unless a contact term slows the body down. ``prior_process="fitted"``
instead draws z from a stationary Gaussian process fitted to those codes after training, per
latent dimension d:

    z_t = m + s_t + n w_t,       s_t = phi s_{t-1} + sqrt(1 - phi^2) a u_t,    u, w ~ N(0, 1)

a slow AR(1) part s (variance a^2 = the variance of the posterior means over the data, lag-1
autocorrelation phi = theirs) plus white noise of the posterior's own mean variance n^2, around
their mean m. Its autocovariance is a^2 + n^2 at lag 0 and a^2 phi^k at lag k >= 1, which is an
ARMA(1, 1) process, so one standard normal eps per dimension and frame drives it:

    z_t - m = phi (z_{t-1} - m) + g (eps_t - theta eps_{t-1})

with theta in [0, 1) and g > 0 matching the moving-average part: the process (1 - phi B) z has
lag-0 autocovariance c^2 + n^2 (1 + phi^2) and lag-1 -phi n^2 (c^2 = (1 - phi^2) a^2), which
g^2 (1 + theta^2) and -g^2 theta must equal. ``fit_latent_process`` computes (m, phi, g, theta);
``latent_process_step`` is the recursion, written with arithmetic that works on torch tensors and
numpy arrays alike (the compiled loop takes its noise terms, ``latent_process_innovation``). A
process at its start has z_0 - m = 0 and
eps_0 = 0. With m = 0, phi = 0, g = 1, theta = 0 it is the N(0, I) prior.
"""

from __future__ import annotations

import copy

import torch
from torch import Tensor

__all__ = ["FittedPrior", "fit_latent_process", "latent_process_step", "latent_process_innovation",
           "latent_process_next",
           "latent_process_sequence", "simulate_latent_process",
           "autocorrelation", "PHI_MAX", "WHITE"]

PHI_MAX = 0.999  # a fitted phi is clipped below 1: the process must stay stationary
WHITE = {"mean": 0.0, "phi": 0.0, "gain": 1.0, "theta": 0.0}  # the parameters of N(0, I), frame by frame


def fit_latent_process(mu: Tensor, var: Tensor, timescale: float = 1.0) -> dict[str, Tensor]:
    """Fit the process of the module docstring to posterior codes.

    mu, var: (B, T, Z) the posterior's means and variances over B windows of T >= 2 frames of
    real motion. Returns {"mean": m, "phi": phi, "gain": g, "theta": theta}, each (Z,) float32:
    m the mean of mu, a^2 its variance, n^2 the mean of var, phi the lag-1 autocorrelation of mu
    within windows (clipped to [0, ``PHI_MAX``]).

    ``timescale`` k >= 1 stretches the slow part's correlation time k-fold at the same variances
    (phi -> phi^(1/k): its autocorrelation at lag k*j is the fitted one at lag j), for a code that
    persists longer than the posterior's own (``VRNNConfig.prior_timescale``); 1 is the fit.
    """
    if not timescale >= 1.0:
        raise ValueError(f"fit_latent_process: timescale must be >= 1, got {timescale!r}")
    if mu.dim() != 3 or mu.shape != var.shape or mu.shape[1] < 2:
        raise ValueError(f"fit_latent_process: mu and var must be (B, T >= 2, Z) alike, got {tuple(mu.shape)} "
                         f"and {tuple(var.shape)}")
    mu, var = mu.double(), var.double()
    m = mu.mean((0, 1))
    c = mu - m
    a2 = c.pow(2).mean((0, 1))
    n2 = var.mean((0, 1))
    phi = autocorrelation(mu, 1)[1].double().clamp(0.0, PHI_MAX).pow(1.0 / timescale).clamp(0.0, PHI_MAX)
    lag0 = (1 - phi**2) * a2 + n2 * (1 + phi**2)  # autocovariances of (1 - phi B) z at lags 0 and 1
    lag1 = phi * n2
    q = (lag1 / lag0).clamp(0.0, 0.5)  # theta / (1 + theta^2), at most 1/2
    theta = torch.where(q > 1e-12, (1 - torch.sqrt((1 - 4 * q**2).clamp_min(0.0))) / (2 * q).clamp_min(1e-12),
                        torch.zeros_like(q))
    gain = torch.sqrt(lag0 / (1 + theta**2))
    return {k: v.float() for k, v in (("mean", m), ("phi", phi), ("gain", gain), ("theta", theta))}


def latent_process_step(z_prev, eps_prev, eps, mean, phi, gain, theta):
    """One step of the process: z_t = m + phi (z_{t-1} - m) + g (eps_t - theta eps_{t-1}).

    z_prev, eps_prev, eps: (B, Z) (torch tensors or numpy arrays, all of one kind); the
    parameters (Z,) of the same kind (``fit_latent_process``). Returns z_t (B, Z).
    """
    return latent_process_next(z_prev, latent_process_innovation(eps, eps_prev, gain, theta), mean, phi)


def latent_process_innovation(eps, eps_prev, gain, theta):
    """The step's noise term g (eps_t - theta eps_{t-1}), for any leading shape: it needs only the
    noise, so a generation loop can take every step's at once."""
    return gain * (eps - theta * eps_prev)


def latent_process_next(z_prev, innovation, mean, phi):
    """z_t = m + phi (z_{t-1} - m) + innovation (``latent_process_innovation``)."""
    return mean + phi * (z_prev - mean) + innovation


def latent_process_sequence(eps: Tensor, params: dict[str, Tensor]) -> Tensor:
    """z (B, T, Z) of the process with ``params`` (``fit_latent_process``) driven by eps
    (B, T, Z) standard normals, started at its mean as generation starts it."""
    z = params["mean"].expand_as(eps[:, 0])
    e, out = torch.zeros_like(eps[:, 0]), []
    for t in range(eps.shape[1]):
        z = latent_process_step(z, e, eps[:, t], params["mean"], params["phi"], params["gain"], params["theta"])
        e = eps[:, t]
        out.append(z)
    return torch.stack(out, 1)


def simulate_latent_process(params: dict[str, Tensor], batch: int, frames: int,
                            generator: torch.Generator | None = None) -> Tensor:
    """(batch, frames, Z) draws of the process with ``params`` (``fit_latent_process``)."""
    shape, dtype = (batch, params["mean"].shape[-1]), params["mean"].dtype
    eps = torch.stack([torch.randn(shape, generator=generator, dtype=dtype) for _ in range(frames)], 1)  # by frame
    return latent_process_sequence(eps, params)


def autocorrelation(z: Tensor, max_lag: int) -> Tensor:
    """(max_lag + 1, Z) autocorrelation of z (B, T, Z) at lags 0..max_lag, within each window
    (centred on the mean over all windows and frames; 1 at lag 0). Needs T > max_lag."""
    if z.dim() != 3 or z.shape[1] <= max_lag:
        raise ValueError(f"autocorrelation: z must be (B, T > {max_lag}, Z), got {tuple(z.shape)}")
    c = z.double() - z.double().mean((0, 1))
    var = c.pow(2).mean((0, 1)).clamp_min(1e-12)
    return torch.stack([(c[:, k:] * c[:, : c.shape[1] - k]).mean((0, 1)) / var for k in range(max_lag + 1)]).float()


class FittedPrior:
    """The fitted prior process as a model's generation prior (``prior_process="fitted"``): mixed
    into a ``SequenceModel`` whose config has ``prior_process`` ("white" or "fitted") and
    ``prior_timescale``, whose ``noise_dim`` is its latent's size, and whose ``forward(x, eps)``
    returns its posterior's (mu, logvar) per stream. The process's parameters are buffers
    (``z_mean``, ``z_phi``, ``z_gain``, ``z_theta``), N(0, I) (``WHITE``) until ``fit_prior_process``."""

    def register_prior_process(self) -> None:
        """Register the process's buffers where the config asks for a fitted one (call in __init__)."""
        if self.config.prior_process == "fitted":  # the N(0, I) prior until fit_prior_process sets them
            for name, value in WHITE.items():
                self.register_buffer(f"z_{name}", torch.full((self.noise_dim,), value))

    def prior_process_params(self) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        return self.z_mean, self.z_phi, self.z_gain, self.z_theta

    def prior_process_z(self, eps: Tensor) -> Tensor:
        """eps (B, T, Z) -> z (B, T, Z) of the prior: eps itself (N(0, I)), or the fitted process
        driven by eps and started at its mean (as generation draws it)."""
        if self.config.prior_process != "fitted":
            return eps
        return latent_process_sequence(eps, dict(zip(WHITE, self.prior_process_params())))

    @torch.no_grad()
    def fit_prior_process(self, x: Tensor) -> dict[str, Tensor]:
        """Fit the generation prior of ``prior_process="fitted"`` to the posterior's codes of real
        windows x (B, T, 135) and store it in the model's buffers; returns the fitted parameters.
        ``lab.train.train`` calls it after the last step."""
        if self.config.prior_process != "fitted":
            raise ValueError("fit_prior_process: this model has prior_process="
                             f"{self.config.prior_process!r}; it needs 'fitted'")
        params = fit_latent_process(*self.posterior_codes(x), timescale=self.config.prior_timescale)
        for k, v in params.items():
            getattr(self, f"z_{k}").copy_(v)
        return params

    @torch.no_grad()
    def posterior_codes(self, x: Tensor) -> tuple[Tensor, Tensor]:
        """The posterior's codes of windows x (B, T, 135): its means and variances, each
        (B, T-1, noise_dim) (the streams' in order), in eval mode."""
        was_training = self.training
        self.eval()
        out = self(x, eps=torch.zeros(x.shape[0], x.shape[1] - 1, self.noise_dim, dtype=x.dtype, device=x.device))
        self.train(was_training)
        return torch.cat([q[0] for q in out.posteriors], -1), torch.cat([q[1].exp() for q in out.posteriors], -1)

    def with_white_prior(self):
        """A copy of this model that draws z ~ N(0, I) afresh every frame (its prior process set
        to ``WHITE``): the same weights, generation as trained."""
        if self.config.prior_process != "fitted":
            raise ValueError("with_white_prior: this model has no fitted prior process")
        white = copy.deepcopy(self)
        white.reset_prior_process()
        return white

    @torch.no_grad()
    def reset_prior_process(self) -> None:
        """Set the fitted prior process back to N(0, I) (``WHITE``), as before
        ``fit_prior_process``; ``lab.train.train`` trains with it. No-op without a fitted process."""
        if self.config.prior_process == "fitted":
            for k, v in WHITE.items():
                getattr(self, f"z_{k}").fill_(v)

