"""Model shapes, alpha-residual math, cross-conditioning, step == forward, losses, KL modes."""

import dataclasses
import math

import pytest
import torch

from lab.geometry.rotations import matrix_to_rot6d, rot6d_to_matrix
from lab.losses import LossConfig, kl_term, reconstruction_loss, total_loss
from lab.losses.kl import kl_loss
from lab.models import (
    MODEL_REGISTRY,
    ModelOutput,
    PosePrior,
    SequenceModel,
    TwoStreamVRNN,
    VRNNConfig,
    load_checkpoint,
    save_checkpoint,
)
from lab.models.common import (
    alpha_residual,
    features_heading,
    heading_repr,
    integrate_heading_repr,
    normalize_6d,
    residual_base,
    rotate_features_z,
    velocity_repr,
)
from lab.models.pose_prior import pose_prior_loss
from lab.models.vrnn import OPTIONS, REMOVED_OPTIONS, fit_linear_forecast
from lab.models.vrnn_step import project_6d

TINY = dict(trans_embed=8, pose_embed=16, trans_hidden=16, pose_hidden=24, trans_latent=4, pose_latent=6)


def _model(**kw):
    torch.manual_seed(0)
    m = TwoStreamVRNN(VRNNConfig(**{**TINY, **kw}))
    # non-trivial statistics, so normalisation is exercised
    m.feat_mean.uniform_(-0.1, 0.1)
    m.feat_std.uniform_(0.5, 1.5)
    return m.eval()


def _x(B=3, T=7):
    g = torch.Generator().manual_seed(1)
    return torch.randn(B, T, 135, generator=g) * 0.3


def test_registry_and_interface():
    assert MODEL_REGISTRY["TwoStreamVRNN"] is TwoStreamVRNN
    m = _model()
    assert isinstance(m, SequenceModel) and m.noise_dim == 10


def test_every_model_config_carries_the_representation_choices():
    """A model's config inherits FeatureConfig (training and rollout read floor_height and
    rotate_z from it): the registered ones do, and a model or a registration without is refused
    by name, not left to fail deep inside a rollout."""
    from lab.models import register_model
    from lab.motion.features import FeatureConfig

    assert all(issubclass(cls.config_class, FeatureConfig) for cls in MODEL_REGISTRY.values())

    @dataclasses.dataclass
    class PlainConfig:
        width: int = 4

    class Plain(SequenceModel):
        config_class = PlainConfig

    with pytest.raises(TypeError, match="Plain's config PlainConfig must inherit lab.motion.features.FeatureConfig"):
        Plain(PlainConfig())
    with pytest.raises(TypeError, match="Plain.config_class must inherit lab.motion.features.FeatureConfig"):
        register_model(Plain)
    assert "Plain" not in MODEL_REGISTRY


@pytest.mark.parametrize("rnn", ["gru", "lstm"])
def test_forward_shapes(rnn):
    m = _model(rnn=rnn)
    out = m(_x())
    assert isinstance(out, ModelOutput)
    assert out.pred.shape == (3, 6, 135)
    (mu_t, lv_t), (mu_p, lv_p) = out.posteriors
    assert mu_t.shape == lv_t.shape == (3, 6, 4) and mu_p.shape == lv_p.shape == (3, 6, 6)
    with pytest.raises(ValueError, match=r"\(B, T>=2, 135\)"):
        m(torch.zeros(3, 1, 135))


def test_config_validation():
    with pytest.raises(ValueError, match="rnn"):
        VRNNConfig(rnn="rnn")
    with pytest.raises(ValueError, match="alpha"):
        VRNNConfig(alpha=1.0)
    paper = VRNNConfig.paper_scale()
    assert paper.pose_hidden == 1000 and TwoStreamVRNN(paper).num_parameters() > 10 * TwoStreamVRNN().num_parameters()


