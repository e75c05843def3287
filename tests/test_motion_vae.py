"""lab.models.MotionVAE: shapes, the condition's joint positions, step == forward, the fitted prior
process, checkpoints, and a short training that lowers the loss."""

import numpy as np
import pytest
import torch

from lab.data import load_sample
from lab.eval.plausibility import heading_free_pose
from lab.models import MODEL_REGISTRY, MotionVAE, MotionVAEConfig, load_checkpoint, save_checkpoint
from lab.models.motion_vae import INPUT_CLIP, pose_positions
from lab.models.vrnn_step import project_6d
from lab.motion import Motion
from lab.train import TrainConfig, prepare_clips, train

TINY = dict(latent=4, hidden=16, experts=3, gate_hidden=8)


@pytest.fixture(scope="module")
def walk():
    torch.set_num_threads(1)
    return prepare_clips([load_sample("walk")], mirror=False)[0][None]  # (1, T, 135)


def _model(walk, **kw):
    torch.manual_seed(0)
    m = MotionVAE(MotionVAEConfig(**TINY, **kw))
    m.fit_normalization([walk[0]])
    with torch.no_grad():  # untrained weights are small; make every layer matter
        for p in m.parameters():
            p.mul_(3.0)
    return m.eval()


@torch.no_grad()
def _teacher_forced_steps(m, x, eps):
    state, out = m.init_state(x.shape[0]), []
    for t in range(x.shape[1] - 1):
        y, state = m.step(x[:, t], state, eps[:, t])
        out.append(y)
    return torch.stack(out, 1)


def test_registered_and_shaped(walk):
    m = _model(walk)
    assert MODEL_REGISTRY["MotionVAE"] is MotionVAE and m.noise_dim == 4
    out = m(walk[:, :12])
    assert out.pred.shape == (1, 11, 135) and out.posteriors[0][0].shape == (1, 11, 4)
    with pytest.raises(ValueError, match=r"\(B, T>=2, 135\)"):
        m(walk[:, :1])
    with pytest.raises(ValueError, match="experts"):
        MotionVAEConfig(experts=0)
    with pytest.raises(ValueError, match="prior_process"):
        MotionVAEConfig(prior_process="ar")


def test_flops_per_frame_counts_the_generation_steps_matmuls(walk):
    from torch.utils.flop_counter import FlopCounterMode

    m = _model(walk)
    c = torch.zeros(1, 135 + 2 * 63)
    with FlopCounterMode(display=False) as counter, torch.no_grad():
        m.decode(torch.zeros(1, m.noise_dim), c)
    assert m.flops_per_frame() == counter.get_total_flops() > 0


def test_pose_positions_are_the_heading_free_pose(walk):
    """The condition's joint positions are what the plausibility measures call the heading-free
    pose (root-relative, in the body's heading frame), by the same forward kinematics."""
    x = walk[0, :20]
    m = Motion.from_features(x, 30.0)
    np.testing.assert_allclose(pose_positions(x).numpy(), heading_free_pose(m), atol=1e-5)


@pytest.mark.parametrize("prior_process", ["white", "fitted"])
def test_step_draws_as_forward_does_from_the_prior(walk, prior_process):
    """Fed the real frames, step(eps) gives forward(eps, from_prior)'s predictions (their 6D made
    orthonormal, as step feeds its own output back), with the fitted process far from N(0, I)."""
    m = _model(walk, prior_process=prior_process)
    x = walk[:, :16]
    if prior_process == "fitted":
        m.fit_prior_process(walk.unfold(1, 16, 8)[0].permute(0, 2, 1))
        assert (m.z_phi > 0).any() and not torch.equal(m.z_gain, torch.ones_like(m.z_gain))
    eps = torch.randn(1, 15, 4, generator=torch.Generator().manual_seed(2))
    ref = m(x, eps=eps, from_prior=True).pred
    torch.testing.assert_close(_teacher_forced_steps(m, x, eps), project_6d(ref[0])[None], atol=1e-4, rtol=1e-4)
    # the posterior sees the frame it encodes: changing only the last frame moves only the last code
    x2 = x.clone()
    x2[:, -1, 10:] += 0.3
    mu, mu2 = m(x).posteriors[0][0], m(x2).posteriors[0][0]
    assert torch.allclose(mu[:, :-1], mu2[:, :-1]) and (mu[:, -1] - mu2[:, -1]).abs().max() > 1e-4


def test_inputs_are_clipped(walk):
    """A frame far outside the training data (a spin's turn, tens of standard deviations) reaches
    the networks clipped to INPUT_CLIP standard deviations."""
    m = _model(walk)
    x = walk[0, :4].clone()
    q = pose_positions(x).flatten(-2)
    c = m.condition(m.normalize(m.representation(x[None]))[0] * 100, q * 100, q)
    assert c.abs().max() <= INPUT_CLIP


def test_checkpoint_round_trip(walk, tmp_path):
    m = _model(walk, prior_process="fitted")
    save_checkpoint(tmp_path / "m.pt", m)
    back = load_checkpoint(tmp_path / "m.pt")
    eps = torch.randn(1, 11, 4)
    assert torch.equal(back(walk[:, :12], eps).pred, m(walk[:, :12], eps).pred)
    assert torch.equal(back.z_phi, m.z_phi) and torch.equal(back.pos_std, m.pos_std)


def test_a_short_training_lowers_the_loss(walk):
    torch.manual_seed(0)
    m = MotionVAE(MotionVAEConfig(**TINY))
    clips = prepare_clips([load_sample("walk"), load_sample("run")])
    r = train(m, clips, TrainConfig(steps=30, batch_size=8, seq_len=12, lr=3e-3, lambda_vp=0, own_rollout=0.5,
                                    own_rollout_ramp=0.0), progress=False)
    loss = r.history["loss"]
    assert np.mean(loss[-5:]) < 0.8 * np.mean(loss[:5])
