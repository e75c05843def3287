"""lab.eval.metrics on signals whose answers are known."""

import math

import numpy as np
import pytest
import torch

from lab.eval import metrics as M


def smooth_motion(T=240, D=12, seed=0):
    """Band-limited 'motion': a few low-frequency sinusoids per feature, plus an offset."""
    rng = np.random.default_rng(seed)
    t = np.arange(T)[:, None]
    x = rng.normal(size=(1, D))
    for k in range(1, 4):
        x = x + rng.normal(size=(1, D)) * np.sin(2 * np.pi * k * t / T + rng.uniform(0, 6, size=(1, D)))
    return x


# --- representation ------------------------------------------------------------------------
def test_e_rec_and_e_trec_known_values():
    target = torch.zeros(2, 10, 135)
    pred = target.clone()
    pred[..., :3] += 0.3  # translation off by a constant 0.3
    pred[..., 3:] += 0.1  # pose off by 0.1
    assert M.e_rec(pred, target) == pytest.approx(0.4)
    assert M.e_trec(pred, target) == pytest.approx(0.0)  # a constant offset has no time difference
    ramp = target.clone()
    ramp[..., 3:] = torch.arange(10.0)[:, None] * 0.01  # pose drifts 0.01 per frame
    assert M.e_trec(ramp, target) == pytest.approx(0.01)
    assert M.neg_log_p(0.4, 0.01, 0.02, lambda_ts=5, lambda_kl=1) == pytest.approx(0.47)
    with pytest.raises(ValueError):
        M.e_rec(pred[:, 1:], target)


# --- frequency -----------------------------------------------------------------------------
def test_identical_spectra_give_zero():
    x = smooth_motion()
    assert M.pser(x, x) == pytest.approx(0.0, abs=1e-12)
    assert M.pskld(x, x) == pytest.approx(0.0, abs=1e-12)
    assert M.pskld_reverse(x, x) == pytest.approx(0.0, abs=1e-12)
    # the spectrum ignores phase: a time-reversed (or circularly shifted) clip has the same one
    assert M.pser(np.roll(x, 17, axis=0), x) == pytest.approx(0.0, abs=1e-9)
    assert M.pskld(x[::-1], x) == pytest.approx(0.0, abs=1e-9)


def test_white_noise_positive_frozen_negative():
    x = smooth_motion()
    rng = np.random.default_rng(1)
    noise = rng.normal(size=x.shape)
    frozen = np.repeat(x[:1], len(x), axis=0)
    assert M.pser(noise, x) > 0.5
    assert M.pser(x + 0.3 * rng.normal(size=x.shape), x) > 0  # noisy motion: flatter spectrum
    assert M.pser(frozen, x) < -0.9  # all power at DC: entropy ~ 0, PSER ~ -1
    assert M.pskld(noise, x) > 0 and M.pskld(frozen, x) > 0
    assert M.pskld(noise, x) != pytest.approx(M.pskld_reverse(noise, x))  # KL is not symmetric


def test_entropy_bounds_and_spectrum_normalised():
    T = 128
    rng = np.random.default_rng(2)
    p = M.power_spectrum(rng.normal(size=(T, 3)))
    np.testing.assert_allclose(p.sum(0), 1.0)
    h_const = M.ps_entropy(np.ones((T, 1)))[0]
    assert h_const < 1e-4  # all power at f = 0
    # a flat spectrum has maximal entropy log T: an impulse has |FFT| = 1 in every bin
    impulse = np.zeros((T, 1))
    impulse[5] = 1.0
    assert M.ps_entropy(impulse)[0] == pytest.approx(math.log(T), rel=1e-6)


def test_zero_features_of_the_reference_are_skipped():
    x = smooth_motion(D=4)
    ref = np.concatenate([x, np.zeros((len(x), 2))], axis=1)  # two locked (identically 0) features
    gen = np.concatenate([x, 1e-3 * np.random.default_rng(3).normal(size=(len(x), 2))], axis=1)
    assert M.active_features(ref).tolist() == [True] * 4 + [False] * 2
    assert M.pser(gen, ref) == pytest.approx(0.0, abs=1e-12)
    f = M.frequency_metrics(gen, ref)
    assert f["pser"] == pytest.approx(0.0, abs=1e-12) and f["pskld"] == pytest.approx(0.0, abs=1e-12)
    with pytest.raises(ValueError, match="same"):
        M.pser(gen[:-1], ref)
    with pytest.raises(ValueError, match="active"):
        M.pser(gen, np.zeros_like(ref))