def test_alpha_residual_math():
    x, f = torch.randn(5), torch.randn(5)
    assert torch.allclose(alpha_residual(x, f, 0.9), 0.9 * x + 0.1 * f)
    assert torch.equal(alpha_residual(x, f, 0.0), f)
    # In the model: same weights, alpha = 0.9 vs alpha = 0 -> the pose part obeys
    # pred_0.9 = 0.9 x_prev + 0.1 pred_0 (the normalisation is affine), the translation does it on (dx, dy, z)
    x = _x()
    eps = torch.randn(3, 6, 10)
    v9 = _model(alpha=0.9)
    v0 = _model(alpha=0.0)
    v0.load_state_dict(v9.state_dict())
    q9, q0 = v9(x, eps).pred, v0(x, eps).pred
    assert torch.allclose(q9[..., 3:], 0.9 * x[:, :-1, 3:] + 0.1 * q0[..., 3:], atol=1e-5)
    assert not torch.allclose(q9, q0)
    r = velocity_repr(x)[:, :-1, :3]
    d9 = q9[..., :2] - x[:, :-1, :2]
    d0 = q0[..., :2] - x[:, :-1, :2]
    assert torch.allclose(d9, 0.9 * r[..., :2] + 0.1 * d0, atol=1e-5)
    assert torch.allclose(q9[..., 2], 0.9 * x[:, :-1, 2] + 0.1 * q0[..., 2], atol=1e-5)


def test_residual_base_is_the_last_frame_without_coefficients():
    r, r1, r2 = torch.randn(3, 4, 135).unbind(0)
    assert residual_base(r, r1, r2, None) is r
    coef = torch.randn(2, 135)
    assert torch.allclose(residual_base(r, r1, r2, coef), r + coef[0] * (r - r1) + coef[1] * (r1 - r2))
    assert torch.equal(residual_base(r, r1, r2, torch.zeros(2, 135)), r)


def test_cross_conditioning_is_wired():
    m = _model()
    x = _x()
    eps = torch.randn(3, 6, 10)
    base = m(x, eps).pred
    xt = x.clone()
    xt[:, :, :3] += 0.5  # change only the translation input
    out_t = m(xt, eps).pred
    assert (out_t[..., 3:] - base[..., 3:]).abs().max() > 1e-4  # pose output changed
    xp = x.clone()
    xp[:, :, 3:] += 0.5  # change only the pose input
    out_p = m(xp, eps).pred
    # translation output changed beyond the alpha-residual's direct dependence on its own input
    assert (out_p[..., :3] - base[..., :3]).abs().max() > 1e-4


@torch.no_grad()
def _teacher_forced_steps(m, x, eps):
    """step() fed the real frames x[:, t] (B, T, 135) with noise eps[:, t]: (B, T-1, 135) outputs."""
    state, steps = m.init_state(x.shape[0]), []
    for t in range(x.shape[1] - 1):
        y, state = m.step(x[:, t], state, eps[:, t])
        steps.append(y)
    return torch.stack(steps, 1)


def _projected(pred):
    """forward's predictions (B, T, 135) with their 6D made orthonormal, as step feeds its own back."""
    return project_6d(pred.flatten(0, 1)).unflatten(0, pred.shape[:2])


@pytest.mark.parametrize("rnn", ["gru", "lstm"])
@pytest.mark.parametrize("trans_input", ["velocity", "heading"])
@pytest.mark.parametrize("decoder_sees_frame", [False, True])
@pytest.mark.parametrize("residual", ["alpha", "linear_except_step"])
def test_step_matches_forward(rnn, trans_input, decoder_sees_frame, residual):
    m = _model(rnn=rnn, trans_input=trans_input, decoder_sees_frame=decoder_sees_frame, residual=residual)
    if residual != "alpha":  # a forecast whose both coefficients matter
        m.forecast_coef.copy_(torch.stack([torch.full((135,), 0.6), torch.full((135,), -0.3)]) * m._forecast_mask())
    x = _x()
    eps = torch.randn(3, 6, 10)
    ref = m(x, eps).pred
    assert torch.allclose(_teacher_forced_steps(m, x, eps), _projected(ref), atol=1e-5)


def _real_features(T=40):
    from lab.data import load_sample
    from lab.train import prepare_clips

    return prepare_clips([load_sample("walk")], mirror=False)[0][:T].double()


def test_heading_repr_is_heading_free_and_inverts():
    x = _real_features()[None]
    r = heading_repr(x)
    for angle in (0.7, -2.0, 3.1):  # the same motion facing elsewhere has the same representation
        c, s = torch.tensor(math.cos(angle)).double(), torch.tensor(math.sin(angle)).double()
        assert torch.allclose(heading_repr(rotate_features_z(x, c, s)), r, atol=1e-9)
    # integrating frame t+1's representation from frame t gives frame t+1 back
    assert torch.allclose(integrate_heading_repr(r[:, 1:], x[:, :-1]), x[:, 1:], atol=1e-9)
    # the displacement is 0 at the first frame, and the walk goes forward in the body frame
    assert torch.all(r[:, 0, :2] == 0)
    assert features_heading(x).shape == (*x.shape[:2], 2)
    assert float(r[0, 1:, :2].norm(dim=-1).mean()) > 0.01  # ~0.04 m per frame at 30 fps


