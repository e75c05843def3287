"""The benchmark's measures (``lab.eval.benchmark``): real held-out motion passes every calibrated
threshold, constructed bad motion fails it, and the formulas hold on known signals."""

from __future__ import annotations

import importlib.util
import math

import numpy as np
import pytest
import torch
from torch import nn

from lab.data import corpus_manifest, load_corpus
from lab.eval import benchmark as E
from lab.eval import metrics as M
from lab.eval.calibration import concatenate, windows
from lab.eval.plausibility import THRESHOLDS
from lab.geometry.rotations import axis_angle_to_matrix
from lab.geometry.skeleton import SMPL22
from lab.models import ModelOutput
from lab.motion import Motion
from lab.motion.features import FeatureConfig

ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def ref():
    return E.benchmark_reference()


@pytest.fixture(scope="module")
def test_clips():
    return load_corpus("test")


@pytest.fixture(scope="module")
def category():
    return {c["clip"]: c["category"] for c in corpus_manifest()["clips"]}


@pytest.fixture(scope="module")
def walk(test_clips, category):
    """The test split's walking clips played back to back (12 minutes)."""
    return concatenate([m for m in test_clips if category[m.name] == "walk"], "walks")


def _turning_glide(m: Motion, n: int, speed: float, deg_per_s: float) -> Motion:
    """``m``'s first pose carried along +x at ``speed`` m/s while its heading turns at ``deg_per_s``."""
    fps = m.fps
    t = torch.arange(n, dtype=torch.float64) / fps
    trans = m.trans[:1].double().repeat(n, 1)
    trans[:, 0] += speed * t
    angle = torch.deg2rad(torch.tensor(deg_per_s, dtype=torch.float64)) * t
    Rz = axis_angle_to_matrix(torch.stack([torch.zeros(n, dtype=torch.float64), torch.zeros(n, dtype=torch.float64),
                                           angle], -1))
    rot = m.rot[:1].double().repeat(n, 1, 1, 1)
    rot[:, 0] = Rz @ rot[:, 0]
    return Motion(trans.float(), rot.float(), fps, SMPL22, "glide")


# ------------------------------------------------------------------------------- seeds
def test_seeds_are_every_validation_clip_and_deepmimic_sample_or_every_test_clip(test_clips, category):
    """Choices are made on the validation seeds (the validation subjects' clips and the DeepMimic
    samples); the test seeds are the test subjects' clips alone."""
    val_clips = load_corpus("val")
    seeds = E.benchmark_seeds()
    assert len(seeds) == len(val_clips) + 15
    assert [s.name for s in seeds[: len(val_clips)]] == [m.name for m in val_clips]
    assert {s.source for s in seeds} == {"cmu val", "deepmimic"}
    assert all(s.motion.fps == 30.0 for s in seeds)
    assert {s.category for s in seeds} <= set(category.values())
    assert {s.name: s.category for s in seeds if s.source == "deepmimic"} == {
        "walk": "walk", "run": "run", "jump": "jump", "kick": "sport", "punch": "sport", "spin": "jump",
        "spinkick": "sport", "backflip": "acrobatics", "cartwheel": "acrobatics", "crawl": "everyday",
        "dance_a": "dance", "dance_b": "dance", "getup_facedown": "everyday", "getup_faceup": "everyday",
        "roll": "acrobatics"}
    test = E.benchmark_seeds(split="test")
    assert [s.name for s in test] == [m.name for m in test_clips] and {s.source for s in test} == {"cmu test"}
    few = E.evenly(seeds, 6)  # what --max-clips 6 runs
    assert len(few) == 6 and few[0] is seeds[0] and few[-1] is seeds[-1]
    with pytest.raises(ValueError, match="split"):
        E.benchmark_seeds(split="train")


def test_evenly_spaced_subset():
    assert E.evenly(list(range(10)), None) == list(range(10))
    assert E.evenly(list(range(10)), 3) in ([0, 4, 9], [0, 5, 9])
    assert E.evenly(list(range(3)), 7) == [0, 1, 2]
    with pytest.raises(ValueError):
        E.evenly([1, 2], 0)


