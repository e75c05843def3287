"""Toy models where the quantities in Sec. 3.2-3.3 can be computed exactly or cheaply.

- :class:`LinearGaussian`: z ~ N(m0, P0), x | z ~ N(H z, R). log p(x), the posterior
  p(z | x), the exact ELBO and its Monte Carlo estimate are all available, so the
  claims "ELBO <= log p(x)" and "gap = KL(q || p(z | x))" can be *checked* (notebook 03).
- :class:`AR1SSM`: a 1-D linear-Gaussian state-space model (AR(1) latent sequence observed
  in noise). A Kalman filter gives log p(x_t | x_<t) step by step (Eq. 1), and
  :meth:`AR1SSM.step_model` gives the per-step latent model of Eq. 2.
- 1-D toy VAE objective (:func:`toy_vae_objective`, :func:`toy_vae_optimum`): one data point,
  q = N(mu, s^2), decoder x ~ N(z, sigma^2); shows how lambda_KL and Psi move the optimum.
- :class:`SeqVAE`, :func:`sine_sequences`, :func:`motion_windows`, :func:`train_seq_vae`: a tiny
  predictive sequence VAE for the posterior-collapse experiment of notebook 04, on synthetic
  sequences or on windows of the real motion samples.

Everything exact is float64; the neural parts are float32.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor, nn
from tqdm.auto import tqdm

from lab.losses.kl import active_units, kl_loss, kl_per_dim

LOG2PI = math.log(2 * math.pi)


# ----------------------------------------------------------------------------- Gaussians
def gaussian_logpdf(x: Tensor, mean: Tensor, cov: Tensor) -> Tensor:
    """log N(x; mean, cov) for x (..., n), mean (..., n) or (n,), cov (n, n)."""
    n = cov.shape[-1]
    L = torch.linalg.cholesky(cov)
    diff = torch.broadcast_to(x - mean, torch.broadcast_shapes(x.shape, mean.shape))
    flat = diff.reshape(-1, n)  # (N, n)
    sol = torch.linalg.solve_triangular(L, flat.T, upper=False)  # L^-1 (x - mean), (n, N)
    maha = (sol**2).sum(0).reshape(diff.shape[:-1])
    logdet = 2 * torch.log(torch.diagonal(L)).sum()
    return -0.5 * (n * LOG2PI + logdet + maha)


def gaussian_kl(m1: Tensor, S1: Tensor, m2: Tensor, S2: Tensor) -> Tensor:
    """KL( N(m1, S1) || N(m2, S2) ) for full covariances, shapes (n,) and (n, n)."""
    n = m1.shape[-1]
    S2_inv_S1 = torch.linalg.solve(S2, S1)
    d = m2 - m1
    maha = d @ torch.linalg.solve(S2, d)
    logdet = torch.logdet(S2) - torch.logdet(S1)
    return 0.5 * (torch.trace(S2_inv_S1) + maha - n + logdet)


def _sym(A: Tensor) -> Tensor:
    # Covariances built by subtraction drift from symmetric by rounding; Cholesky dislikes that.
    return 0.5 * (A + A.transpose(-1, -2))


@dataclass
class LinearGaussian:
    """Latent-variable model z ~ N(m0, P0), x | z ~ N(H z, R).

    Shapes: m0 (n,), P0 (n, n), H (k, n), R (k, k); x (k,), z (..., n).
    """

    m0: Tensor
    P0: Tensor
    H: Tensor
    R: Tensor

    def marginal(self) -> tuple[Tensor, Tensor]:
        """Mean (k,) and covariance (k, k) of p(x) = N(H m0, H P0 H^T + R)."""
        return self.H @ self.m0, _sym(self.H @ self.P0 @ self.H.T + self.R)

    def log_marginal(self, x: Tensor) -> Tensor:
        """Exact log p(x), integrating z out in closed form."""
        mean, cov = self.marginal()
        return gaussian_logpdf(x, mean, cov)

    def posterior(self, x: Tensor) -> tuple[Tensor, Tensor]:
        """Exact posterior p(z | x) = N(mean (n,), cov (n, n)) (Gaussian conditioning)."""
        _, S = self.marginal()
        K = torch.linalg.solve(S, self.H @ self.P0).T  # gain P0 H^T S^-1, (n, k)
        mean = self.m0 + K @ (x - self.H @ self.m0)
        cov = _sym(self.P0 - K @ self.H @ self.P0)
        return mean, cov

    def log_lik(self, x: Tensor, z: Tensor) -> Tensor:
        """log p(x | z) for z (..., n) -> (...)."""
        return gaussian_logpdf(x, z @ self.H.T, self.R)

    def log_prior(self, z: Tensor) -> Tensor:
        """log p(z) for z (..., n) -> (...)."""
        return gaussian_logpdf(z, self.m0, self.P0)

    def expected_log_lik(self, x: Tensor, q_mean: Tensor, q_cov: Tensor) -> Tensor:
        """E_{q}[log p(x | z)] in closed form: log N(x; H m, R) - 0.5 tr(R^-1 H S H^T)."""
        tr = torch.trace(torch.linalg.solve(self.R, self.H @ q_cov @ self.H.T))
        return gaussian_logpdf(x, self.H @ q_mean, self.R) - 0.5 * tr

    def elbo(self, x: Tensor, q_mean: Tensor, q_cov: Tensor) -> Tensor:
        """Exact ELBO = E_q[log p(x | z)] - KL(q || p(z)) for q = N(q_mean, q_cov)."""
        return self.expected_log_lik(x, q_mean, q_cov) - gaussian_kl(q_mean, q_cov, self.m0, self.P0)

    def expected_elbo(self, q_mean: Tensor, q_cov: Tensor) -> Tensor:
        """E_{x ~ p(x)}[ELBO(x; q)] for one q that does not depend on x, in closed form.

        Only E_q[log p(x | z)] depends on x, and E_x log N(x; H m, R) = log N(E x; H m, R)
        - 0.5 tr(R^-1 Cov x), so this is the ELBO at the mean observation minus that trace.
        """
        x_mean, x_cov = self.marginal()
        return self.elbo(x_mean, q_mean, q_cov) - 0.5 * torch.trace(torch.linalg.solve(self.R, x_cov))

    def expected_log_marginal(self) -> Tensor:
        """E_{x ~ p(x)}[log p(x)] = minus the entropy of p(x) = N(H m0, S)."""
        _, S = self.marginal()
        k = S.shape[-1]
        return -0.5 * (k * (LOG2PI + 1) + torch.logdet(S))

    def elbo_mc(
        self, x: Tensor, q_mean: Tensor, q_cov: Tensor, n_samples: int, generator: torch.Generator
    ) -> tuple[float, float]:
        """Monte Carlo ELBO, (mean, standard error), from z ~ q:

            ELBO ~= 1/S sum_s [ log p(x, z_s) - log q(z_s) ].
        """
        L = torch.linalg.cholesky(q_cov)
        eps = torch.randn(n_samples, q_mean.shape[0], generator=generator, dtype=q_mean.dtype)
        z = q_mean + eps @ L.T  # (S, n)
        w = self.log_lik(x, z) + self.log_prior(z) - gaussian_logpdf(z, q_mean, q_cov)
        return w.mean().item(), (w.std(unbiased=True) / math.sqrt(n_samples)).item()


# ----------------------------------------------------------------------------- AR(1) SSM
@dataclass
class AR1SSM:
    """1-D linear-Gaussian state-space model (a "1-D Gaussian latent sequence"):

        z_1 ~ N(0, q / (1 - a^2))        (stationary start)
        z_t = a z_{t-1} + w_t,  w_t ~ N(0, q)
        x_t = c z_t + v_t,      v_t ~ N(0, r)
    """

    a: float = 0.9
    q: float = 0.2
    c: float = 1.0
    r: float = 0.3

    def prior_cov(self, T: int) -> Tensor:
        """Cov(z_{1:T}) = q / (1 - a^2) * a^|i-j|, (T, T) float64."""
        idx = torch.arange(T, dtype=torch.float64)
        lag = (idx[:, None] - idx[None, :]).abs()
        return self.q / (1 - self.a**2) * self.a**lag

    def joint(self, T: int) -> LinearGaussian:
        """The whole sequence as one LinearGaussian over z_{1:T} (n = k = T)."""
        eye = torch.eye(T, dtype=torch.float64)
        return LinearGaussian(torch.zeros(T, dtype=torch.float64), self.prior_cov(T), self.c * eye, self.r * eye)

    def sample(self, T: int, generator: torch.Generator) -> tuple[Tensor, Tensor]:
        """One sequence (z (T,), x (T,)) in float64."""
        z = torch.empty(T, dtype=torch.float64)
        noise = torch.randn(2, T, generator=generator, dtype=torch.float64)
        z[0] = math.sqrt(self.q / (1 - self.a**2)) * noise[0, 0]
        for t in range(1, T):
            z[t] = self.a * z[t - 1] + math.sqrt(self.q) * noise[0, t]
        x = self.c * z + math.sqrt(self.r) * noise[1]
        return z, x

    def kalman_loglik(self, x: Tensor) -> Tensor:
        """log p(x_t | x_{1:t-1}) for every t by a scalar Kalman filter, (T,) float64.

        An independent route to log p(x): by the chain rule (Eq. 1) their sum is log p(x_{1:T}).
        """
        m, P = 0.0, self.q / (1 - self.a**2)  # predictive moments of z_1
        out = []
        for t in range(x.shape[0]):
            if t > 0:  # predict z_t from the filtered z_{t-1}
                m, P = self.a * m, self.a**2 * P + self.q
            S = self.c**2 * P + self.r  # predictive variance of x_t
            e = x[t].item() - self.c * m
            out.append(-0.5 * (LOG2PI + math.log(S) + e * e / S))
            K = P * self.c / S  # update with x_t
            m, P = m + K * e, (1 - K * self.c) * P
        return torch.tensor(out, dtype=torch.float64)

    def step_model(self, x: Tensor, i: int) -> LinearGaussian:
        """The latent model behind one conditional of Eq. 1-2 (0-based step i):

            latent  Z = z_{1:i+1}  (n = i+1),
            prior   p(Z | x_{1:i})      (the past observations x[:i] conditioned in),
            target  x_{i+1} = c z_{i+1} + v  (k = 1).

        Its ``log_marginal(x[i:i+1])`` is log p(x_{i+1} | x_{1:i}) and its ``posterior`` is
        p(Z | x_{1:i+1}).
        """
        n = i + 1
        prior = LinearGaussian(
            torch.zeros(n, dtype=torch.float64),
            self.prior_cov(n),
            self.c * torch.eye(n, dtype=torch.float64)[:i],  # observe z_1..z_i
            self.r * torch.eye(i, dtype=torch.float64),
        )
        if i > 0:
            m0, P0 = prior.posterior(x[:i])
        else:
            m0, P0 = prior.m0, prior.P0
        H = torch.zeros(1, n, dtype=torch.float64)
        H[0, i] = self.c
        return LinearGaussian(m0, P0, H, torch.full((1, 1), self.r, dtype=torch.float64))


# ----------------------------------------------------------------------------- 1-D toy VAE
def toy_vae_objective(
    mu: np.ndarray, logvar: np.ndarray, x: float, sigma: float = 1.0, lam: float = 1.0, kl: str = "standard"
) -> np.ndarray:
    """Negative ELBO-style loss of a 1-D toy VAE for one data point x (elementwise in mu, logvar):

        E_q[(x - z)^2] / (2 sigma^2) + lam * R(KL),   q = N(mu, exp(logvar)),  decoder x ~ N(z, sigma^2)

    with R = identity (``kl="standard"``) or R = Psi (``kl="charbonnier"``). Constants dropped.
    """
    rec = ((x - mu) ** 2 + np.exp(logvar)) / (2 * sigma**2)
    K = 0.5 * (np.exp(logvar) + mu**2 - 1 - logvar)
    if kl == "standard":
        return rec + lam * K
    if kl == "charbonnier":
        return rec + lam * (K * K / (np.sqrt(1 + K * K) + 1))
    raise ValueError(f"unknown kl {kl!r}; expected 'standard' or 'charbonnier'")


def _toy_optimum_given_weight(x: float, sigma: float, w: float) -> tuple[float, float]:
    # Stationary point of rec + w * KL: d/dmu -> mu = x / (1 + w sigma^2); d/dvar -> var = w s^2/(1 + w s^2).
    mu = x / (1 + w * sigma**2)
    var = w * sigma**2 / (1 + w * sigma**2)
    return mu, var


def toy_vae_optimum(x: float, sigma: float = 1.0, lam: float = 1.0, kl: str = "standard") -> tuple[float, float]:
    """Minimiser (mu*, var*) of :func:`toy_vae_objective`.

    Standard KL: closed form with weight lam. Charbonnier: the gradient of lam*Psi(KL) is
    lam*Psi'(KL) * grad KL, so the optimum is the standard one with an *effective* weight
    w = lam * Psi'(KL(w)); w -> lam*Psi'(KL(w)) is decreasing, so the fixed point is unique
    and bisection finds it.
    """
    if kl == "standard":
        return _toy_optimum_given_weight(x, sigma, lam)
    if kl != "charbonnier":
        raise ValueError(f"unknown kl {kl!r}; expected 'standard' or 'charbonnier'")

    def g(w: float) -> float:
        mu, var = _toy_optimum_given_weight(x, sigma, w)
        K = 0.5 * (var + mu**2 - 1 - math.log(var))
        return w - lam * K / math.sqrt(1 + K * K)

    lo, hi = 1e-12, lam  # g(lo) < 0 < g(hi)
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if g(mid) < 0 else (lo, mid)
    return _toy_optimum_given_weight(x, sigma, 0.5 * (lo + hi))


# ----------------------------------------------------------------------------- sequence VAE
def sine_sequences(n: int, T: int, x_dim: int = 6, n_waves: int = 2, noise: float = 0.05,
                   generator: torch.Generator | None = None, mix_seed: int = 0) -> Tensor:
    """Synthetic smooth multichannel sequences, (n, T, x_dim) float32.

    Each sequence is a sum of ``n_waves`` sinusoids with random amplitude, frequency and phase
    (3 * n_waves true factors), mixed into ``x_dim`` channels by a fixed random matrix (drawn
    from ``mix_seed``, so train and validation sets share it), plus white noise. The future is
    predictable from the past, as in motion.
    """
    g = generator if generator is not None else torch.Generator().manual_seed(0)
    t = torch.arange(T, dtype=torch.float32)
    amp = 0.5 + torch.rand(n, n_waves, 1, generator=g)
    freq = 0.05 + 0.15 * torch.rand(n, n_waves, 1, generator=g)  # cycles per frame
    phase = 2 * math.pi * torch.rand(n, n_waves, 1, generator=g)
    waves = amp * torch.sin(2 * math.pi * freq * t + phase)  # (n, n_waves, T)
    mix = torch.randn(n_waves, x_dim, generator=torch.Generator().manual_seed(mix_seed)) / math.sqrt(n_waves)
    x = waves.transpose(1, 2) @ mix  # (n, T, x_dim)
    return x + noise * torch.randn(x.shape, generator=g)


def motion_windows(clips: list[Tensor], T: int, stride: int = 1) -> Tensor:
    """Cut real motion feature clips into overlapping windows for :class:`SeqVAE`.

    Args:
        clips: list of (T_c, 135) feature tensors (e.g. ``lab.train.prepare_clips``: 3 pelvis
            position in metres + 22 x 6D rotations).
        T: window length in frames; stride: frames between window starts.
    Returns:
        (N, T, 135) float32. The pelvis x, y of each window are taken relative to its first
        frame (a window should not be told where in the room it started); height and
        rotations are unchanged. Clips shorter than T contribute nothing.
    """
    if T < 2 or stride < 1:
        raise ValueError(f"motion_windows needs T >= 2 and stride >= 1, got T={T}, stride={stride}")
    out = []
    for c in clips:
        for start in range(0, c.shape[0] - T + 1, stride):
            w = c[start : start + T].float().clone()
            w[:, :2] -= w[0, :2].clone()
            out.append(w)
    if not out:
        longest = max((c.shape[0] for c in clips), default=0)
        raise ValueError(f"motion_windows: no clip has {T} frames (longest has {longest})")
    return torch.stack(out)


class SeqVAE(nn.Module):
    """A tiny *predictive* sequence VAE in the spirit of the paper's model (Eq. 2, Fig. 2).

    The encoder GRU reads x_{1:t} and outputs q(z_t | x_{1:t}) = N(mu_t, exp(logvar_t)); the
    decoder GRU reads z_{1:t} and predicts x_{t+1} (the encoder predicts, as in the paper:
    q does not see the target frame). Shapes: x (B, T, x_dim) -> prediction (B, T-1, x_dim),
    mu and logvar (B, T-1, z_dim).
    """

    def __init__(self, x_dim: int, z_dim: int = 16, hidden: int = 32):
        super().__init__()
        self.enc = nn.GRU(x_dim, hidden, batch_first=True)
        self.to_stats = nn.Linear(hidden, 2 * z_dim)
        self.dec = nn.GRU(z_dim, hidden, batch_first=True)
        self.out = nn.Linear(hidden, x_dim)

    def forward(self, x: Tensor, sample: bool = True) -> tuple[Tensor, Tensor, Tensor]:
        h, _ = self.enc(x[:, :-1])  # the last frame is only ever a target
        mu, logvar = self.to_stats(h).chunk(2, dim=-1)
        z = mu + torch.exp(0.5 * logvar) * torch.randn_like(mu) if sample else mu
        g, _ = self.dec(z)
        return self.out(g), mu, logvar


def seq_vae_log_lik(model: SeqVAE, x: Tensor, obs_sigma: float, sample: bool = True) -> tuple[Tensor, Tensor, Tensor]:
    """The pieces of the per-sequence ELBO of :class:`SeqVAE` on a batch x (B, T, x_dim).

    Returns ``log_lik`` (B,): log N(x_{t+1}; prediction, obs_sigma^2) summed over time and
    channels, *with* the Gaussian constants (a one-sample estimate of E_q[log p(x | z)] when
    ``sample``), and the posterior ``mu``, ``logvar`` (B, T-1, z_dim).
    """
    pred, mu, logvar = model(x, sample=sample)
    err = (pred - x[:, 1:]) / obs_sigma
    log_lik = (-0.5 * err**2 - math.log(obs_sigma) - 0.5 * LOG2PI).sum(dim=(1, 2))
    return log_lik, mu, logvar


def train_seq_vae(
    train: Tensor, val: Tensor, mode: str, steps: int = 300, z_dim: int = 16, hidden: int = 32,
    batch_size: int = 64, lr: float = 3e-3, obs_sigma: float = 0.3, lam: float = 1.0,
    eval_every: int = 25, seed: int = 0, progress: bool = True,
) -> tuple[SeqVAE, dict]:
    """Train :class:`SeqVAE` with loss = rec + lam * kl_loss(mu, logvar, mode).

    rec is the Gaussian negative log-likelihood of the next frame with fixed std ``obs_sigma``,
    summed over time and channels and averaged over the batch (nats per sequence, constants
    dropped) -- the scale on which ``mode="standard"`` is a true negative ELBO.

    Returns the model and a history dict of lists, evaluated on ``val`` without sampling noise
    in the encoder mean: ``step``, ``rec``, ``kl_seq`` (standard KL per sequence),
    ``kl_per_dim`` ((z_dim,) arrays), ``active_units``.
    """
    torch.manual_seed(seed)
    g = torch.Generator().manual_seed(seed)
    model = SeqVAE(train.shape[-1], z_dim, hidden)
    opt = torch.optim.Adam(model.parameters(), lr=lr)
    hist: dict[str, list] = {"step": [], "rec": [], "kl_seq": [], "kl_per_dim": [], "active_units": []}

    def rec_loss(pred: Tensor, x: Tensor) -> Tensor:
        return (0.5 * ((pred - x[:, 1:]) / obs_sigma) ** 2).sum(dim=(1, 2)).mean()

    def evaluate(step: int) -> None:
        model.eval()
        with torch.no_grad():
            pred, mu, logvar = model(val)
            hist["step"].append(step)
            hist["rec"].append(rec_loss(pred, val).item())
            hist["kl_seq"].append(kl_loss(mu, logvar, "standard").item())
            hist["kl_per_dim"].append(kl_per_dim(mu, logvar).numpy())
            hist["active_units"].append(active_units(mu))
        model.train()

    for step in tqdm(range(steps), desc=mode, disable=not progress, leave=False):
        if step % eval_every == 0:
            evaluate(step)
        idx = torch.randint(0, train.shape[0], (batch_size,), generator=g)
        x = train[idx]
        pred, mu, logvar = model(x)
        loss = rec_loss(pred, x) + lam * kl_loss(mu, logvar, mode)
        opt.zero_grad()
        loss.backward()
        opt.step()
    evaluate(steps)
    return model, hist


__all__ = [
    "gaussian_logpdf", "gaussian_kl", "LinearGaussian", "AR1SSM",
    "toy_vae_objective", "toy_vae_optimum",
    "sine_sequences", "motion_windows", "SeqVAE", "seq_vae_log_lik", "train_seq_vae",
]