def test_frequency_metrics_accept_torch():
    x = torch.as_tensor(smooth_motion())
    g = x + 0.2 * torch.randn(x.shape, generator=torch.Generator().manual_seed(0), dtype=x.dtype)
    f = M.frequency_metrics(g, x)
    assert set(f) == {"pser", "pskld", "pskld_reverse"}
    assert f["pser"] == pytest.approx(M.pser(g.numpy(), x.numpy()))
    assert f["pskld"] == pytest.approx(M.pskld(g, x)) and f["pskld_reverse"] == pytest.approx(M.pskld_reverse(g, x))


# --- diversity -------------------------------------------------------------------------------
def test_diversity_and_apd_known_values():
    base = np.zeros((10, 4))
    same = np.stack([base, base, base])
    assert M.diversity(same) == 0.0 and M.apd(same) == 0.0
    # samples at -1, 0, +1 in every entry: population std = sqrt(2/3)
    s = np.stack([base - 1, base, base + 1])
    assert M.diversity(s) == pytest.approx(math.sqrt(2 / 3))
    # pairwise per-frame distances: |1| * 2 (D=4 entries of 1 -> norm 2), 2, 4 -> mean 8/3
    assert M.apd(s) == pytest.approx(8 / 3)
    assert M.apd(s, per_frame=False) == pytest.approx(8 / 3 * math.sqrt(10))
    with pytest.raises(ValueError):
        M.diversity(base[None])


# --- beyond the paper ------------------------------------------------------------------------
def _walker(T=120, fps=30.0, glide=0.0):
    """Two 'feet' (J=2, Z up): foot 0 planted at the origin, foot 1 lifted 0.3 m; the body glides
    along X at ``glide`` m/s."""
    t = np.arange(T) / fps
    p = np.zeros((T, 2, 3))
    p[:, 1, 2] = 0.3
    p[:, :, 0] += glide * t[:, None]
    return p


def test_foot_skating():
    assert M.foot_skating(_walker(), 30.0, foot_joints=(0, 1)) == pytest.approx(0.0)
    assert M.foot_skating(_walker(glide=1.0), 30.0, foot_joints=(0, 1)) == pytest.approx(1.0)
    # the lifted foot moves but is never in contact with the ground at z = 0, so it does not count
    p = _walker()
    p[:, 1, 0] = np.arange(len(p)) * 0.1
    assert M.foot_skating(p, 30.0, foot_joints=(0, 1), ground=0.0) == pytest.approx(0.0)
    # default ground = each joint's own lowest height: a foot that swings (lowest at mid-swing)
    # only counts near its lowest point
    h = np.abs(np.sin(np.arange(len(p)) / 30.0 * np.pi)) * 0.3  # touches down once a second
    p[:, 1, 2] = h
    contact = M.foot_contacts(p[:, :, 2])
    assert contact[:, 0].all() and 0 < contact[:, 1].mean() < 0.2


def test_loop_score_periodic_vs_random():
    fps, T = 30.0, 1800
    rng = np.random.default_rng(4)
    cycle = rng.normal(size=(120, 6))  # a 4-second pattern repeated exactly
    looping = np.tile(cycle, (T // 120, 1))
    out = M.loop_score(looping, fps, min_lag_s=3.0)
    assert out["score"] == pytest.approx(1.0, abs=1e-9)
    assert out["lag_s"] == pytest.approx(4.0)
    # a random walk does not come back to itself
    walk = np.cumsum(rng.normal(size=(T, 6)), axis=0)
    assert M.loop_score(walk, fps)["score"] < 0.5
    assert M.loop_score(np.zeros((T, 6)), fps)["score"] == 0.0  # frozen: freeze_score's job
    r = M.autocorrelation(looping, 10)
    assert r[0] == pytest.approx(1.0)


def test_freeze_score():
    fps = 30.0
    rng = np.random.default_rng(5)
    frozen = np.repeat(rng.normal(size=(1, 5, 3)), 90, axis=0)
    assert M.freeze_score(frozen, fps) == 1.0
    moving = frozen + np.sin(np.arange(90) / fps * 2 * np.pi)[:, None, None] * 0.2
    assert M.freeze_score(moving, fps) == 0.0
    both = np.concatenate([moving, moving[-1:].repeat(90, axis=0)])  # moves 3 s, then stands 3 s
    assert 0.3 < M.freeze_score(both, fps) < 0.7
    e = M.motion_energy(frozen + 0.1 * np.arange(90)[:, None, None] / fps * np.array([1.0, 0, 0]), fps)
    np.testing.assert_allclose(e, 0.1)  # every joint moves at 0.1 m/s