# ------------------------------------------------------------------------------- walking
def test_walking_range_comes_from_the_training_walk_clips(ref):
    w = ref.walking
    assert w.clips == len(w.speeds) == len(w.turning) > 100
    assert 0.2 < w.speed_range[0] < 0.5 < w.speed_range[1] < 1.3  # m/s: slow walk .. brisk walk
    assert 100 < w.turning_range[0] < 500 < w.turning_range[1] < 4000  # deg/min
    assert np.mean((w.speeds >= w.speed_range[0]) & (w.speeds <= w.speed_range[1])) == pytest.approx(0.8, abs=0.02)


def test_real_test_walking_is_in_the_walking_range(ref, test_clips, category, walk):
    w = ref.walking
    clips = [m for m in test_clips if category[m.name] == "walk" and m.duration >= E.WALK_MIN_S]
    speed_in = np.mean([w.speed_range[0] <= E.median_speed(m) <= w.speed_range[1] for m in clips])
    turn_in = np.mean([w.turning_range[0] <= E.turning_rate(m) <= w.turning_range[1] for m in clips])
    assert speed_in >= 0.65 and turn_in >= 0.8
    s = E.walking_summary([E.walking_figures(walk[: 600 * 30 + 1])], w)
    assert s["speed_target"] and s["turning_target"] and s["n"] == 1
    assert 0.4 < s["minutes_in"] < 0.8  # real walking has slow minutes: 7 of the 10 in range


def test_still_and_straight_bodies_fail_walking(ref, walk):
    w = ref.walking
    still = E.walking_figures(E.frozen(walk, 1801))
    straight = E.walking_figures(_turning_glide(walk, 1801, 0.8, 0.0))
    s = E.walking_summary([still, still], w)
    assert s["speed"] == 0 and not s["speed_target"] and not s["turning_target"] and s["minutes_in"] == 0
    s = E.walking_summary([straight], w)
    assert s["speed_target"] and s["turning"] < 1 and not s["turning_target"]
    # a seed of another category is not a walking seed
    assert E.walking_summary([straight], w) == E.walking_summary([straight, E.walking_figures(walk[:301], "run")], w)
    assert E.walking_summary([], w)["speed_target"] is None


def test_turning_rate_formula_and_its_speed_gate(walk):
    turning_walk = _turning_glide(walk, 901, 1.0, 30.0)  # 30 deg/s while moving at 1 m/s
    assert E.turning_rate(turning_walk) == pytest.approx(30 * 60, rel=1e-3)
    assert E.turning_rate(_turning_glide(walk, 901, 0.0, 30.0)) == 0.0  # spinning on the spot: not going anywhere
    assert E.turning_rate(_turning_glide(walk, 901, 1.0, -30.0)) == pytest.approx(30 * 60, rel=1e-3)
    assert math.isnan(E.turning_rate(walk[:20]))
    assert E.median_speed(_turning_glide(walk, 901, 0.7, 0.0)) == pytest.approx(0.7, rel=1e-3)


def test_minute_bounds_and_per_minute(walk):
    assert E.minute_bounds(18001, 30.0) == [(i * 1800, (i + 1) * 1800) for i in range(10)]
    assert E.minute_bounds(1000, 30.0) == [(0, 1000)]
    assert E.minute_bounds(3700, 30.0) == [(0, 1800), (1800, 3600)]
    v = E.per_minute(_turning_glide(walk, 3601, 0.5, 0.0), E.median_speed)
    assert v == pytest.approx([0.5, 0.5], rel=1e-3)


# ------------------------------------------------------------------------------- activities
def test_real_mixed_activity_shows_several_categories_and_a_frozen_pose_one(ref, test_clips, category):
    clf = ref.classifier
    blocks = [concatenate([m for m in test_clips if category[m.name] == c], c)
              for c in ("jump", "run", "sport", "dance", "acrobatics", "everyday", "walk")]
    mixed = concatenate(blocks, "mixed")[: 600 * 30 + 1]
    t = E.minute_categories(mixed, clf)
    assert len(t) == 10 and E.distinct_categories(t) >= 4
    for m in test_clips[::75]:
        assert E.distinct_categories(E.minute_categories(E.frozen(m, 300 * 30 + 1), clf)) == 1
    # a replayed clip stays its own activity (a minute may be named by its neighbour's)
    assert E.distinct_categories(E.minute_categories(E.replayed(test_clips[0], 300 * 30 + 1), clf)) <= 2


