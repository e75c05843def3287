"""lab.eval.realism: each measure passes real validation motion and fails constructed bad motion,
each for its own reason (a glide, a clip at half speed, a 2-s loop, a walk on the spot)."""

import math

import numpy as np
import pytest
import torch

from lab.data import corpus_manifest, load_corpus
from lab.eval import realism as R
from lab.eval.plausibility import loop_fraction

GAIT_RANGE = (0.75, 1.33)  # the gait-energy target of the benchmark


@pytest.fixture(scope="module")
def val():
    torch.set_num_threads(1)
    return load_corpus("val")


@pytest.fixture(scope="module")
def categories():
    return {c["clip"]: c["category"] for c in corpus_manifest()["clips"]}


@pytest.fixture(scope="module")
def walks(val, categories):
    """The validation subjects' walks of >= 12 s."""
    return [m for m in val if categories[m.name] == "walk" and m.duration >= 12]


@pytest.fixture(scope="module")
def curve():
    return R.corpus_gait_curve()


def _scored(energy: dict) -> dict:
    return {k: v for k, v in energy.items() if not math.isnan(v)}


def test_the_corpus_gait_curve_rises_with_speed(curve):
    """Limbs move faster the faster the body travels: the training subjects' curve rises over the
    walking and running bins, from standing (about 0.1 m/s of limb motion) up."""
    limbs = [v for v in curve.limbs if not math.isnan(v)]
    assert len(limbs) >= 7 and all(a < b for a, b in zip(limbs, limbs[1:]))
    assert 0.05 < limbs[0] < 0.2 and limbs[-1] > 0.6
    assert curve.labels()[:3] == ["0-0.2", "0.2-0.4", "0.4-0.6"]


def test_real_validation_walks_have_the_corpus_gait_energy(walks, curve):
    """The validation subjects' walks (never trained on), their windows pooled, sit on the
    training subjects' curve: the gait energy is within the benchmark's range in every walking
    bin."""
    energy = _scored(R.gait_energy(walks, curve))
    walking = [k for k in ("0.2-0.4", "0.4-0.6", "0.6-0.8", "0.8-1") if k in energy]
    assert len(walking) >= 3, energy
    for k in walking:
        assert GAIT_RANGE[0] <= energy[k] <= GAIT_RANGE[1], (k, energy)


def test_a_glide_and_a_walk_on_the_spot_fail_gait_energy(walks, curve):
    """A glide (the walk's pelvis path under one still pose) has next to no limb motion at every
    speed it travels; the same walk with the pelvis held still moves its limbs like a walker while
    the pelvis stands: far above the standing bin's curve."""
    for m in walks[:3]:
        real = _scored(R.gait_energy(m, curve))
        glide = _scored(R.gait_energy(R.glide(m), curve))
        assert set(glide) and all(v < 0.3 for v in glide.values()), glide
        assert all(GAIT_RANGE[0] - 0.15 <= v for k, v in real.items() if k in glide)
        held = _scored(R.gait_energy(R.pelvis_held(m), curve))
        assert set(held) == {"0-0.2"} and held["0-0.2"] > GAIT_RANGE[1], held


def test_half_speed_fails_the_seed_response_ratio(walks):
    """A continuation at half speed does not keep its seed's pace:
    the median ratio of its speeds to the real continuation's is below the benchmark's range
    (the first seconds at half speed cover less of each walk's start-up than the real ones, so
    not quite 0.5); the real continuation itself scores 1."""
    from lab.eval.calibration import concatenate

    seeds = R.response_seeds([(m, "walk") for m in walks], horizons=(5.0,))
    assert len(seeds) >= 3
    p = round(R.PREFIX_S * 30)
    same = R.response_summary([R.respond(m, m, c, (5.0,)) for m, c in seeds])
    half = R.response_summary([R.respond(m, concatenate([m[:p], R.slowed(m[p:], 0.5)]), c, (5.0,)) for m, c in seeds])
    assert same["ratio"][5.0, "pelvis"] == pytest.approx(1.0) and same["spearman"][5.0, "pelvis"] == pytest.approx(1.0)
    low, high = R.RESPONSE_RATIO_RANGE
    assert half["ratio"][5.0, "pelvis"] < low and half["ratio"][5.0, "limbs"] < low
    assert low <= same["ratio"][5.0, "limbs"] <= high
    cats = half["categories"]["walk"]
    assert cats[5.0, "pelvis"][1] < low * cats[5.0, "pelvis"][0]


