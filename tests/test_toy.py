"""Tests for lab.lessons.toy: exact linear-Gaussian quantities against independent computations."""

import math

import numpy as np
import pytest
import torch
from scipy import integrate, optimize
from torch.distributions import MultivariateNormal, kl_divergence

from lab.lessons.toy import (
    AR1SSM,
    LinearGaussian,
    SeqVAE,
    gaussian_kl,
    gaussian_logpdf,
    motion_windows,
    sine_sequences,
    toy_vae_objective,
    toy_vae_optimum,
    train_seq_vae,
)


def _random_spd(n, g):
    A = torch.randn(n, n, generator=g, dtype=torch.float64)
    return A @ A.T + 0.5 * torch.eye(n, dtype=torch.float64)


def test_gaussian_logpdf_and_kl_match_torch():
    g = torch.Generator().manual_seed(0)
    n = 4
    m1, m2 = torch.randn(2, n, generator=g, dtype=torch.float64)
    S1, S2 = _random_spd(n, g), _random_spd(n, g)
    x = torch.randn(6, 3, n, generator=g, dtype=torch.float64)
    torch.testing.assert_close(gaussian_logpdf(x, m1, S1), MultivariateNormal(m1, S1).log_prob(x))
    torch.testing.assert_close(gaussian_kl(m1, S1, m2, S2),
                               kl_divergence(MultivariateNormal(m1, S1), MultivariateNormal(m2, S2)))


def test_ar1_log_marginal_dense_equals_kalman_chain_rule():
    ssm = AR1SSM(a=0.8, q=0.3, c=1.5, r=0.4)
    g = torch.Generator().manual_seed(1)
    _, x = ssm.sample(12, g)
    dense = ssm.joint(12).log_marginal(x)
    steps = ssm.kalman_loglik(x)
    assert steps.shape == (12,)
    assert abs(dense.item() - steps.sum().item()) < 1e-10
    for i in range(12):  # each conditional of Eq. 1, via the per-step latent model of Eq. 2
        assert abs(ssm.step_model(x, i).log_marginal(x[i : i + 1]).item() - steps[i].item()) < 1e-10


def test_ar1_log_marginal_matches_brute_force_integration():
    ssm = AR1SSM(a=0.7, q=0.5, c=0.8, r=0.2)
    x = torch.tensor([0.3, -0.9], dtype=torch.float64)
    v0 = ssm.q / (1 - ssm.a**2)

    def npdf(u, m, v):
        return math.exp(-0.5 * (u - m) ** 2 / v) / math.sqrt(2 * math.pi * v)

    # T = 1: p(x1) = int N(z1; 0, v0) N(x1; c z1, r) dz1
    p1, _ = integrate.quad(lambda z: npdf(z, 0, v0) * npdf(x[0].item(), ssm.c * z, ssm.r), -20, 20)
    assert abs(ssm.joint(1).log_marginal(x[:1]).item() - math.log(p1)) < 1e-8

    # T = 2: integrate z1, z2 numerically
    def joint(z2, z1):
        return (npdf(z1, 0, v0) * npdf(z2, ssm.a * z1, ssm.q)
                * npdf(x[0].item(), ssm.c * z1, ssm.r) * npdf(x[1].item(), ssm.c * z2, ssm.r))

    p2, _ = integrate.dblquad(joint, -10, 10, -10, 10, epsabs=1e-12)
    assert abs(ssm.joint(2).log_marginal(x).item() - math.log(p2)) < 1e-6


def test_ar1_sample_has_stationary_variance():
    ssm = AR1SSM()
    g = torch.Generator().manual_seed(2)
    z = torch.stack([ssm.sample(3, g)[0] for _ in range(4000)])
    v0 = ssm.q / (1 - ssm.a**2)
    assert torch.allclose(z.var(0), torch.full((3,), v0, dtype=torch.float64), rtol=0.1)


@pytest.fixture
def step():
    ssm = AR1SSM()
    g = torch.Generator().manual_seed(3)
    _, x = ssm.sample(6, g)
    return ssm.step_model(x, 4), x[4:5]


