"""The Q / VQ / S baselines: interface, teacher forcing == stepping, causality, KL, training."""

import pytest
import torch

from lab.losses.kl import kl_normal
from lab.models import MODEL_REGISTRY, load_checkpoint
from lab.models.baselines import STCN, QuaterNetConfig, QuaterNetRNN, STCNConfig
from lab.models.vrnn_step import project_6d


def tiny(kind, **kw):
    if kind == "Q":
        return QuaterNetRNN(QuaterNetConfig(hidden=16, stochastic=False, **kw))
    if kind == "VQ":
        return QuaterNetRNN(QuaterNetConfig(hidden=16, noise=4, **kw))
    return STCN(STCNConfig(channels=8, levels=4, latent=3, latent_hidden=8, dec_hidden=16, **kw))


def features(B=2, T=12, seed=0):
    """Random but valid features: a pelvis path and orthonormal 6D (from random rotations)."""
    from lab.geometry.rotations import axis_angle_to_matrix, matrix_to_rot6d

    g = torch.Generator().manual_seed(seed)
    aa = 0.3 * torch.randn(B, T, 22, 3, generator=g)
    r6 = matrix_to_rot6d(axis_angle_to_matrix(aa)).reshape(B, T, -1)
    trans = torch.cumsum(0.02 * torch.randn(B, T, 3, generator=g), 1)
    return torch.cat([trans, r6], -1)


def fitted(model, x):
    model.fit_normalization(list(x))
    return model.eval()


@pytest.mark.parametrize("kind", ["Q", "VQ", "S"])
def test_registered_and_shapes(kind):
    m = fitted(tiny(kind), features())
    assert MODEL_REGISTRY[type(m).__name__] is type(m)
    out = m(features())
    assert out.pred.shape == (2, 11, 135)
    if kind == "Q":
        assert m.noise_dim == 0 and out.posteriors == []
    else:
        (mu, lv), = out.posteriors
        assert mu.shape == lv.shape == (2, 11, m.noise_dim)
    with pytest.raises(ValueError, match="135"):
        m(torch.zeros(2, 5, 10))


@pytest.mark.parametrize("kind", ["Q", "VQ", "S"])
def test_step_matches_teacher_forcing(kind):
    """Stepping through a clip with the same noise gives forward()'s predictions (their 6D made
    orthonormal, as step feeds its own output back)."""
    kw = {}
    if kind == "S":
        kw["sample_from"] = "posterior"  # forward samples the posterior
    torch.manual_seed(0)
    x = features(T=20)  # longer than the tiny STCN's 16-frame receptive field
    m = fitted(tiny(kind, **kw), x)
    eps = torch.randn(2, 19, max(m.noise_dim, 1))[..., : m.noise_dim]
    with torch.no_grad():
        pred = m(x, eps=eps if m.noise_dim else None).pred
        state = m.init_state(2)
        steps = []
        for t in range(19):
            y, state = m.step(x[:, t], state, eps[:, t] if m.noise_dim else None)
            steps.append(y)
    torch.testing.assert_close(torch.stack(steps, 1), project_6d(pred.flatten(0, 1)).unflatten(0, pred.shape[:2]),
                               atol=1e-5, rtol=1e-4)


def test_stcn_is_causal_with_receptive_field_2_to_the_levels():
    m = fitted(tiny("S"), features(T=40))
    assert m.config.receptive_field == 16
    x = features(B=1, T=40)
    eps = torch.zeros(1, 39, m.noise_dim)
    with torch.no_grad():
        base = m(x, eps=eps).pred
        x2 = x.clone()
        x2[:, 20, 3:] += 0.5  # change the pose of frame 20 (index)
        diff = (m(x2, eps=eps).pred - base).abs().amax(-1)[0]
    # pred[t] predicts frame t+1 from frames <= t: unaffected before t = 20, and frame 20 is
    # out of sight once t - 20 >= 16 (the receptive field)
    assert diff[:20].max() == 0
    assert diff[20] > 0 and diff[20 + 15] > 0
    assert diff[20 + 16 :].max() == 0


def test_stcn_kl_in_prior_coordinates_is_kl_q_p():
    m = fitted(tiny("S"), features())
    out = m(features())
    (qm, qv), (pm, pv) = out.extras["q"], out.extras["p"]
    analytic = 0.5 * (pv - qv + (qv.exp() + (qm - pm) ** 2) / pv.exp() - 1)
    (rm, rv), = out.posteriors
    torch.testing.assert_close(kl_normal(rm, rv), analytic, atol=1e-5, rtol=1e-4)


def test_vq_alpha_residual_and_q_deterministic():
    x = features(T=10)
    q = fitted(tiny("Q"), x)
    with torch.no_grad():
        a, b = q(x).pred, q(x).pred
    assert torch.equal(a, b)  # Q has no noise
    vq = fitted(tiny("VQ", alpha=0.0), x)
    with torch.no_grad():
        assert not torch.equal(vq(x).pred, vq(x).pred)  # VQ samples
    with pytest.raises(ValueError, match="alpha"):
        QuaterNetConfig(alpha=1.0)
    with pytest.raises(ValueError, match="sample_from"):
        STCNConfig(sample_from="x")


@pytest.mark.parametrize("kind", ["Q", "VQ", "S"])
def test_trains_and_checkpoints(kind, tmp_path):
    """lab.train.train lowers the model's own objective on fixed windows and fixed noise; the
    checkpoint reloads to the same predictions."""
    import lab.data
    from lab.losses import total_loss
    from lab.train import TrainConfig, prepare_clips, train

    clips = prepare_clips(lab.data.load_split("train"))
    m = tiny(kind, alpha=0.0)  # without the residual the untrained error is large: learning shows
    batch = torch.stack([c[:24] for c in clips])  # fixed windows to judge on
    g = torch.Generator().manual_seed(1)
    eps = torch.randn(len(batch), 23, m.noise_dim, generator=g) if m.noise_dim else None
    cfg = TrainConfig(steps=40, batch_size=8, seq_len=24, lr=1e-2, lambda_vp=0.0, seed=0,
                      kl_mode="standard" if kind == "S" else "charbonnier_sequence")

    def objective():
        with torch.no_grad():
            return float(total_loss(m.eval()(batch, eps=eps), batch[:, 1:], cfg.loss_config())["loss"])

    m.fit_normalization(clips)
    before = objective()
    res = train(m, clips, cfg, progress=False)
    assert objective() < 0.95 * before  # it learns
    path = tmp_path / "m.pt"
    res.save(path)
    m2 = load_checkpoint(path)
    with torch.no_grad():
        torch.testing.assert_close(m2(batch, eps=eps).pred, m(batch, eps=eps).pred)