def test_heading_of_real_walk_follows_the_path():
    x = _real_features()
    h = features_heading(x)
    path = x[-1, :2] - x[0, :2]
    mean_h = h.mean(0)
    cosang = float((path @ mean_h) / (path.norm() * mean_h.norm()))
    assert cosang > 0.9  # a forward walk goes where the body faces


@pytest.mark.parametrize("trans_input", ["velocity", "heading"])
def test_step_with_posterior_sees_next_decodes_prior_samples(trans_input):
    """With posterior_sees_next, generation draws z from N(0, I): step(eps) == forward(eps, from_prior)."""
    m = _model(trans_input=trans_input, decoder_sees_frame=True, posterior_sees_next=True)
    x = _x()
    eps = torch.randn(3, 6, 10)
    ref = m(x, eps=eps, from_prior=True).pred
    assert torch.allclose(_teacher_forced_steps(m, x, eps), _projected(ref), atol=1e-5)
    # the posterior does see the next frame: changing only the last frame moves the last posterior
    x2 = x.clone()
    x2[:, -1, 10:] += 0.5
    mu, mu2 = m(x).posteriors[1][0], m(x2).posteriors[1][0]
    assert torch.allclose(mu[:, :-1], mu2[:, :-1]) and (mu[:, -1] - mu2[:, -1]).abs().max() > 1e-4


def _ar_codes(B=64, T=400, Z=3, phi=(0.0, 0.9, 0.99), a=(0.5, 1.0, 1.5), n=(1.0, 0.5, 0.01), mean=(0.3, -1.0, 0.0)):
    """Posterior codes of the kind fit_latent_process models: mu = m + an AR(1) of variance a^2
    and lag-1 autocorrelation phi (started stationary), var = n^2."""
    g = torch.Generator().manual_seed(0)
    phi, a, n, mean = (torch.tensor(v, dtype=torch.float64) for v in (phi, a, n, mean))
    s = [a * torch.randn(B, Z, generator=g, dtype=torch.float64)]
    for _ in range(T - 1):
        s.append(phi * s[-1] + torch.sqrt(1 - phi**2) * a * torch.randn(B, Z, generator=g, dtype=torch.float64))
    return mean + torch.stack(s, 1), (n**2).expand(B, T, Z).clone(), (phi, a, n, mean)


def test_fitted_latent_process_moves_like_the_codes_it_was_fitted_to():
    """The ARMA(1, 1) recursion driven by one N(0, 1) per frame has the target's mean, variance
    a^2 + n^2 and autocovariance a^2 phi^k: a white dimension, a slow one with noise, and a
    nearly deterministic one (the step's codes in the shipped family)."""
    from lab.models.latent_process import fit_latent_process, latent_process_step

    mu, var, (phi, a, n, mean) = _ar_codes()
    p = fit_latent_process(mu, var)
    assert torch.allclose(p["phi"].double(), phi, atol=0.03) and torch.allclose(p["mean"].double(), mean, atol=0.1)
    g = torch.Generator().manual_seed(1)
    z, e, zs = p["mean"].expand(256, 3), torch.zeros(256, 3), []
    for _ in range(3000):
        eps = torch.randn(256, 3, generator=g)
        z, e = latent_process_step(z, e, eps, p["mean"], p["phi"], p["gain"], p["theta"]), eps
        zs.append(z)
    zs = torch.stack(zs[1000:], 1).double()  # past the start-up
    c = zs - zs.mean((0, 1))
    fitted_a2 = (mu - mu.mean((0, 1))).pow(2).mean((0, 1))  # what the fit saw
    for k in (0, 1, 5, 30):
        got = (c[:, k:] * c[:, : c.shape[1] - k]).mean((0, 1))
        want = fitted_a2 + n**2 if k == 0 else fitted_a2 * p["phi"].double() ** k
        assert torch.allclose(got, want, rtol=0.08, atol=0.01), (k, got, want)
    assert torch.allclose(zs.mean((0, 1)), p["mean"].double(), atol=0.05)
    # a white process is the N(0, I) prior: z = eps
    eps = torch.randn(4, 3)
    assert torch.equal(latent_process_step(torch.zeros(4, 3), torch.ones(4, 3), eps, 0.0, 0.0, 1.0, 0.0), eps)