def test_real_motion_meets_the_activities_target(ref, test_clips, walk):
    """The test split in the corpus's order (mostly walking subjects): >= 2 categories in at least
    half of its 10-minute windows; its 12 minutes of walking: named "walk" in >= 80 % of the minutes."""
    clf = ref.classifier
    whole = concatenate(test_clips, "test")
    res = [E.RolloutResult(w.name, "-", w.duration, {}, 0, 0, [], [], E.minute_categories(w, clf))
           for w in windows(whole, 600, 120)]
    s = E.timeline_summary(res)
    assert s["n"] == len(res) >= 3 and s["minutes"] == 10 and s["target"] and s["mean"] >= 1.5
    t = E.minute_categories(walk, clf)
    assert len(t) == 12 and t.count("walk") >= 10


def test_classifier_names_clips_better_than_the_walking_majority(ref, test_clips, category):
    clf = ref.classifier
    clips = test_clips[::3]
    named = [E.minute_categories(m, clf, minute_s=m.duration + 1)[0] for m in clips]
    acc = np.mean([n == category[m.name] for n, m in zip(named, clips)])
    walk_share = np.mean([category[m.name] == "walk" for m in clips])
    assert acc > walk_share
    assert set(clf.categories) == {"walk", "run", "jump", "dance", "sport", "everyday", "acrobatics", "other"}
    assert clf.vote["walk"] < clf.vote["everyday"]  # the majority category's windows weigh least


@pytest.mark.full
def test_the_vote_exponent_is_the_validation_choice():
    """The shipped exponent names the most validation bins right among the candidates that keep
    the walking minutes "walk" (at least 80 %), and it beats the plain majority (0)."""
    from lab.eval.calibration import VOTE_EXPONENTS, chosen_vote_exponent, vote_exponent_figures

    figures = vote_exponent_figures()
    assert set(figures) == set(VOTE_EXPONENTS) and E.VOTE_EXPONENT in figures
    keeping = {e: r["bins_right"] for e, r in figures.items() if r["walk_kept"] >= 0.8}
    assert max(keeping, key=keeping.get) == E.VOTE_EXPONENT == chosen_vote_exponent(figures)
    assert figures[E.VOTE_EXPONENT]["bins_right"] > figures[0.0]["bins_right"]
    assert all(r["n_bins"] >= 8 for r in figures.values())


def test_timeline_summary_needs_two_minutes_and_counts_categories():
    def r(t):
        return E.RolloutResult("x", "walk", 60.0 * len(t), {}, 0, 0, [], [], t)

    s = E.timeline_summary([r(["walk", "walk", "run"]), r(["walk"] * 3), r(["jump", "dance", "sport"])])
    assert s["mean"] == pytest.approx(2.0) and s["fraction"] == pytest.approx(2 / 3) and s["target"]
    assert s["minutes_by"]["walk"] == 5
    assert not E.timeline_summary([r(["walk"] * 3)] * 2 + [r(["walk", "run", "run"])])["target"]
    assert E.timeline_summary([r(["walk"]), r(["run"])])["target"] is None  # one minute: n/a
    assert E.timeline_summary([])["target"] is None


def test_plot_timeline_writes_a_png_atomically(tmp_path):
    rows = [E.RolloutResult(f"r{i}", "walk", 180, {}, 0, 0, [], [], t)
            for i, t in enumerate([["walk", "run", "jump"], ["walk", "walk", ""], ["dance"]])]
    import matplotlib

    backend = matplotlib.get_backend()
    out = E.plot_timeline(rows, tmp_path / "fig" / "timeline.png", ("walk", "run", "jump", "dance"))
    assert matplotlib.get_backend() == backend  # a notebook's inline backend must survive
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [p.name for p in out.parent.iterdir()] == ["timeline.png"]
    with pytest.raises(ValueError):
        E.plot_timeline([], tmp_path / "empty.png")


# ------------------------------------------------------------------------------- divergence
def test_divergence_threshold_is_half_the_typical_real_pose_distance(ref):
    assert 0.12 < ref.pose_median < 0.3
    assert ref.divergence_threshold == pytest.approx(E.DIVERGENCE_FRACTION * ref.pose_median)


