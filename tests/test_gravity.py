"""lab.motion.gravity: the heights it measures, the rule on real and constructed motion, both loops."""

from dataclasses import dataclass

import numpy as np
import pytest
import torch
from torch import nn

from lab.data import load_corpus
from lab.eval.plausibility import FLOOR_TOL, longest_airborne
from lab.eval.plausibility import lowest_joint_height as plausibility_height
from lab.generate import rollout
from lab.models import load_pretrained
from lab.models.common import SequenceModel, lowest_joint_drop
from lab.motion import Motion
from lab.motion.features import FeatureConfig
from lab.motion.gravity import GRAVITY, Fall, Gravity, lowest_joint_height


@pytest.fixture(scope="module")
def val_clips():
    return load_corpus("val")


def _heights(m: Motion) -> np.ndarray:
    f = m.to_features().float()
    return (f[:, 2] - lowest_joint_drop(f)).numpy()


def test_air_threshold_is_the_plausibility_floor_tolerance():
    assert GRAVITY.air_m == FLOOR_TOL


def test_lowest_joint_height_is_the_torch_forward_kinematics(val_clips):
    for clip in val_clips[:6]:
        f = clip.to_features().float()[::7]
        ref = (f[:, 2] - lowest_joint_drop(f)).numpy()
        assert np.allclose([lowest_joint_height(row, 0.0) for row in f.tolist()], ref, atol=1e-5)
        assert np.allclose(lowest_joint_height(f[0].tolist(), 0.25), ref[0] - 0.25, atol=1e-5)  # floor shift


def test_lowest_joint_height_skips_the_arms_only_when_they_cannot_be_lowest():
    """The arms' and head's forward kinematics is skipped when spine3 stands more than their
    reach above the lowest joint so far: on random poses (arms often lowest) and upright ones
    (skipped) the result is the full forward kinematics' either way."""
    from lab.geometry.skeleton import SMPL22, forward_kinematics
    from lab.models.common import normalize_6d
    from lab.motion.gravity import _UPPER, _UPPER_REACH, _UPPER_ROOT

    g = torch.Generator().manual_seed(3)
    f = torch.randn(400, 135, generator=g)
    f[:, 3:] = normalize_6d(f[:, 3:].reshape(400, 22, 6)).reshape(400, -1)
    upright = f[200:]
    upright[:, 3:] = torch.tensor([1.0, 0, 0, 0, 0, 1] + [1.0, 0, 0, 0, 1, 0] * 21)  # the rest pose, Y up turned Z up
    f[:, 2] = torch.rand(400, generator=g)
    ref = (f[:, 2] - lowest_joint_drop(f)).numpy()
    got = np.array([lowest_joint_height(row, 0.0) for row in f.tolist()])
    assert np.allclose(got, ref, atol=1e-5)
    # which joint is lowest, by full forward kinematics in the rows' own frame
    from lab.geometry.rotations import rot6d_to_matrix
    rot = rot6d_to_matrix(f[:, 3:].reshape(400, 22, 6))
    z = forward_kinematics(SMPL22, rot, torch.zeros(400, 3))[..., 2]
    arms_lowest = torch.isin(z.argmin(1), torch.tensor(sorted(_UPPER)))
    assert arms_lowest[:200].sum() > 20  # the random poses exercise the arms' branch
    spine3_clear = (z[:, _UPPER_ROOT] - z.min(1).values > _UPPER_REACH)[200:]
    assert spine3_clear.all()  # and the upright ones the skip


def test_gravity_never_touches_real_motion(val_clips):
    """Every validation and test clip of >= 10 s (the clips lab.eval.plausibility calibrates
    airborne_s on), jumps and leaps included, fed through the rule: nothing falls (their longest
    airborne stretch is under hold_s = 0.6 s; their deepest joint above -sink_m)."""
    clips = [c for c in val_clips + load_corpus("test") if c.duration >= 10.0]
    assert len(clips) >= 50
    for clip in clips:
        fall = Fall(GRAVITY, clip.fps, 1)
        assert all(fall(h[None]) is None for h in _heights(clip)), clip.name