def test_elbo_equals_log_marginal_at_true_posterior(step):
    model, xi = step
    m, S = model.posterior(xi)
    assert abs(model.elbo(xi, m, S).item() - model.log_marginal(xi).item()) < 1e-10
    mc, se = model.elbo_mc(xi, m, S, 50, torch.Generator().manual_seed(0))
    assert abs(mc - model.log_marginal(xi).item()) < 1e-10 and se < 1e-10  # zero-variance estimator


def test_elbo_gap_is_kl_to_posterior_and_mc_agrees(step):
    model, xi = step
    g = torch.Generator().manual_seed(4)
    n = model.m0.shape[0]
    pm, pS = model.posterior(xi)
    logp = model.log_marginal(xi).item()
    for _ in range(5):
        qm = pm + 0.5 * torch.randn(n, generator=g, dtype=torch.float64)
        qS = 0.1 * _random_spd(n, g)
        elbo = model.elbo(xi, qm, qS).item()
        assert elbo < logp
        assert abs((logp - elbo) - gaussian_kl(qm, qS, pm, pS).item()) < 1e-9
        mc, se = model.elbo_mc(xi, qm, qS, 20000, g)
        assert abs(mc - elbo) < 5 * se


def test_linear_gaussian_posterior_matches_bayes_on_a_grid():
    # 1-D: p(z|x) proportional to p(z) p(x|z), evaluated on a grid
    model = LinearGaussian(torch.tensor([0.5], dtype=torch.float64), torch.tensor([[2.0]], dtype=torch.float64),
                           torch.tensor([[1.3]], dtype=torch.float64), torch.tensor([[0.7]], dtype=torch.float64))
    x = torch.tensor([1.1], dtype=torch.float64)
    z = torch.linspace(-15, 15, 300001, dtype=torch.float64)[:, None]
    w = torch.exp(model.log_prior(z) + model.log_lik(x, z))
    dz = 30 / 300000
    mean = (w * z[:, 0]).sum() / w.sum()
    var = (w * (z[:, 0] - mean) ** 2).sum() / w.sum()
    pm, pS = model.posterior(x)
    assert abs(mean.item() - pm.item()) < 1e-8 and abs(var.item() - pS.item()) < 1e-8
    assert abs(math.log(w.sum().item() * dz) - model.log_marginal(x).item()) < 1e-8


@pytest.mark.parametrize("kl", ["standard", "charbonnier"])
@pytest.mark.parametrize("x, sigma, lam", [(2.0, 1.0, 1.0), (0.5, 0.7, 3.0), (4.0, 1.5, 0.2)])
def test_toy_vae_optimum_matches_numerical_minimum(kl, x, sigma, lam):
    f = lambda p: toy_vae_objective(p[0], p[1], x, sigma, lam, kl)  # noqa: E731
    res = optimize.minimize(f, x0=np.array([0.0, 0.0]), method="Nelder-Mead",
                            options={"xatol": 1e-10, "fatol": 1e-14, "maxiter": 20000})
    mu, var = toy_vae_optimum(x, sigma, lam, kl)
    assert abs(mu - res.x[0]) < 1e-5 and abs(math.log(var) - res.x[1]) < 1e-4


def test_toy_vae_charbonnier_optimum_sits_closer_to_the_data():
    mu_std, var_std = toy_vae_optimum(2.0, 1.0, 1.0, "standard")
    mu_psi, var_psi = toy_vae_optimum(2.0, 1.0, 1.0, "charbonnier")
    assert (mu_std, var_std) == (1.0, 0.5)  # closed form x/(1+lam s^2), lam s^2/(1+lam s^2)
    assert 1.0 < mu_psi < 2.0 and var_psi < var_std  # weaker pull towards N(0, 1)