def test_simulated_process_has_the_fitted_autocorrelation():
    """simulate_latent_process draws what generation draws, and autocorrelation reads it back:
    the fitted phi^k times the slow part's share of the variance; white draws have none."""
    from lab.models.latent_process import WHITE, autocorrelation, fit_latent_process, simulate_latent_process

    mu, var, _ = _ar_codes()
    p = fit_latent_process(mu, var)
    ac = autocorrelation(simulate_latent_process(p, 128, 1500, torch.Generator().manual_seed(0))[:, 300:], 10)
    a2 = (mu - mu.mean((0, 1))).pow(2).mean((0, 1)).float()
    share = a2 / (a2 + var.mean((0, 1)).float())
    assert torch.allclose(ac[0], torch.ones(3)) and torch.allclose(ac[10], share * p["phi"] ** 10, atol=0.05)
    white = {k: torch.full((3,), v) for k, v in WHITE.items()}
    assert autocorrelation(simulate_latent_process(white, 64, 200), 5)[1:].abs().max() < 0.05
    with pytest.raises(ValueError, match="autocorrelation"):
        autocorrelation(torch.zeros(2, 5, 3), 5)


def test_with_white_prior_draws_as_trained():
    m = _model(trans_input="heading", decoder_sees_frame=True, posterior_sees_next=True, prior_process="fitted")
    m.fit_prior_process(_x(B=16, T=30) * 3)
    white = m.with_white_prior()
    x, eps = _x(T=12), torch.randn(3, 11, 10)
    plain = _model(trans_input="heading", decoder_sees_frame=True, posterior_sees_next=True)
    assert torch.allclose(white(x, eps=eps, from_prior=True).pred, plain(x, eps=eps, from_prior=True).pred)
    assert (m(x, eps=eps, from_prior=True).pred - plain(x, eps=eps, from_prior=True).pred).abs().max() > 1e-5
    assert (m.z_phi > 0).any()  # the original keeps its process
    with pytest.raises(ValueError, match="with_white_prior"):
        plain.with_white_prior()


def test_timescale_stretches_the_slow_part_at_the_same_variances():
    """timescale k: phi -> phi^(1/k), so the stretched process's autocorrelation at lag k*j is the
    fitted one's at lag j; the mean and the variance (a^2 + n^2) stay; k < 1 is refused, and a
    model's prior_timescale reaches its fit."""
    from lab.models.latent_process import autocorrelation, fit_latent_process, simulate_latent_process

    mu, var, _ = _ar_codes()
    p1, p4 = fit_latent_process(mu, var), fit_latent_process(mu, var, timescale=4.0)
    assert torch.allclose(p4["phi"], p1["phi"] ** 0.25, atol=1e-6) and torch.equal(p4["mean"], p1["mean"])
    assert torch.equal(fit_latent_process(mu, var, timescale=1.0)["phi"], p1["phi"])
    z1 = simulate_latent_process(p1, 128, 1500, torch.Generator().manual_seed(0))[:, 300:]
    z4 = simulate_latent_process(p4, 128, 1500, torch.Generator().manual_seed(0))[:, 300:]
    assert torch.allclose(z4.var((0, 1)), z1.var((0, 1)), rtol=0.1)
    ac1, ac4 = autocorrelation(z1, 2), autocorrelation(z4, 8)
    assert torch.allclose(ac4[4], ac1[1], atol=0.05) and torch.allclose(ac4[8], ac1[2], atol=0.05)
    assert (ac4[1, 1:] > ac1[1, 1:] + 0.005).all()  # slower where there is a slow part
    for bad in (0.5, float("nan")):
        with pytest.raises(ValueError, match="timescale"):
            fit_latent_process(mu, var, timescale=bad)
    for bad in (0.5, "2"):
        with pytest.raises(ValueError, match="prior_timescale"):
            VRNNConfig(**TINY, posterior_sees_next=True, prior_process="fitted", prior_timescale=bad)
    # white draws ignore it: a config derived with prior_process="white" stays valid
    assert dataclasses.replace(VRNNConfig(**TINY, posterior_sees_next=True, prior_process="fitted",
                                          prior_timescale=3.0), prior_process="white").prior_timescale == 3.0
    x = _x(B=16, T=30) * 3
    phis = {}
    for k in (1.0, 3.0):
        m = _model(trans_input="heading", decoder_sees_frame=True, posterior_sees_next=True, prior_process="fitted",
                   prior_timescale=k)
        m.fit_prior_process(x)
        phis[k] = m.z_phi.clone()
    assert torch.allclose(phis[3.0], phis[1.0] ** (1 / 3), atol=1e-5)