def test_different_real_motions_diverge_and_identical_or_frozen_ones_do_not(ref, test_clips, category):
    th = ref.divergence_threshold
    walks = [m for m in test_clips if category[m.name] == "walk" and m.duration >= 10]
    subjects, picked = set(), []
    for m in walks:
        s = m.name.split("_")[0]
        if s not in subjects:
            subjects.add(s)
            picked.append(m[:300])
    assert len(picked) >= 3
    assert E.divergence_time(picked[:3], th) <= E.DIVERGENCE_LIMIT_S
    one = picked[0]
    assert E.divergence_time([one, one, one], th) == math.inf
    still = E.frozen(one, 300)
    assert E.divergence_time([still, still.to(torch.float32), still], th) == math.inf
    # samples that differ by a millimetre of noise have not diverged
    g = torch.Generator().manual_seed(0)
    noisy = [Motion(one.trans, one.rot, one.fps, SMPL22, "n"),
             Motion(one.trans + 1e-3 * torch.randn(one.trans.shape, generator=g), one.rot, one.fps, SMPL22, "n")]
    assert E.divergence_time(noisy, th) == math.inf
    with pytest.raises(ValueError):
        E.divergence_curve([one])


def test_divergence_curve_and_summary(test_clips):
    a, b = test_clips[0][:60], test_clips[1][:60]
    d = E.divergence_curve([a, b, a])  # pairs (a, b), (a, a), (b, a)
    from lab.eval.plausibility import heading_free_pose

    direct = E.pose_distance(heading_free_pose(a), heading_free_pose(b))
    np.testing.assert_allclose(d, 2 * direct / 3, rtol=1e-9)
    s = E.divergence_summary([1.0, 2.0, math.inf, 7.0])
    assert s["median"] == 4.5 and s["fraction"] == 0.5 and s["target"] is True
    assert E.divergence_summary([6.0, math.inf, 1.0])["target"] is False
    assert E.divergence_summary([])["target"] is None


# ------------------------------------------------------------------------------- one step
class _Fixed(nn.Module):
    """A stand-in model whose one-step prediction of frame t+1 is ``fn(x)[:, t]``."""

    def __init__(self, fn, noise_dim: int = 0):
        super().__init__()
        self.w = nn.Parameter(torch.zeros(1))
        self.fn, self.noise_dim = fn, noise_dim
        self.config = FeatureConfig(floor_height=True)  # every model's config is one
        self.checkpoint_info = {"train_config": {"fps": 30.0, "seq_len": 16}}
        self.seen_eps = None

    def forward(self, x, eps=None):
        self.seen_eps = eps
        return ModelOutput(self.fn(x), [])

    def predict(self, x, eps=None):  # SequenceModel.predict: the prediction from the past only
        return self(x, eps=eps).pred


@pytest.fixture(scope="module")
def one_step_windows(test_clips):
    return E.one_step_windows(_Fixed(lambda x: x[:, :-1]), test_clips[:12])


