"""lab.eval.rollout_stats on signals with known answers and on the real samples."""

import math

import numpy as np
import pytest
import torch

from lab.data import load_sample, load_split
from lab.eval.rollout_stats import (
    ReferenceStats,
    angular_speed,
    format_verdict,
    horizontal_speed,
    pelvis_height,
    per_window_stats,
    pose_std,
    reference_stats,
    verdict,
)
from lab.geometry.rotations import rotation_about_z
from lab.motion import Motion

FPS = 30.0


def _static(T=10, height=0.9):
    trans = torch.zeros(T, 3)
    trans[:, 2] = height
    return Motion(trans, torch.eye(3).expand(T, 22, 3, 3).clone(), FPS, name="static")


def _tiled_walk(seconds: float) -> Motion:
    """The real walk clip looped for ``seconds``, walking on (xy steps continue across loops)."""
    w = load_sample("walk").resample(FPS)
    reps = int(math.ceil(seconds * FPS / len(w)))
    step = torch.diff(w.trans[:, :2], dim=0, prepend=w.trans[:1, :2])
    xy = torch.cumsum(step.repeat(reps, 1), 0)
    trans = torch.cat([xy, w.trans[:, 2:].repeat(reps, 1)], 1)
    n = int(seconds * FPS)
    return Motion(trans[:n], w.rot.repeat(reps, 1, 1, 1)[:n], FPS, name="walk looped")


@pytest.fixture(scope="module")
def ref():
    return reference_stats(load_split("train", fps=FPS), fps=FPS)


def test_known_signals():
    m = _static(31)
    assert pose_std(m) == 0.0 and np.all(angular_speed(m) == 0) and np.all(horizontal_speed(m) == 0)
    assert np.allclose(pelvis_height(m), 0.9)
    # pelvis moving 1.5 m/s along x; the left knee turning at 2 rad/s about z
    t = torch.arange(31) / FPS
    m.trans[:, 0] = 1.5 * t
    m.rot[:, 4] = rotation_about_z(2.0 * t.double()).float()
    assert np.allclose(horizontal_speed(m), 1.5, atol=1e-5)
    w = angular_speed(m)
    assert w.shape == (30, 22) and np.allclose(w[:, 4], 2.0, atol=1e-3) and np.all(w[:, [0, 1, 5]] == 0)
    assert pose_std(m) > 0


def test_per_window_stats():
    m = _static(3 * 60 + 10)  # 6 s at 30 fps + 10 frames: three 2-s windows, the rest dropped
    m.trans[60:120, 2] = 0.5
    s = per_window_stats(m, window_s=2.0)
    assert np.allclose(s["t_start"], [0, 2, 4])
    assert np.allclose(s["height_mean"], [0.9, 0.5, 0.9]) and np.allclose(s["pose_std"], 0)
    short = per_window_stats(m[:20], window_s=60.0)  # shorter than one window: one row
    assert len(short["t_start"]) == 1


def test_reference_stats_on_the_training_data(ref):
    assert ref.clips == 12 and ref.fps == FPS
    assert 0.0 < ref.height_min < 0.5 < 0.8 < ref.height_max < 2.0  # crawling / lying ... jumping
    assert 0.05 < ref.pose_std < 1.0 and 3.0 < ref.angular_speed_p999 < 100.0
    with pytest.raises(ValueError, match="at least one clip"):
        reference_stats([])


def test_verdict_accepts_real_motion_and_flags_each_failure(ref):
    good = _tiled_walk(130.0)
    v = verdict(good, ref)
    assert v["ok"], v
    assert "ok: True" in format_verdict(v)

    frozen = _tiled_walk(130.0)
    frozen.rot[60 * 30 :] = frozen.rot[60 * 30]  # stops after the first minute
    v = verdict(frozen, ref)
    assert not v["moving_ok"] and v["height_ok"] and not v["ok"]

    floating = _tiled_walk(130.0)
    floating.trans[10 * 30 :, 2] += ref.height_max + 0.5  # flies off after 10 s
    v = verdict(floating, ref)
    assert not v["height_ok"] and v["moving_ok"] and not v["ok"]

    shaking = _tiled_walk(130.0)
    t = torch.arange(len(shaking)).double()
    shaking.rot[:, 18] = rotation_about_z(3.0 * t).float()  # 3 rad per frame = 90 rad/s
    v = verdict(shaking, ref)
    assert not v["not_exploding_ok"] and not v["ok"]

    broken = _tiled_walk(130.0)
    broken.trans[500, 0] = float("nan")
    v = verdict(broken, ref)
    assert v["finite"] is False and v["ok"] is False and "finite: False" in format_verdict(v)


def test_verdict_needs_a_long_enough_motion(ref):
    with pytest.raises(ValueError, match="shorter than"):
        verdict(_static(100), ref)
    with pytest.raises(TypeError):
        pose_std(torch.zeros(3))
    assert isinstance(ref, ReferenceStats) and set(ref.to_dict()) >= {"height_min", "pose_std"}


def test_plot_summary_draws_the_four_panels(ref):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from lab.eval.rollout_stats import plot_summary

    m = _tiled_walk(130.0)
    axes = plot_summary(m, ref)
    assert len(axes) == 4 and [a.get_title() for a in axes][:2] == ["pose variation", "pelvis height"]
    bars = axes[0].patches
    assert len(bars) == 2 and abs(bars[0].get_height() - pose_std(m[: 60 * 30])) < 1e-9  # two whole minutes
    assert axes[0].get_xlabel() == "minute"
    plt.close("all")
