"""lab.apps.rollout_app: the widget panel of notebook 06 drives real rollouts."""

import pytest
import torch

from lab.apps.rollout_app import RolloutApp, RolloutRequest, make_rollouts
from lab.data import load_sample
from lab.models import TwoStreamVRNN, VRNNConfig
from lab.train import TrainConfig, train
from lab.viz import MotionPlayer

TINY = dict(trans_embed=8, pose_embed=16, trans_hidden=16, pose_hidden=32, trans_latent=4, pose_latent=8)


@pytest.fixture(scope="module")
def model():
    torch.set_num_threads(1)
    torch.manual_seed(0)
    m = TwoStreamVRNN(VRNNConfig(**TINY))
    return train(m, [load_sample("walk").resample(30.0)], TrainConfig(steps=2, batch_size=2, seq_len=16,
                                                                        lambda_vp=0.0), progress=False).model


def test_make_rollouts(model):
    truth, samples = make_rollouts(model, RolloutRequest("walk", seed_frame=3, prefix_frames=2, samples=2, seconds=1.0))
    walk = load_sample("walk").resample(30.0)
    assert len(samples) == 2 and all(len(m) == 2 + 30 for m in samples)
    assert torch.allclose(samples[0].rot[:2], walk.rot[3:5]) and torch.allclose(truth.rot[:2], walk.rot[3:5])
    assert len(truth) == min(32, len(walk) - 3) and truth.name == "walk (real)"
    with pytest.raises(ValueError, match="walk: seed frames"):
        make_rollouts(model, RolloutRequest("walk", seed_frame=len(walk)))


def test_app_generate_is_what_the_button_does(model):
    app = RolloutApp(model, RolloutRequest("walk", samples=2, seconds=1.0))
    out = app.generate()
    assert len(out) == 2 and isinstance(app.player, MotionPlayer)
    assert app.player.given == [None, 1, 1] and app.player.labels == ["walk (real)", "sample 0", "sample 1"]
    # same controls, same seed -> the same motion; the button runs the same function
    first = out[0].rot.clone()
    app.button.click()
    assert torch.equal(app.motions[0].rot, first)
    app.seed.value = "1"  # what the browser sends for the typed text
    app.button.click()
    assert not torch.equal(app.motions[0].rot, first)


def test_app_clip_change_bounds_the_seed_frame(model):
    app = RolloutApp(model)
    long_max = app.seed_frame.max
    app.seed_frame.value = long_max
    app.clip.value = "jump"
    jump = load_sample("jump").resample(30.0)
    assert app.seed_frame.max == len(jump) - 1 and app.seed_frame.value <= len(jump) - 1
    app.seed_frame.value = app.seed_frame.max
    app.prefix_frames.value = 10
    assert app.request().prefix_frames == 1  # only one frame left after the last seed frame


def test_rollout_each_matches_rollout_and_keeps_each_world_frame(model):
    from lab.apps.rollout_app import rollout_each
    from lab.generate import rollout

    seeds = [load_sample(n).resample(30.0)[:1] for n in ("walk", "run", "jump")]
    one = rollout_each(model, seeds[:1], 20, seed=4)[0]
    ref = rollout(model, seeds[0], 20, seed=4)[0]
    assert torch.allclose(one.trans, ref.trans, atol=1e-5) and torch.allclose(one.rot, ref.rot, atol=1e-5)
    many = rollout_each(model, seeds, 20, seed=4)
    assert [len(m) for m in many] == [21, 21, 21]
    for m, s in zip(many, seeds):
        assert torch.equal(m.rot[:1], s.rot) and torch.equal(m.trans[:1], s.trans)
        assert (m.trans[1] - s.trans[0]).norm() < 0.2  # the first step starts from its own seed's position
    with pytest.raises(ValueError, match="common length"):
        rollout_each(model, [seeds[0], load_sample("walk")[:2]], 5)


def test_rollout_each_follows_a_floor_height_model(model):
    from lab.apps.rollout_app import rollout_each
    from lab.generate import rollout

    seed = load_sample("walk").resample(30.0)[:1]
    model.config.floor_height = True
    try:
        a = rollout_each(model, [seed], 15, seed=2)[0]
        b = rollout(model, seed, 15, seed=2)[0]
    finally:
        model.config.floor_height = False
    c = rollout_each(model, [seed], 15, seed=2)[0]  # without: the height is fed relative to the seed
    assert torch.allclose(a.trans, b.trans, atol=1e-5) and torch.allclose(a.rot, b.rot, atol=1e-5)
    assert not torch.allclose(a.trans, c.trans, atol=1e-4)


def test_a_bad_random_seed_is_shown_in_the_panel_not_lost(model, capsys):
    """The button's callback prints a bad request's error into the panel's status output (an
    exception in a widget callback only reaches JupyterLab's log console); generate() itself
    raises. (A seed typed into the box is checked there: tests/test_fuzz.py; that the messages show
    in the page is tests/test_browser.py's check.)"""
    with pytest.raises(ValueError, match="random seed must be an integer >= 0, got -1"):
        make_rollouts(model, RolloutRequest("walk", seconds=1.0, seed=-1))
    app = RolloutApp(model, RolloutRequest("walk", samples=1, seconds=1.0, seed=-1))  # a bad request from code
    with pytest.raises(ValueError, match="random seed"):
        app.generate()
    capsys.readouterr()
    app.button.click()  # does not raise; prints into the panel's status output (outside a kernel: stdout)
    shown = capsys.readouterr().out
    assert "Cannot generate: random seed must be an integer >= 0, got -1" in shown, shown
    assert app.motions == [] and not app.button.disabled