def test_one_step_windows_are_taken_into_the_model_space_like_a_rollout_seed(one_step_windows, test_clips):
    from lab.generate import seed_features

    x = one_step_windows
    assert x.shape[1:] == (16, 135) and x.shape[0] == sum(len(m) // 16 for m in test_clips[:12])
    f, _, _ = seed_features(_Fixed(None), test_clips[0][:16])
    torch.testing.assert_close(x[0], f.float())
    assert x[:, 0, :2].abs().max() < 1e-5  # the canonical origin: the window's first pelvis, above the floor
    assert (x[:, 0, 2] > 0.3).all()
    assert E.one_step_windows(_Fixed(None), test_clips[:12], max_windows=5).shape[0] == 5
    with pytest.raises(ValueError):
        E.one_step_windows(_Fixed(None), [test_clips[0][:10]])


def test_one_step_errors_score_every_predictor_on_the_same_targets(one_step_windows):
    x = one_step_windows
    oracle = _Fixed(lambda x: x[:, 1:], noise_dim=4)
    err = E.one_step_errors(oracle, x)
    assert oracle.seen_eps is not None and not oracle.seen_eps.any()  # the posterior mean: eps = 0
    assert err["model"] == {"e_rec": 0.0, "joint_m": pytest.approx(0.0, abs=1e-6)}
    assert err["copy last frame"]["e_rec"] == pytest.approx(M.e_rec(x[:, 1:-1], x[:, 2:]))
    assert err["constant velocity"]["e_rec"] == pytest.approx(M.e_rec(2 * x[:, 1:-1] - x[:, :-2], x[:, 2:]))
    # real motion is smooth: constant velocity beats copying, both by e_rec and in metres
    assert err["constant velocity"]["e_rec"] < err["copy last frame"]["e_rec"]
    assert 0.001 < err["constant velocity"]["joint_m"] < err["copy last frame"]["joint_m"] < 0.1
    assert E.one_step_summary(err) == {"e_rec": True, "joint_m": True, "target": True}
    copying = E.one_step_errors(_Fixed(lambda x: x[:, :-1]), x)  # a model that copies the last frame
    assert copying["model"] == copying["copy last frame"]
    assert E.one_step_summary(copying)["target"] is False


def test_decoder_ceiling_decodes_the_posterior_code_of_the_true_next_frame(one_step_windows):
    from lab.models import TwoStreamVRNN, VRNNConfig

    x = one_step_windows[:6]
    torch.manual_seed(0)
    m = TwoStreamVRNN(VRNNConfig(trans_input="heading", trans_embed=8, pose_embed=16, trans_hidden=8, pose_hidden=16,
                                 trans_latent=2, pose_latent=4, decoder_sees_frame=True, posterior_sees_next=True))
    got = E.decoder_ceiling(m, x)
    with torch.no_grad():
        pred = m(x, eps=torch.zeros(6, x.shape[1] - 1, m.noise_dim)).pred[:, 1:]
        forecast = m.predict(x, eps=torch.zeros(6, x.shape[1] - 1, m.noise_dim))[:, 1:]
    assert got == {"e_rec": M.e_rec(pred, x[:, 2:]), "joint_m": E.joint_error(pred, x[:, 2:])}
    assert got["e_rec"] != pytest.approx(M.e_rec(forecast, x[:, 2:]))  # the code of x_{t+1}, not the prior's mean
    # no posterior that sees the next frame
    assert E.decoder_ceiling(_Fixed(lambda x: x[:, 1:], noise_dim=4), x) is None


def test_joint_error_is_in_metres(one_step_windows):
    x = one_step_windows[:3]
    y = x.clone()
    y[..., :3] += torch.tensor([0.03, 0.0, 0.04])  # every joint moves by 5 cm
    assert E.joint_error(y, x) == pytest.approx(0.05, rel=1e-4)


# ------------------------------------------------------------------------------- whole rollouts
def test_real_minute_passes_and_a_frozen_one_fails_plausibility(ref, walk):
    real = E.evaluate_rollout(walk[:1801], "walk", ref, wall_s=1.0)
    still = E.evaluate_rollout(E.frozen(walk, 1801), "walk", ref)
    assert real.plausible and not still.plausible and real.wall_s == 1.0
    assert real.timeline and len(real.minute_speeds) == 1 == len(real.minute_turning)
    rows = {r["measure"]: r for r in E.plausibility_summary([real, still])}
    assert rows["frozen_s"]["rate"] == 0.5 and rows["frozen_s"]["target"] is False
    assert rows["finite"]["rate"] == 1.0 and rows["finite"]["target"] is True
    assert rows["speed_w1"]["applies"] == 0 and rows["speed_w1"]["target"] is None  # needs 300 s


def test_non_finite_rollout_is_counted_as_failing(ref, walk):
    m = walk[:301]
    bad = Motion(m.trans.clone(), m.rot.clone(), m.fps, SMPL22, "nan")
    bad.trans[100, 0] = float("nan")
    r = E.evaluate_rollout(bad, "walk", ref)
    assert not r.plausible and r.timeline == [] and math.isnan(r.median_speed)
    s = E.walking_summary([r], ref.walking)
    assert s["n"] == 1 and s["speed_target"] is False


def test_overall_and_speed():
    assert E.overall([E.Target("a", "1", "1", True)])
    assert not E.overall([E.Target("a", "1", "1", True), E.Target("b", "-", "-", None)])
    assert not E.overall([])
    s = E.speed_summary([1.0, 1.5, 9.0], minutes=10)
    assert s["limit"] == 2.0 and s["median"] == 1.5 and s["fraction"] == pytest.approx(2 / 3) and s["target"]
    assert E.speed_summary([0.4, 0.6, 0.7], minutes=1)["target"] is False


def test_benchmark_script_runs_and_prints_every_section(tmp_path, capsys, ref):
    spec = importlib.util.spec_from_file_location("perpetual_rollout", ROOT / "benchmarks" / "perpetual_rollout.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    noise, real_rollout = [], bench.rollout

    def spy(*a, **kw):
        if a[2] > 2:  # not the 2-frame warm-up that compiles the compiled loop before the timing
            noise.append(kw["seed"])
        return real_rollout(*a, **kw)

    bench.rollout = spy
    rc = bench.main(["--minutes", "0.2", "--max-clips", "2", "--no-progress", "--batch", "2",
                     "--checkpoint", str(ROOT / "lab" / "pretrained" / "vrnn_c_ares_gru.pt"),
                     "--figure-dir", str(tmp_path)])
    out = capsys.readouterr().out
    assert rc == 1  # a quick run never passes: the activities target needs >= 2 minutes
    for s in ("1. plausibility", "2. walking", "3. activities", "4. divergence", "5. one-step", "6. speed",
              "batched throughput", "FLOPs per frame", "| target | figure | threshold | verdict |", "OVERALL: FAIL",
              "generation loop:      compiled at batch 1, compiled at batch 2", "the loops:",
              "compiled", "x faster than the reference", "7. what a viewer sees", "two-sample classifier",
              "seed response over", "gait energy, rollouts", "validation-subject clips"):
        assert s in out
    assert "not the full protocol" in out and (tmp_path / "timeline.png").is_file()
    # each seed's rollout draws its own noise: with one noise sequence, a model that forgets its
    # seed frame makes one motion from every seed, and the pass rates count it many times
    assert noise[:2] == [0, 1] and "noise seed 0 + k for the k-th" in out
    verdict = out[out.index("| target | figure | threshold | verdict |"):].splitlines()
    assert len([line for line in verdict if line.startswith("| ")]) == 1 + len(THRESHOLDS) + 7 + 6


def test_the_test_subjects_are_scored_only_in_full_and_once(tmp_path, capsys, monkeypatch):
    """``--split test`` runs only as the recorded full protocol, and not twice for one model: the
    README's test section carries the scored model's sha256, and a second run is refused before
    anything is generated."""
    spec = importlib.util.spec_from_file_location("perpetual_rollout", ROOT / "benchmarks" / "perpetual_rollout.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    monkeypatch.setattr(bench, "rollout", lambda *a, **k: pytest.fail("nothing may be generated"))
    for argv in (["--split", "test"], ["--split", "test", "--record", "--max-clips", "3"],
                 ["--split", "test", "--record", "--minutes", "1"]):
        with pytest.raises(SystemExit):
            bench.main(argv)
        assert "scores the full protocol once" in capsys.readouterr().err
    readme = tmp_path / "README.md"
    sha = __import__("hashlib").sha256(bench.PRETRAINED_MODEL.read_bytes()).hexdigest()
    readme.write_text("x\n")
    bench.record_benchmark(readme, ["scored", f"model sha256 `{sha}`."], "test")
    assert bench.scored_test_sha(readme) == sha and bench.scored_test_sha(tmp_path / "none.md") is None
    monkeypatch.setattr(bench, "PRETRAINED_README", readme)
    with pytest.raises(SystemExit):
        bench.main(["--split", "test", "--record"])
    assert "already scored for this model" in capsys.readouterr().err
    bench.record_benchmark(readme, ["validation figures"], "val")
    text = readme.read_text()
    assert text.index("validation figures") > text.index("scored") and bench.scored_test_sha(readme) == sha


def test_benchmark_reference_is_one_object_for_every_spelling_of_its_fps(ref):
    from lab.eval.plausibility import FPS, corpus_reference

    assert E.benchmark_reference(30) is ref and E.benchmark_reference(fps=FPS) is ref
    assert E.benchmark_reference(FPS) is ref
    assert ref.plausibility is corpus_reference()  # the plausibility reference inside it is the one assess uses