def test_a_body_held_in_the_air_falls_like_a_stone_and_lands_on_the_floor():
    fps, g = 30.0, Gravity()
    fall = Fall(g, fps, 2)
    heights = np.array([0.5, 0.05])  # body 0 hovers half a metre up; body 1 stands
    drops, t_land = [], None
    for t in range(120):
        d = fall(heights)
        d = np.zeros(2, np.float32) if d is None else d
        heights = heights - d
        drops.append(d)
        if t_land is None and heights[0] <= g.air_m:
            t_land = t
    drops = np.array(drops)
    assert (drops[:, 1] == 0).all()  # the standing body is never moved
    hold = round(g.hold_s * fps)
    assert (drops[:hold, 0] == 0).all()  # no fall during the hold: a real jump is never touched
    # from rest it falls 0.4 m (to the air threshold) in sqrt(2 * 0.4 / g) = 0.29 s, as a stone would
    assert abs((t_land - hold) / fps - np.sqrt(2 * 0.4 / g.g)) < 2 / fps
    assert np.isclose(heights[0], 0.0, atol=1e-6)  # it lands on the floor, never below it


@dataclass
class _HoverConfig(FeatureConfig):  # every model's config carries the representation choices
    pass


def test_the_floor_holds_a_sunk_body_at_sink_m():
    fall = Fall(GRAVITY, 30.0, 3)
    d = fall(np.array([-0.5, -0.05, 0.02]))
    assert d == pytest.approx([-0.5 + GRAVITY.sink_m, 0.0, 0.0])  # only the deep one rises, to -sink_m


class _Hover(SequenceModel):
    """Copy the last frame: from a lifted seed, a body that hovers for ever (a constructed bad model)."""

    noise_dim = 0

    def __init__(self):
        super().__init__(_HoverConfig())
        self.w = nn.Parameter(torch.zeros(1))

    def init_state(self, batch, device=None):
        return None

    def step(self, x_prev, state, eps=None):
        return x_prev.clone(), state


def test_rollout_with_gravity_brings_a_hovering_model_down():
    walk = load_corpus("val")[0][:1]
    up = Motion(walk.trans + torch.tensor([0.0, 0.0, 0.4]), walk.rot, walk.fps, walk.skeleton, "lifted")
    model = _Hover()
    raw = rollout(model, up, 90, gravity=None)[0]
    held = rollout(model, up, 90)[0]
    assert longest_airborne(raw) == pytest.approx(3.0, abs=0.05)  # the whole rollout in the air
    assert longest_airborne(held) < GRAVITY.hold_s + 0.3
    h = plausibility_height(held)
    assert h[-1] == pytest.approx(0.0, abs=0.01) and h.min() > -0.01  # on the floor, not in it
    down = Motion(walk.trans - torch.tensor([0.0, 0.0, 0.4]), walk.rot, walk.fps, walk.skeleton, "sunk")
    assert plausibility_height(rollout(model, down, 30, gravity=None)[0])[-1] < -0.3  # sunk for ever
    h = plausibility_height(rollout(model, down, 30)[0])
    assert h[1:] == pytest.approx(-GRAVITY.sink_m, abs=1e-4)  # lifted at once, and held there


@pytest.mark.parametrize("path", ["compiled"])
def test_every_loop_applies_gravity_alike_on_the_shipped_model(val_clips, path):
    """With gravity on (the default), the compiled loop stays within a centimetre of the
    reference loop (torch FK for the heights) over 10 s of the shipped model."""
    shipped = load_pretrained()
    walk = next(c for c in val_clips if len(c) > 30)[:1]
    a = rollout(shipped, walk, 300, seed=3, path="reference")[0]
    b = rollout(shipped, walk, 300, seed=3, path=path)[0]
    assert (a.trans - b.trans).norm(dim=-1).max() < 0.01 and (a.rot - b.rot).abs().max() < 0.01


@pytest.mark.parametrize("path", ["compiled"])
def test_every_loop_applies_the_floor_and_the_fall_alike(val_clips, path):
    """From a seed sunk 0.4 m into the floor, gravity acts at once: the floor pushes the body up
    (the model's pelvis, which follows its own past, then overshoots into the air) and it falls
    back. The compiled loop does all of it as the reference loop does, to a centimetre."""
    shipped = load_pretrained()
    walk = next(c for c in val_clips if len(c) > 30)[:1]
    sunk = Motion(walk.trans - torch.tensor([0.0, 0.0, 0.4]), walk.rot, walk.fps, walk.skeleton, "sunk")
    raw = plausibility_height(rollout(shipped, sunk, 90, seed=3, path="reference", gravity=None)[0])
    a = rollout(shipped, sunk, 90, seed=3, path="reference")[0]
    b = rollout(shipped, sunk, 90, seed=3, path=path)[0]
    h = plausibility_height(a)
    assert raw[1:6].max() < -0.2 and h[1:].min() >= -GRAVITY.sink_m - 1e-3  # held up by the floor
    assert (h > FLOOR_TOL).any()  # and in the air (so falling) somewhere
    assert (a.trans - b.trans).norm(dim=-1).max() < 0.01 and (a.rot - b.rot).abs().max() < 0.01
