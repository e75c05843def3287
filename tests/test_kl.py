"""Tests for lab.losses.kl: the Charbonnier penalty, the Gaussian KL, the KL loss modes, active units."""

import math

import pytest
import torch
from torch.distributions import Normal, kl_divergence

from lab.losses.kl import (
    KL_MODES,
    active_units,
    charbonnier,
    charbonnier_grad,
    charbonnier_naive,
    kl_loss,
    kl_normal,
    kl_per_dim,
)


def test_charbonnier_matches_naive_for_moderate_s():
    s = torch.linspace(-50, 50, 10001, dtype=torch.float64)
    torch.testing.assert_close(charbonnier(s), charbonnier_naive(s), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("dtype, s", [(torch.float64, 1e-8), (torch.float32, 1e-4), (torch.float64, 1e-150)])
def test_charbonnier_is_accurate_where_naive_underflows(dtype, s):
    x = torch.tensor(s, dtype=dtype)
    assert charbonnier_naive(x).item() == 0.0  # 1 + s^2 rounds to 1
    exact = s * s / (math.sqrt(1 + s * s) + 1)  # = s^2/2 to all digits here
    assert abs(charbonnier(x).item() - exact) / exact < 1e-6


def test_charbonnier_large_s_is_finite_and_close_to_s_minus_1():
    s = torch.tensor([1e3, 1e6, 1e100], dtype=torch.float64)
    out = charbonnier(s)
    assert torch.isfinite(out).all()
    torch.testing.assert_close(out, s - 1, rtol=1e-6, atol=0.0)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_charbonnier_below_identity_on_dense_grid(dtype):
    s = torch.cat([torch.zeros(1), torch.logspace(-30, 30, 200_001), torch.linspace(0, 100, 200_001)]).to(dtype)
    psi = charbonnier(s)
    assert (psi <= s).all()
    assert (psi >= 0).all()
    # and the two-sided sandwich max(0, s - 1) <= Psi(s) <= min(s, s^2/2)
    normal = s > 1e-18  # below that s^2 is subnormal in float32 and rounds either way
    assert (psi[normal] <= s[normal] * s[normal] / 2).all()
    assert (psi >= s - 1).all()


def test_charbonnier_is_even_and_zero_at_zero():
    s = torch.linspace(0, 5, 101, dtype=torch.float64)
    torch.testing.assert_close(charbonnier(s), charbonnier(-s))
    assert charbonnier(torch.tensor(0.0)).item() == 0.0


def test_charbonnier_grad_matches_autograd_and_is_nonnegative_on_s_ge_0():
    s = torch.cat([torch.logspace(-8, 4, 500, dtype=torch.float64), -torch.logspace(-8, 4, 50, dtype=torch.float64)])
    s.requires_grad_(True)
    (g,) = torch.autograd.grad(charbonnier(s).sum(), s)
    torch.testing.assert_close(g, charbonnier_grad(s.detach()), rtol=1e-12, atol=1e-15)
    pos = s.detach() > 0
    assert (g[pos] > 0).all() and (g[pos] < 1).all()  # sign: +s/sqrt(1+s^2), not the paper's minus


def test_charbonnier_gradcheck():
    s = torch.tensor([1e-3, 0.5, 2.0, 30.0], dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(charbonnier, (s,))


def test_kl_normal_matches_torch_distributions():
    g = torch.Generator().manual_seed(0)
    mu = torch.randn(4, 7, 3, generator=g, dtype=torch.float64)
    logvar = 2 * torch.randn(4, 7, 3, generator=g, dtype=torch.float64)
    ref = kl_divergence(Normal(mu, torch.exp(0.5 * logvar)), Normal(torch.zeros_like(mu), torch.ones_like(mu)))
    out = kl_normal(mu, logvar)
    assert out.shape == mu.shape
    torch.testing.assert_close(out, ref)
    assert (out >= 0).all()


def test_kl_normal_zero_at_standard_normal():
    z = torch.zeros(5)
    assert torch.equal(kl_normal(z, z), torch.zeros(5))


def _handmade():
    # B=2, T=2, D=1. Only mu varies, logvar = 0, so KL = mu^2 / 2 elementwise.
    mu = torch.tensor([[[1.0], [2.0]], [[0.0], [0.0]]], dtype=torch.float64)
    return mu, torch.zeros_like(mu)  # per-element KL: [[0.5, 2.0], [0, 0]] -> sums 2.5 and 0


def test_kl_loss_modes_on_handmade_input():
    mu, logvar = _handmade()
    psi = lambda s: math.sqrt(1 + s * s) - 1  # noqa: E731
    assert kl_loss(mu, logvar, "standard").item() == pytest.approx((2.5 + 0.0) / 2)
    assert kl_loss(mu, logvar, "charbonnier_sequence").item() == pytest.approx((psi(2.5) + psi(0.0)) / 2)
    assert kl_loss(mu, logvar, "charbonnier_mean").item() == pytest.approx(psi(2.5 / 4))
    assert kl_loss(mu, logvar).item() == kl_loss(mu, logvar, "charbonnier_sequence").item()  # default


def test_kl_loss_sequence_mode_is_below_standard_and_differs_from_mean_mode():
    g = torch.Generator().manual_seed(1)
    mu = torch.randn(8, 10, 4, generator=g)
    logvar = 0.3 * torch.randn(8, 10, 4, generator=g)
    std = kl_loss(mu, logvar, "standard")
    seq = kl_loss(mu, logvar, "charbonnier_sequence")
    mean = kl_loss(mu, logvar, "charbonnier_mean")
    assert seq <= std
    assert std - seq <= 1.0 + 1e-6  # Psi(s) >= s - 1
    assert mean < seq / 10  # per-element scale: ~T*D times smaller
    plain_mean = kl_loss(mu, logvar, "standard_mean")
    torch.testing.assert_close(plain_mean, kl_normal(mu, logvar).mean())
    torch.testing.assert_close(mean, charbonnier(plain_mean))  # the same per-element KL, with and without Psi


def test_kl_loss_rejects_bad_input():
    with pytest.raises(ValueError, match="unknown kl_loss mode"):
        kl_loss(torch.zeros(1, 1, 1), torch.zeros(1, 1, 1), "nope")
    with pytest.raises(ValueError, match=r"\(B, T, D\)"):
        kl_loss(torch.zeros(3, 2), torch.zeros(3, 2))
    assert set(KL_MODES) == {"standard", "charbonnier_sequence", "charbonnier_mean", "standard_mean"}


def test_kl_per_dim():
    mu = torch.zeros(3, 4, 2)
    mu[..., 1] = 2.0
    torch.testing.assert_close(kl_per_dim(mu, torch.zeros_like(mu)), torch.tensor([0.0, 2.0]))


def test_active_units_counts_constructed_data():
    g = torch.Generator().manual_seed(0)
    N = 5000
    mu = torch.zeros(N, 5)
    mu[:, 0] = torch.randn(N, generator=g)  # variance ~1: active
    mu[:, 1] = 0.3 * torch.randn(N, generator=g)  # variance ~0.09: active
    mu[:, 2] = 0.05 * torch.randn(N, generator=g)  # variance ~0.0025: inactive at 1e-2
    mu[:, 3] = 7.0  # constant offset: inactive (a collapsed unit need not sit at 0)
    # column 4 stays 0: inactive
    assert active_units(mu) == 2
    assert active_units(mu, threshold=1e-3) == 3
    # (B, T, D) input flattens its leading dims
    assert active_units(mu.reshape(50, 100, 5)) == 2


def test_active_units_rejects_bad_shapes():
    with pytest.raises(ValueError):
        active_units(torch.zeros(5))
    with pytest.raises(ValueError):
        active_units(torch.zeros(1, 3))
