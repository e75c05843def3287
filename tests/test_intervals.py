"""lab.intervals (bootstrap means and verdicts) and lab.models.extrapolate (the trivial rows)."""

import numpy as np
import pytest
import torch

from lab import intervals as I
from lab.models.extrapolate import EXTRAPOLATORS, Extrapolator


def test_estimate_covers_the_mean_and_shrinks_with_data():
    rng = np.random.default_rng(0)
    small, large = rng.normal(1.0, 1.0, (3, 10)), rng.normal(1.0, 1.0, (3, 400))
    es, el = I.estimate(small), I.estimate(large)
    assert es["lo"] < es["mean"] < es["hi"] and el["lo"] < el["mean"] < el["hi"]
    assert (el["hi"] - el["lo"]) < (es["hi"] - es["lo"]) / 3
    assert el["lo"] < 1.0 < el["hi"] and (el["seeds"], el["clips"]) == (3, 400)
    assert I.estimate(small) == es  # seeded: the same interval every time


def test_estimate_sees_the_seed_spread():
    """Seeds that disagree widen the interval even when every clip agrees within a seed."""
    clips = np.zeros((3, 50))
    tight = I.estimate(clips + np.array([[1.0], [1.0], [1.0]]))
    spread = I.estimate(clips + np.array([[0.0], [1.0], [2.0]]))
    assert tight["lo"] == tight["hi"] == 1.0
    assert spread["lo"] < 0.6 and spread["hi"] > 1.4


def test_coverage_of_the_interval():
    """About 95 % of intervals from independent draws cover the true mean (iid clips, one seed)."""
    rng = np.random.default_rng(1)
    hits = []
    for k in range(200):
        e = I.estimate(rng.normal(0.0, 1.0, (1, 60)), n_boot=400, seed=k)
        hits.append(e["lo"] < 0.0 < e["hi"])
    assert 0.88 < np.mean(hits) <= 1.0


def test_difference_is_paired_over_clips():
    """Two rows scored on the same clips: a clip-to-clip spread shared by both cancels."""
    rng = np.random.default_rng(2)
    clip_effect = rng.normal(0, 1.0, 40)
    a = clip_effect + rng.normal(0, 0.01, (3, 40))
    b = clip_effect + 0.05 + rng.normal(0, 0.01, (3, 40))
    d = I.difference(a, b)
    assert d["hi"] < 0 and d["mean"] == pytest.approx(-0.05, abs=0.01)
    assert I.verdict(d, "lower") == "reproduced" and I.verdict(d, "higher") == "contradicted"
    unpaired = I.estimate(a)["hi"] - I.estimate(b)["lo"]
    assert unpaired > 0  # the rows' own intervals overlap: only the paired difference separates them
    assert I.verdict(I.difference(a, a + rng.normal(0, 0.01, (3, 40))), "lower") == "undecided"


def test_bad_matrices_are_refused():
    with pytest.raises(ValueError, match="non-finite"):
        I.estimate([[1.0, float("nan")]])
    with pytest.raises(ValueError, match="same clips"):
        I.difference(np.zeros((3, 4)), np.zeros((3, 5)))
    with pytest.raises(ValueError, match="non-empty"):
        I.estimate(np.zeros((0, 3)))
    with pytest.raises(ValueError, match="'lower' or 'higher'"):
        I.verdict({"lo": 0, "hi": 1}, "better")


def test_extrapolators_teacher_forced():
    x = torch.randn(2, 12, 135, dtype=torch.float64).cumsum(1)
    zv, cv, lin = (Extrapolator(r) for r in EXTRAPOLATORS)
    assert torch.equal(zv(x).pred, x[:, :-1])
    assert torch.allclose(cv(x).pred[:, 1:], 2 * x[:, 1:-1] - x[:, :-2])
    assert torch.equal(cv(x).pred[:, 0], x[:, 0])  # from one frame: no velocity known
    assert cv(x).posteriors == [] and zv.noise_dim == 0 and zv.num_parameters() == 0
    # a line through the last 8 frames predicts a straight line exactly, and a parabola's last step not
    t = torch.arange(12, dtype=torch.float64)
    line = (0.3 * t + 1.0)[None, :, None].expand(1, 12, 3)
    assert torch.allclose(lin(line).pred[:, 1:], line[:, 2:], atol=1e-12)
    para = (t * t)[None, :, None]
    assert not torch.allclose(lin(para).pred[:, -1], para[:, -1])
    # the k-th prediction of the line depends on the last 8 frames only
    y = x.clone()
    y[:, :3] += 100.0
    assert torch.allclose(lin(x).pred[:, -1], lin(y).pred[:, -1])


def test_extrapolators_continue():
    t = torch.arange(10, dtype=torch.float64)
    line = (0.5 * t - 2.0)[None, :, None].expand(2, 10, 4)
    ahead = 0.5 * torch.arange(10, 15, dtype=torch.float64) - 2.0
    for rule in ("constant-velocity", "linear"):
        out = Extrapolator(rule).continue_features(line, 5)
        assert out.shape == (2, 5, 4) and torch.allclose(out[0, :, 0], ahead), rule
    held = Extrapolator("zero-velocity").continue_features(line, 5)
    assert torch.equal(held, line[:, -1:].expand(2, 5, 4))
    one = line[:, :1]
    for rule in EXTRAPOLATORS:  # from one frame every rule holds it
        assert torch.equal(Extrapolator(rule).continue_features(one, 3), one.expand(2, 3, 4)), rule
    # the teacher-forced step and the continuation are the same rule
    x = torch.randn(1, 9, 6, dtype=torch.float64).cumsum(1)
    for rule in EXTRAPOLATORS:
        e = Extrapolator(rule)
        assert torch.allclose(e(x).pred[:, -1], e.continue_features(x[:, :-1], 1)[:, 0]), rule
    with pytest.raises(ValueError, match="rule must be one of"):
        Extrapolator("quadratic")
    with pytest.raises(ValueError, match="frames >= 2"):
        Extrapolator("linear", frames=1)