def test_fitted_latent_process_rejects_bad_shapes():
    from lab.models.latent_process import fit_latent_process

    with pytest.raises(ValueError, match="fit_latent_process"):
        fit_latent_process(torch.zeros(2, 1, 3), torch.ones(2, 1, 3))
    with pytest.raises(ValueError, match="fit_latent_process"):
        fit_latent_process(torch.zeros(2, 5, 3), torch.ones(2, 5, 4))


@pytest.mark.parametrize("trans_input", ["velocity", "heading"])
def test_step_with_the_fitted_prior_process_decodes_its_samples(trans_input):
    """prior_process="fitted": step(eps) == forward(eps, from_prior), both running the process
    from its start, after fit_prior_process has moved it far from N(0, I); a model that cannot
    have the process says why."""
    m = _model(trans_input=trans_input, decoder_sees_frame=True, posterior_sees_next=True, prior_process="fitted")
    x = _x(T=12)
    white = m(x, eps=torch.randn(3, 11, 10), from_prior=True).pred
    p = m.fit_prior_process(_x(B=16, T=30) * 3)
    assert set(p) == {"mean", "phi", "gain", "theta"}
    assert (m.z_phi > 0).any() and not torch.equal(m.z_gain, torch.ones(10))
    eps = torch.randn(3, 11, 10)
    ref = m(x, eps=eps, from_prior=True).pred
    assert torch.allclose(_teacher_forced_steps(m, x, eps), _projected(ref), atol=1e-5)
    assert not torch.allclose(ref, white, atol=1e-3)
    with pytest.raises(ValueError, match="prior_process"):
        VRNNConfig(**TINY, prior_process="fitted")  # the paper's posterior has no N(0, I) prior to replace
    with pytest.raises(ValueError, match="prior_process"):
        VRNNConfig(**TINY, posterior_sees_next=True, prior_process="ar")
    with pytest.raises(ValueError, match="prior_process"):
        _model(posterior_sees_next=True).fit_prior_process(x)


def _zero_output_predictions(trans_input, residual, forecast_coef=None):
    """For a model with this residual: check step == forward (white and fitted prior process),
    then zero the output heads (f = every feature's mean) and return (n, r_pred), the normalised
    representation of the inputs (3, 7, 135) and of each one-step prediction (3, 6, 135).
    ``forecast_coef``: (2, 135) set into the fitted forecast's buffer."""
    for prior_process in ("white", "fitted"):
        m = _model(trans_input=trans_input, decoder_sees_frame=True, posterior_sees_next=True,
                   residual=residual, prior_process=prior_process)
        if forecast_coef is not None:
            m.forecast_coef.copy_(forecast_coef)
        x = _x()
        eps = torch.randn(3, 6, 10)
        assert torch.allclose(_teacher_forced_steps(m, x, eps), _projected(m.predict(x, eps)), atol=1e-5)
    with torch.no_grad():
        for head in (m.out_t[2], m.out_p[2]):
            head.weight.zero_(), head.bias.zero_()
    n = m.normalize(m.representation(x))
    pairs = torch.stack([x[:, :-1], m.predict(x, eps)], 2).flatten(0, 1)
    return n, m.normalize(m.representation(pairs))[:, 1].reshape(3, 6, 135)


@pytest.mark.parametrize("trans_input", ["velocity", "heading"])
def test_alpha_residual_pulls_the_last_frame(trans_input):
    """residual="alpha" (the paper): with a network output of 0 (every feature's mean) the
    prediction is 0.9 of the last frame, in normalised units."""
    n, r_pred = _zero_output_predictions(trans_input, "alpha")
    sl = slice(2, None)  # x, y are integrated, not represented
    assert torch.allclose(r_pred[..., sl], 0.9 * n[:, :-1, sl], atol=1e-4)