def test_a_rollout_that_ignores_its_seed_has_no_rank_correlation(val, categories):
    """Continuations that are the same motion whatever the seed did (every clip continued by one
    walk) do not follow their seeds: Spearman of the pelvis speeds is NaN (a constant) or low."""
    seeds = R.response_seeds([(m, categories[m.name]) for m in val], horizons=(5.0,))
    one = seeds[0][0]
    same_glide = [R.respond(m, one, c, (5.0,)) for m, c in seeds]
    rho = R.response_summary(same_glide)["spearman"][5.0, "pelvis"]
    assert math.isnan(rho)
    real = R.response_summary([R.respond(m, m, c, (5.0,)) for m, c in seeds])["spearman"][5.0, "pelvis"]
    assert real == pytest.approx(1.0)


def test_spearman_matches_its_definition():
    assert R.spearman([1, 2, 3, 4], [10, 20, 30, 40]) == pytest.approx(1.0)
    assert R.spearman([1, 2, 3, 4], [4, 3, 2, 1]) == pytest.approx(-1.0)
    assert R.spearman([1, 2, 2, 3], [1, 3, 2, 4]) == pytest.approx(4.5 / math.sqrt(22.5))  # ties: mean rank
    assert math.isnan(R.spearman([1, 2], [1, 2])) and math.isnan(R.spearman([1, 1, 1], [1, 2, 3]))


def test_a_2s_loop_fails_the_loop_measure_a_real_minute_passes(walks, val):
    """A 2-s segment tiled for a minute recurs at a fixed lag: its loop fraction is near 1; a
    real minute of validation motion played back to back is far below the loop threshold."""
    from lab.eval.calibration import concatenate
    from lab.eval.plausibility import THRESHOLDS

    loop = R.looped(walks[0], 2.0, 62.0)
    assert len(loop) == round(62 * loop.fps) and loop_fraction(loop) > 0.8
    real = concatenate(val)[: round(62 * 30)]
    assert loop_fraction(real) < THRESHOLDS["loop"].value


def test_window_features_are_heading_free():
    """Turning a whole motion about the vertical changes none of its features."""
    from lab.geometry.rotations import rotation_about_z
    from lab.motion import Motion

    m = next(c for c in load_corpus("val") if len(c) >= 120)[:120]
    R_z = rotation_about_z(torch.tensor(1.1)).to(m.rot.dtype)
    rot = m.rot.clone()
    rot[:, 0] = R_z @ m.rot[:, 0]
    turned = Motion(m.trans @ R_z.T, rot, m.fps, m.skeleton, "turned")
    a, b = R.window_features(m), R.window_features(turned)
    assert a.shape == b.shape and a.shape[0] == 2
    np.testing.assert_allclose(a, b, atol=1e-3)


def test_the_classifier_tells_a_glide_from_real_motion_and_not_real_from_real(walks, val):
    """The two-sample test can fail, and can pass: glides of real walks are told from real motion
    almost always; the two halves of the same real clips hardly are (near 0.5: a clip's start, often
    from rest, differs a little from its middle)."""
    from lab.eval.plausibility import pelvis_speed

    train = load_corpus("train")[::6]
    moving = [m for m in val if m.duration >= 6 and np.median(pelvis_speed(m)) > 0.5]  # walks that travel
    glides = [R.glide(m) for m in moving]
    assert len(glides) >= 4
    g = R.two_sample_test(glides[::2], glides[1::2], train, val, epochs=20, n_boot=200)
    assert g.accuracy > 0.9 and g.low > 0.8
    halves = R.classifier_controls(train, val, epochs=20, n_boot=200)["split halves"]
    assert 0.35 < halves.accuracy < 0.65 and halves.low < 0.6


def test_realism_targets_pass_what_is_in_range_and_fail_what_is_not():
    from lab.eval import benchmark as E

    ok = R.ClassifierResult(0.7, 0.65, 0.75, (1, 1), (1, 1))
    control = R.ClassifierResult(0.78, 0.7, 0.8, (1, 1), (1, 1))
    response = {"spearman": {(5.0, "pelvis"): 0.7, (5.0, "limbs"): 0.65}}
    good = E.realism_targets({"0.2-0.4": 0.9, "0.4-0.6": 1.2, "1-1.3": math.nan}, ok, control, response, 2.1, 0.3)
    assert [t.passed for t in good] == [True] * 6
    glide = E.realism_targets({"0.2-0.4": 0.3, "0.4-0.6": 1.0}, R.ClassifierResult(0.99, 0.98, 1.0, (1, 1), (1, 1)),
                              control, {"spearman": {(5.0, "pelvis"): 0.2, (5.0, "limbs"): math.nan}}, 0.4, 0.05)
    assert [t.passed for t in glide] == [False, False, False, None, False, False]
    assert glide[0].figure == "0.3"  # the bin farthest from 1
    near_control = R.ClassifierResult(0.79, 0.75, 0.83, (1, 1), (1, 1))
    assert E.realism_targets({"0.2-0.4": 1.0}, near_control, R.ClassifierResult(0.6, 0.55, 0.65, (1, 1), (1, 1)),
                             response, 2.0, 0.3)[1].passed is False  # under 0.8 but far above its control