def test_sine_sequences_shape_determinism_and_shared_mixing():
    a = sine_sequences(5, 20, x_dim=4, generator=torch.Generator().manual_seed(0))
    b = sine_sequences(5, 20, x_dim=4, generator=torch.Generator().manual_seed(0))
    assert a.shape == (5, 20, 4) and a.dtype == torch.float32
    assert torch.equal(a, b)
    # without noise every frame lies in the row span of the (n_waves, x_dim) mixing matrix: two sets drawn
    # from different generators with the same mix_seed span the same 2-D subspace, another mix_seed does not
    def frames(gseed, mix_seed):
        x = sine_sequences(20, 30, x_dim=4, noise=0.0, generator=torch.Generator().manual_seed(gseed),
                           mix_seed=mix_seed)
        return x.reshape(-1, 4).double()
    assert torch.linalg.matrix_rank(torch.cat([frames(1, 0), frames(2, 0)]), rtol=1e-5).item() == 2
    assert torch.linalg.matrix_rank(torch.cat([frames(1, 0), frames(2, 1)]), rtol=1e-5).item() == 4


def test_seq_vae_shapes_and_training_smoke():
    torch.set_num_threads(1)  # tiny GRUs: one thread is faster, and the test machine is shared
    x = sine_sequences(32, 12, generator=torch.Generator().manual_seed(0))
    model = SeqVAE(6, z_dim=3, hidden=8)
    pred, mu, logvar = model(x)
    assert pred.shape == (32, 11, 6) and mu.shape == logvar.shape == (32, 11, 3)
    _, hist = train_seq_vae(x, x, "standard", steps=4, z_dim=3, hidden=8, batch_size=8, eval_every=2, progress=False)
    assert hist["step"] == [0, 2, 4]
    assert len(hist["kl_per_dim"]) == 3 and hist["kl_per_dim"][0].shape == (3,)
    assert all(0 <= a <= 3 for a in hist["active_units"])


def test_expected_elbo_and_log_marginal_match_averages_over_x(step):
    model, _ = step
    g = torch.Generator().manual_seed(5)
    x_mean, x_cov = model.marginal()
    xs = x_mean + torch.randn(4000, 1, generator=g, dtype=torch.float64) @ torch.linalg.cholesky(x_cov).T
    n = model.m0.shape[0]
    qm = model.m0 + 0.2 * torch.randn(n, generator=g, dtype=torch.float64)
    qS = 0.05 * _random_spd(n, g)
    for fn, avg in [
        (lambda: model.expected_elbo(qm, qS), torch.stack([model.elbo(x, qm, qS) for x in xs])),
        (model.expected_log_marginal, model.log_marginal(xs)),
    ]:
        assert abs(fn().item() - avg.mean().item()) < 4 * avg.std().item() / math.sqrt(len(xs))
    # the best x-independent q is the posterior at the mean observation (notebook 03, Exercise 3)
    pm, pS = model.posterior(x_mean)
    best = model.expected_elbo(pm, pS).item()
    for _ in range(5):
        assert model.expected_elbo(pm + 0.1 * torch.randn(n, generator=g, dtype=torch.float64), pS).item() < best
        assert model.expected_elbo(pm, pS * (1.3 + torch.rand(1, generator=g, dtype=torch.float64))).item() < best
    assert model.expected_elbo(pm, pS).item() < model.expected_log_marginal().item()


def test_motion_windows_on_real_clips():
    from lab.data import load_sample
    from lab.train import prepare_clips

    clips = prepare_clips([load_sample("walk")], mirror=False)  # (T, 135) canonical features
    n_frames = clips[0].shape[0]
    w = motion_windows(clips, T=10, stride=3)
    assert w.shape == (len(range(0, n_frames - 10 + 1, 3)), 10, 135) and w.dtype == torch.float32
    assert torch.equal(w[:, 0, :2], torch.zeros(w.shape[0], 2))  # every window starts at x = y = 0
    k = 2  # window 2 starts at frame 6: same motion, pelvis x, y shifted by frame 6's
    torch.testing.assert_close(w[k, :, 2:], clips[0][6:16, 2:])
    torch.testing.assert_close(w[k, :, :2], clips[0][6:16, :2] - clips[0][6, :2])
    assert w[:, -1, :2].abs().max() > 0.1  # the walker does move within a window
    with pytest.raises(ValueError, match="no clip has"):
        motion_windows(clips, T=n_frames + 1)
    with pytest.raises(ValueError, match="T >= 2"):
        motion_windows(clips, T=1)