@pytest.mark.parametrize("trans_input", ["velocity", "heading"])
def test_linear_except_step_residual_pulls_its_fitted_forecast(trans_input):
    """residual="linear_except_step": x_i = alpha (x_{i-1} + a (x_{i-1} - x_{i-2}) + b (x_{i-2} -
    x_{i-3})) + (1 - alpha) f per feature, with the frames before a window's first equal to it
    (a = b = 0, the paper's pull, for the horizontal step, as the fit leaves it). step ==
    forward (white and fitted prior process); with f = 0 the prediction is 0.9 of that forecast."""
    g = torch.Generator().manual_seed(4)
    coef = torch.stack([torch.rand(135, generator=g) + 0.5, -0.6 * torch.rand(135, generator=g)])
    coef[:, [0, 1]] = 0
    n, r_pred = _zero_output_predictions(trans_input, "linear_except_step", coef)
    last = n[:, :-1]
    prev = torch.cat([n[:, :1], n[:, :-2]], 1)
    prev2 = torch.cat([n[:, :1], n[:, :1], n[:, :-3]], 1)
    want = 0.9 * (last + coef[0] * (last - prev) + coef[1] * (prev - prev2))
    sl = slice(2, None)  # x, y are integrated, not represented
    assert torch.allclose(r_pred[..., sl], want[..., sl], atol=1e-4)
    extrapolated = 0.9 * (2 * last - prev)
    assert not torch.allclose(r_pred[:, 2:, 3:], extrapolated[:, 2:, 3:], atol=1e-2)  # b matters from the third frame


def test_fit_linear_forecast_recovers_an_ar2_process_and_leaves_still_features_alone(tmp_path):
    """On changes that follow d_{i+1} = a d_i + b d_{i-1} + noise, the fit recovers (a, b) per
    feature; a feature that never moves gets (0, 0); windows too short for a fit are refused;
    fit_normalization fits the "linear" residual's buffer, and a checkpoint keeps it."""
    g = torch.Generator().manual_seed(0)
    a = torch.linspace(0.2, 1.6, 135)
    b = torch.linspace(-0.1, -0.7, 135)
    reps = []
    for _ in range(200):
        d = torch.zeros(60, 135, dtype=torch.float64)
        d[:2] = torch.randn(2, 135, generator=g, dtype=torch.float64)
        for i in range(2, 60):
            d[i] = a * d[i - 1] + b * d[i - 2] + 0.1 * torch.randn(135, generator=g, dtype=torch.float64)
        reps.append(torch.cat([torch.zeros(1, 135, dtype=torch.float64), d.cumsum(0)]))
    reps[0][:, 7] = 0.3
    for r in reps[1:]:
        r[:, 7] = 0.3  # feature 7 never moves
    coef = fit_linear_forecast(reps)
    keep = torch.arange(135) != 7
    assert coef.dtype == torch.float64
    assert torch.allclose(coef[0, keep], a.double()[keep], atol=0.05)
    assert torch.allclose(coef[1, keep], b.double()[keep], atol=0.05)
    assert coef[:, 7].abs().max() == 0
    with pytest.raises(ValueError, match="fit_linear_forecast"):
        fit_linear_forecast([torch.zeros(4, 135)])
    m = TwoStreamVRNN(VRNNConfig(**TINY, trans_input="heading", residual="linear_except_step"))
    extrapolation = torch.stack([torch.ones(135), torch.zeros(135)])
    extrapolation[0, :2] = 0
    assert torch.equal(m.forecast_coef, extrapolation)  # the linear extrapolation (but the step) until fitted
    clips = [c.float() for c in _real_features(T=40)[None]]
    m.fit_normalization(clips)
    fit = fit_linear_forecast([m.representation(c) for c in clips])
    assert m.forecast_coef[:, :2].abs().max() == 0  # the horizontal step keeps the pull on the last frame
    assert torch.equal(m.forecast_coef[:, 2:], fit[:, 2:]) and not torch.equal(m.forecast_coef[1], torch.zeros(135))
    save_checkpoint(tmp_path / "linear.pt", m)
    assert torch.equal(load_checkpoint(tmp_path / "linear.pt").forecast_coef, m.forecast_coef)
    alpha = TwoStreamVRNN(VRNNConfig(**TINY))
    assert alpha.forecast_coef is None and "forecast_coef" not in alpha.state_dict()  # a = b = 0: nothing to fit


def test_each_option_accepts_exactly_its_listed_values():
    """The values each option of VRNNConfig accepts, written out: adding one is a decision this
    test makes visible (every value is used by the shipped model or a stored result)."""
    assert OPTIONS == {"rnn": ("gru", "lstm"), "trans_input": ("velocity", "heading"),
                       "residual": ("alpha", "linear_except_step"), "prior_process": ("white", "fitted")}
    assert {f.name for f in dataclasses.fields(VRNNConfig)} == {
        "floor_height", "rotate_z", "rnn", "alpha", "trans_input", "trans_embed", "pose_embed", "trans_hidden",
        "pose_hidden", "trans_latent", "pose_latent", "decoder_sees_frame", "posterior_sees_next", "residual",
        "prior_process", "prior_timescale"}
    for name, allowed in OPTIONS.items():
        for value in allowed:
            if not (name == "prior_process" and value == "fitted"):
                VRNNConfig(**{name: value})
        with pytest.raises(ValueError, match=name):
            VRNNConfig(**{name: "acceleration"})
    for gone in ("absolute",):
        with pytest.raises(ValueError, match="trans_input"):
            VRNNConfig(trans_input=gone)
    with pytest.raises(ValueError, match="prior_timescale"):
        VRNNConfig(prior_timescale=0.5)


def test_a_checkpoint_that_recorded_a_removed_option_loads_only_at_its_kept_value(tmp_path):
    """Checkpoints written before an option was removed record it: at the one value the lab kept
    (REMOVED_OPTIONS) the file loads, and the same weights give the same predictions; any other
    value is a CheckpointError naming the file and the option."""
    from lab.models import CheckpointError
    from lab.models.validate import state_sha256

    m = _model()
    save_checkpoint(tmp_path / "m.pt", m)
    ck = torch.load(tmp_path / "m.pt", weights_only=True)
    ck["model_config"].update(REMOVED_OPTIONS)
    torch.save(ck, tmp_path / "old.pt")
    x, eps = _x(), torch.randn(3, 6, 10)
    assert torch.equal(load_checkpoint(tmp_path / "old.pt")(x, eps).pred, m(x, eps).pred)
    for name, other in (("learned_prior", True), ("skip", 0.5), ("height", "lowest_joint"), ("project_6d", False),
                        ("posterior_sees_change", True)):
        bad = dict(ck, model_config={**ck["model_config"], name: other})
        bad["state_sha256"] = state_sha256(bad["state_dict"])
        torch.save(bad, tmp_path / "bad.pt")
        with pytest.raises(CheckpointError, match=rf"bad.pt.*VRNNConfig.{name} = .*removed"):
            load_checkpoint(tmp_path / "bad.pt")


@pytest.mark.parametrize("posterior_sees_next", [False, True])
def test_heading_step_reuses_its_own_output_exactly(posterior_sees_next):
    """Fed its own output, step reuses the representation it computed; fed a copy, it recomputes
    it from the frame: the two free-running rollouts agree."""
    m = _model(trans_input="heading", decoder_sees_frame=True, posterior_sees_next=posterior_sees_next)
    x0 = _real_features()[:1].float()  # a real frame (orthonormal 6D), (1, 135)
    eps = torch.randn(40, 1, 10, generator=torch.Generator().manual_seed(3))
    runs = []
    for copy in (False, True):
        x, state, out = x0, m.init_state(1), []
        with torch.no_grad():
            for t in range(40):
                x, state = m.step(x.clone() if copy else x, state, eps[t])
                out.append(x)
        runs.append(torch.stack(out))
    assert torch.allclose(runs[0], runs[1], atol=1e-4)


def test_step_projects_6d():
    m = _model()
    y, _ = m.step(_x()[:, 0], m.init_state(3), torch.randn(3, 10))
    r6 = y[:, 3:].reshape(3, 22, 6)
    assert torch.allclose(r6, matrix_to_rot6d(rot6d_to_matrix(r6)), atol=1e-5)
    assert torch.allclose(normalize_6d(r6), r6, atol=1e-6)


def test_fit_normalization_floor():
    m = TwoStreamVRNN(VRNNConfig(**TINY))
    clip = torch.zeros(20, 135)
    clip[:, 5] = torch.linspace(0, 1, 20)
    m.fit_normalization([clip])
    assert m.feat_std[5] > 0.1 and (m.feat_std >= m.std_floor).all()
    assert torch.allclose(m.feat_mean[5], torch.tensor(0.5))


# ------------------------------------------------------------------------------ losses
def test_reconstruction_loss_hand_made():
    target = torch.zeros(1, 3, 135)
    pred = target.clone()
    pred[..., 0] += 0.1  # constant translation error: frame-wise 3 x 0.1, time difference 0
    pred[0, 2, 10] = 0.2  # one pose error in the last frame: frame-wise 0.2, difference 0.2
    out = reconstruction_loss(pred, target, lambda_ts=5.0)
    assert math.isclose(out["trans"].item(), 0.3, rel_tol=1e-5)
    assert math.isclose(out["trans_ts"].item(), 0.0, abs_tol=1e-7)
    assert math.isclose(out["pose"].item(), 0.2, rel_tol=1e-5)
    assert math.isclose(out["pose_ts"].item(), 0.2, rel_tol=1e-5)
    assert math.isclose(out["rec"].item(), 0.3 + 0.2 + 5 * 0.2, rel_tol=1e-5)
    mean = reconstruction_loss(pred, target, lambda_ts=5.0, reduction="mean")
    assert math.isclose(mean["trans"].item(), 0.3 / 9, rel_tol=1e-5)
    assert math.isclose(mean["pose_ts"].item(), 0.2 / (2 * 132), rel_tol=1e-5)
    # lambda_ts really weighs the difference term
    assert math.isclose(reconstruction_loss(pred, target, lambda_ts=0.0)["rec"].item(), 0.5, rel_tol=1e-5)
    with pytest.raises(ValueError):
        reconstruction_loss(pred[:, :2], target)


def test_kl_modes_wired():
    mu1, lv1 = torch.ones(2, 3, 2), torch.zeros(2, 3, 2)  # KL 0.5 per element, 3 per sequence
    mu2, lv2 = torch.zeros(2, 3, 4), torch.zeros(2, 3, 4)  # KL 0
    post = [(mu1, lv1), (mu2, lv2)]
    assert math.isclose(kl_term(post, "standard").item(), (3 + 0) / 2, rel_tol=1e-6)
    assert math.isclose(kl_term(post, "charbonnier_sequence").item(), (math.sqrt(10) - 1) / 2, rel_tol=1e-6)
    assert math.isclose(kl_term(post, "charbonnier_mean").item(), (math.sqrt(1.25) - 1) / 2, rel_tol=1e-6)
    for mode in ("standard", "charbonnier_sequence", "charbonnier_mean"):
        assert torch.allclose(kl_term(post, mode), (kl_loss(mu1, lv1, mode) + kl_loss(mu2, lv2, mode)) / 2)
    assert kl_term([]).item() == 0.0
    assert LossConfig().kl_mode == "charbonnier_sequence"
    with pytest.raises(ValueError, match="kl_mode"):
        LossConfig(kl_mode="nope")


def test_total_loss_combines_terms():
    m = _model()
    x = _x()
    out = m(x)
    prior = PosePrior().eval()
    parts = total_loss(out, x[:, 1:], LossConfig(lambda_vp=1e-4), prior)
    expect = parts["rec"] + parts["kl"] + 1e-4 * parts["vp"]
    assert torch.allclose(parts["loss"], expect)
    assert parts["vp"] > 0
    parts["loss"].backward()  # gradients flow through the pose prior into the model
    assert m.out_p[-1].weight.grad.abs().sum() > 0
    # a deterministic model (no posteriors) has KL 0
    det = total_loss(ModelOutput(out.pred.detach()), x[:, 1:])
    assert det["kl"].item() == 0.0


def test_pose_prior_shapes_and_loss():
    torch.manual_seed(0)
    prior = PosePrior().eval()
    aa = torch.randn(5, 21, 3) * 0.3
    mean, scale = prior.encode(aa)
    assert mean.shape == scale.shape == (5, 32) and (scale > 0).all()
    assert prior.decode(mean).shape == (5, 21, 3, 3)
    pose6d = torch.randn(2, 4, 132)
    assert pose_prior_loss(prior, pose6d).shape == (2, 4)
    small = sum(p.numel() for p in prior.parameters())
    assert small < 100_000
