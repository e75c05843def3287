"""lab.eval.plausibility: the thresholds sit where the distribution of real validation motion
puts them (each measure fails at most one real validation clip in ten, the typical clip passes
every measure, and clips of the test subjects, which chose nothing, fail rarely), they are the
ones the calibration rule derives from the recorded figures, and every measure fails, each for
its own reason, on bad motion built from a real clip."""

import contextlib
import json
import math

import numpy as np
import pytest
import torch

import lab.eval.calibration as C
import lab.eval.plausibility as P
from lab.data import corpus_manifest, list_samples, load_corpus, load_sample
from lab.geometry.rotations import axis_angle_to_matrix, rotation_about_z
from lab.geometry.skeleton import SMPL22
from lab.motion import Motion

torch.set_num_threads(1)

MANIFEST = {c["clip"]: c for c in corpus_manifest()["clips"]}
LONG_CLIPS = {s: [n for n, c in MANIFEST.items() if c["split"] == s and c["seconds"] >= C.CALIBRATION_MIN_S]
              for s in ("val", "test")}
# DeepMimic samples, a few seconds each, retargeted from another performer and skeleton: only
# the walk and the punch pass every per-clip measure. The others fail for what they show: a jump
# or a spin kick spends a fifth of its seconds off the floor, a kick, a spin or a dance holds
# poses far from any the corpus has, acrobatics and getting up turn the head below the pelvis,
# (dance_b) a retargeting whose feet glide; "run" lasts 0.8 s, less than assess() needs.
DEEPMIMIC_OK = ("walk", "punch")
DEEPMIMIC_FAIL = {"jump": {"ground_contact"}, "kick": {"nearest_pose"}, "spin": {"skating", "nearest_pose"},
                  "spinkick": {"ground_contact", "nearest_pose"},
                  "backflip": {"ground_contact", "upright", "skating", "nearest_pose"},
                  "cartwheel": {"penetration_m", "upright", "nearest_pose"}, "crawl": {"upright", "nearest_pose"},
                  "dance_a": {"nearest_pose"}, "dance_b": {"skating"},
                  "getup_facedown": {"penetration_m", "upright", "nearest_pose"},
                  "getup_faceup": {"upright", "nearest_pose"},
                  "roll": {"penetration_m", "upright", "skating", "nearest_pose"}}
SAMPLES = list_samples()
WALK = "139_28"  # a test-subject clip, "Walking", 24.7 s
VAL_FAIL_AT_MOST = 0.10  # the rules sit above the 90th percentile (below the 10th): ~1 real clip in 10 near them
TEST_FAIL_AT_MOST = 0.2  # the test subjects crawl, pantomime and walk like a gorilla: more unusual than validation


@pytest.fixture(scope="module")
def ref():
    return P.corpus_reference()


@pytest.fixture(scope="module")
def clips():
    return {m.name: m for m in load_corpus(None) if m.name in set(LONG_CLIPS["val"] + LONG_CLIPS["test"])}


@pytest.fixture(scope="module")
def walk(clips):
    return clips[WALK]


@pytest.fixture(scope="module")
def calibration():
    return json.loads(C.CALIBRATION_JSON.read_text())


@pytest.fixture(scope="module")
def val_figures(ref):
    return C.calibration_figures("val", ref)


@pytest.fixture(scope="module")
def test_figures(ref):
    return C.calibration_figures("test", ref)


def _held(m: Motion, frame: int, n: int) -> Motion:
    """Frame ``frame`` of ``m`` repeated ``n`` times (a frozen body)."""
    return Motion(m.trans[frame].repeat(n, 1), m.rot[frame].repeat(n, 1, 1, 1), m.fps, SMPL22, "frozen")


def _values(v: P.Verdict) -> dict[str, float]:
    return {n: r.value for n, r in v.measures.items() if r.applies}


def _failing(name: str, figures: dict) -> tuple[list[str], int]:
    """The labels of the figures of ``name`` (its rule's sources) that fail its threshold, and their number."""
    figs = C.rule_figures(name, figures)
    return [label for x, label in figs if not P.THRESHOLDS[name].passes(x)], len(figs)


# --------------------------------------------------------------------------- real motion
def test_recorded_figures_are_the_validation_splits(val_figures, calibration):
    recorded = calibration["figures"]["val"]
    assert recorded.keys() == val_figures.keys() == set(C.WINDOWS) | {"clips"}
    assert sorted(val_figures["clips"]) == sorted(LONG_CLIPS["val"])
    for kind, figs in val_figures.items():
        assert figs.keys() == recorded[kind].keys(), kind
        for label, got in figs.items():
            assert got.keys() == recorded[kind][label].keys(), label
            for n, x in recorded[kind][label].items():  # frame counts may flip by a frame or two on another CPU
                tol = {"airborne_s": 0.07, "frozen_s": 0.07, "ground_contact": 0.01, "upright": 0.01,
                       "loop": 0.01}.get(n, 1e-6)
                assert got[n] == pytest.approx(x, rel=1e-4, abs=tol), (label, n)


@pytest.mark.parametrize("name", [n for n in P.THRESHOLDS if n != "finite"])
def test_each_measure_fails_at_most_one_real_validation_clip_in_ten(name, val_figures):
    failing, n = _failing(name, val_figures)
    assert len(failing) <= VAL_FAIL_AT_MOST * n, (name, failing)


@pytest.mark.parametrize("name", [n for n in P.THRESHOLDS if n != "finite"])
def test_each_measure_fails_few_clips_of_the_test_subjects(name, test_figures):
    """The test subjects' clips and windows, whose figures chose no threshold."""
    assert sorted(test_figures["clips"]) == sorted(LONG_CLIPS["test"])
    failing, n = _failing(name, test_figures)
    assert len(failing) <= TEST_FAIL_AT_MOST * n, (name, failing)


def test_the_median_real_validation_clip_passes_every_measure(val_figures, clips, ref):
    """Every measure's median passes, with room; and the clip nearest the median on every measure
    (by the mean distance of its ranks from the middle) passes the whole verdict."""
    figs = val_figures["clips"]
    names = sorted(figs)
    measures = sorted(figs[names[0]])
    x = np.array([[figs[c][n] for n in measures] for c in names])
    for j, n in enumerate(measures):
        th = P.THRESHOLDS[n]
        assert th.passes(np.median(x[:, j])), n
    ranks = x.argsort(0).argsort(0) / (len(names) - 1)
    typical = names[int(np.argmin(np.abs(ranks - 0.5).mean(1)))]
    v = P.assess(clips[typical], ref)
    assert v.ok, v.table()
    for kind in C.WINDOWS:  # the median window too
        for n in C.WINDOW_MEASURES[kind]:
            assert P.THRESHOLDS[n].passes(np.median([w[n] for w in val_figures[kind].values()])), n


@pytest.mark.parametrize("name", DEEPMIMIC_OK)
def test_deepmimic_samples_pass(name, ref):
    m = load_sample(name)
    v = P.assess(m, ref)
    assert v.ok, v.table()
    assert v.fps == m.fps and v.seconds == pytest.approx(m.duration)  # reported at the motion's own rate


def test_deepmimic_samples_that_fail_say_why(ref):
    """The other samples fail the measures their content explains (and nothing else)."""
    assert set(DEEPMIMIC_OK) | set(DEEPMIMIC_FAIL) | {"run"} == set(SAMPLES)
    for name, failed in DEEPMIMIC_FAIL.items():
        assert set(P.assess(load_sample(name), ref).failed()) == failed, name


# --------------------------------------------------------------------------- calibration
def test_thresholds_are_the_ones_the_rule_derives_from_the_validation_figures(calibration):
    val = calibration["figures"]["val"]
    assert len(val["clips"]) == len(LONG_CLIPS["val"])
    assert set(calibration["figures"]) == {"val"}  # the calibration reads the validation split alone
    assert set(P.THRESHOLDS) == set(P.RULES) | {"finite"}
    for name, th in P.THRESHOLDS.items():
        if name == "finite":
            continue
        rule, row = P.RULES[name], calibration["thresholds"][name]
        figs = [x for x, _ in C.rule_figures(name, val)]
        assert th.value == C.rule_threshold(name, C.rule_quantile(name, val)) == row["threshold"], name
        assert row["stored"] == th.value and row["rule"] == rule.text() and row["n"] == len(figs), name
        for k, q in (("median", 50), ("p10", 10), ("p90", 90)):
            assert row[k] == pytest.approx(np.percentile(figs, q), abs=1e-12), (name, k)
        assert row["fails"] == [label for x, label in C.rule_figures(name, val) if not th.passes(x)], name
        # per category of the manifest, over the clips alone
        cats = row["by_category"]
        if "clips" in rule.sources:
            assert sum(c["n"] for c in cats.values()) == len(val["clips"]), name
            for cat, c in cats.items():
                x = [v[name] for clip, v in val["clips"].items() if MANIFEST[clip]["category"] == cat]
                assert c["n"] == len(x) and c["p90"] == pytest.approx(np.percentile(x, 90), abs=1e-12), (name, cat)
        else:
            assert cats == {}, name
        # the rule's quantile figure passes, with the margin the rule adds
        q = C.rule_quantile(name, val)
        assert (q < th.value) if th.op == "<=" else (q > th.value), name


def test_threshold_rounding_and_rule():
    assert C._round_out(0.7957, ">=") == 0.79 and C._round_out(0.933, "<=") == 0.94
    assert C._round_out(-0.1033, ">=") == -0.11 and C._round_out(4.755, "<=") == 4.8
    assert C._round_out(0.56, "<=") == 0.56 and C._round_out(10.03, "<=") == 11
    assert C.rule_threshold("upright", 1.0) == 0.9 and C.rule_threshold("loop", 0.0874) == 0.14
    assert C.rule_threshold("spread_m", 0.0944) == 0.062 and C.rule_threshold("penetration_m", -0.0213) == -0.032
    assert C.rule_threshold("frozen_s", 2.87) == 5.8
    assert [P.RULES[n].text() for n in ("skating", "frozen_s", "upright", "spread_m")] == [
        "1.5 x p90", "2 x p90", "p10 - 0.1", "p10 / 1.5"]
    with pytest.raises(ValueError, match="op must be"):
        P.Threshold("x", "<", 1.0, "", "").passes(0.5)
    with pytest.raises(ValueError, match="no figure of loop"):
        C.rule_figures("loop", {"clips": {}, "60s": {}, "300s": {}})


def test_reference_is_cached_and_its_figures_are_real(ref):
    assert P.corpus_reference() is ref
    assert P.corpus_reference(30) is ref and P.corpus_reference(fps=P.FPS) is ref and P.corpus_reference(P.FPS) is ref
    assert ref.clips == sum(c["split"] == "train" for c in MANIFEST.values())
    assert 0.05 < ref.nn_heldout_p95 < 0.2  # m: held-out people are a few cm from a training pose
    assert 0.02 < ref.skate < 0.2  # m/s
    assert 0.3 < ref.speeds.mean() < 1.0 and np.all(np.diff(ref.speeds) >= 0)
    assert 0.8 < np.median(ref.statures) < 1.0 and np.all(np.diff(ref.statures) >= 0)  # m: mostly on straight legs
    assert len(ref.statures) == ref.poses.n  # every 3rd training frame, as the reference poses
    assert ref.poses.n == sum(math.ceil(c["frames"] / 3) for c in MANIFEST.values() if c["split"] == "train")


def test_nearest_poses_are_a_kd_trees_exact_distances(ref, walk, monkeypatch):
    """The matrix-product search gives the exact nearest distance (the KD-tree's, to float64
    rounding), across blocks of queries, for real poses, poses of the set itself and far ones."""
    from scipy.spatial import cKDTree

    monkeypatch.setattr(P, "NN_BLOCK", 7)  # several blocks and a partial last one
    rng = np.random.default_rng(0)
    real = P.heading_free_pose(walk)[::40].reshape(-1, 63)
    own = ref.poses.data[rng.choice(ref.poses.n, 5, replace=False)]
    far = own + rng.normal(0.0, 0.3, own.shape)
    q = np.concatenate([real, own, far])
    want, _ = cKDTree(ref.poses.data).query(q, k=1)
    got = ref.poses.distances(q)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    assert np.all(got[len(real):len(real) + 5] == 0.0)  # a pose of the set is at distance 0, exactly
    assert np.all(got[:len(real)] > 0.005) and np.all(got[-5:] > 0.2)
    np.testing.assert_allclose(ref.nearest(q), np.minimum(want / math.sqrt(21), P.NN_CAP), rtol=0, atol=1e-15)
    with pytest.raises(ValueError, match=r"NearestPoses needs \(N, D\) poses with N >= 1, got shape \(0, 63\)"):
        P.NearestPoses(np.zeros((0, 63)))


# --------------------------------------------------------------------------- bad motion fails
def _fails(m: Motion, own: str, ref) -> P.Verdict:
    v = P.assess(m, ref)
    assert own in v.failed(), v.table()
    assert not v.ok
    return v


def test_floating_body_fails_ground_contact_and_airborne(walk, ref):
    t = walk.trans.clone()
    t[:, 2] += 0.5
    v = _fails(Motion(t, walk.rot, walk.fps, SMPL22, "floating"), "ground_contact", ref)
    assert "airborne_s" in v.failed() and v["ground_contact"].value == 0
    assert v["airborne_s"].value == pytest.approx(len(walk) / walk.fps)


def test_sunk_body_fails_floor_penetration(walk, ref):
    t = walk.trans.clone()
    t[:, 2] -= 0.3
    v = _fails(Motion(t, walk.rot, walk.fps, SMPL22, "sunk"), "penetration_m", ref)
    assert v["penetration_m"].value < -0.25


def test_upside_down_body_fails_uprightness(walk, ref):
    rot = walk.rot.clone()
    flip = axis_angle_to_matrix(torch.tensor([math.pi, 0.0, 0.0]))
    rot[:, 0] = flip @ rot[:, 0]
    t = walk.trans.clone()
    t[:, 2] += 0.1  # head (now lowest) near the floor
    v = _fails(Motion(t, rot, walk.fps, SMPL22, "upside down"), "upright", ref)
    assert v["upright"].value == 0


def test_frozen_body_fails_freezing(walk, ref):
    v = _fails(_held(walk, 100, 600), "frozen_s", ref)
    assert v["frozen_s"].value == pytest.approx(20.0, abs=0.1)
    assert not v["speed_w1"].applies and not v["loop"].applies  # 20 s: too short for those


def test_long_frozen_rollout_fails_speed_distribution_and_spread(walk, ref):
    v = _fails(_held(walk, 100, int(P.SPEED_LONG_S * walk.fps) + 1), "speed_w1", ref)
    assert {"frozen_s", "spread_m"} <= set(v.failed())
    assert v["speed_w1"].value == pytest.approx(ref.speeds.mean(), rel=1e-6)  # W1 to a point mass at 0
    assert v["loop"].passed  # a still body is frozen, not looping


def test_wobbling_body_is_not_frozen_but_fails_pose_spread(walk, ref):
    """A body that keeps swaying its arms a little: moving (not frozen), but it never varies its pose."""
    T = int(70 * walk.fps)
    m = _held(walk, 100, T)
    t = torch.arange(T) / walk.fps
    for j in (SMPL22.index("left_shoulder"), SMPL22.index("right_shoulder")):
        m.rot[:, j] = m.rot[:, j] @ axis_angle_to_matrix(torch.stack([0 * t, 0 * t, 0.1 * torch.sin(15 * t)], -1))
    v = _fails(m, "spread_m", ref)
    assert v["frozen_s"].passed and v["jitter"].passed
    assert "loop" in v.failed()  # and its sway comes back every 0.84 s


def test_jittering_body_fails_jitter(walk, ref):
    g = torch.Generator().manual_seed(0)
    noise = axis_angle_to_matrix(torch.randn(len(walk), 22, 3, generator=g) * 0.03)  # ~1.7° per joint per frame
    v = _fails(Motion(walk.trans, walk.rot @ noise, walk.fps, SMPL22, "jitter"), "jitter", ref)
    assert v["jitter"].value > 3


def test_gliding_body_fails_foot_skating(walk, ref):
    """A standing pose carried across the floor at 1 m/s: every foot joint on the floor slides."""
    m = _held(walk, 0, 300)
    m.trans[:, 0] += torch.arange(300) / walk.fps
    v = _fails(m, "skating", ref)
    assert v["skating"].value * ref.skate == pytest.approx(1.0, rel=0.02)  # m/s


def _stretched(m: Motion, k: float) -> Motion:
    """``m`` with its pelvis carried ``k`` times as far over the floor as its legs walk it."""
    t = m.trans.clone()
    t[:, :2] = t[:1, :2] + k * (t[:, :2] - t[:1, :2])
    return Motion(t, m.rot, m.fps, SMPL22, f"{m.name} x{k:g}")


def test_walk_on_a_fast_trajectory_fails_foot_skating(walk, ref):
    _fails(_stretched(walk, 3.0), "skating", ref)


def test_foot_skating_four_times_the_corpus_median_fails(walk, ref, calibration):
    """The issue's yardstick: a skating figure four times the real validation clips' median fails,
    and so does a real walk whose pelvis travels 40 % further than its steps, which lands beyond it;
    nothing else gives it away."""
    median = calibration["thresholds"]["skating"]["median"]
    assert not P.THRESHOLDS["skating"].passes(4 * median)
    assert P.THRESHOLDS["skating"].passes(median) and P.assess(walk, ref)["skating"].passed
    v = P.assess(_stretched(walk, 1.4), ref)
    assert v["skating"].value > 4 * median
    assert v.failed() == ["skating"], v.table()


def test_short_loop_fails_loops(walk, ref):
    seg = walk[60:90]  # 1 s of walking, tiled for 60 s
    n = 61
    rot = seg.rot.repeat(n, 1, 1, 1)
    step = seg.trans[-1] - seg.trans[0] + (seg.trans[1] - seg.trans[0])
    trans = torch.cat([seg.trans + k * step * torch.tensor([1.0, 1.0, 0.0]) for k in range(n)])
    m = Motion(trans, rot, walk.fps, SMPL22, "loop")
    v = _fails(m, "loop", ref)
    assert v["loop"].value > 0.9
    assert P.assess(walk, ref)["loop"].applies is False  # 25 s: too short to judge


def _crouched(m: Motion) -> Motion:
    """``m`` with both hips flexed 1 rad and both knees 1.6 rad, feet put back on the floor: a
    walk in a deep crouch (every pose a real person could hold, but not for minutes on end)."""
    rot = m.rot.clone()
    for j, a in (("left_hip", -1.0), ("right_hip", -1.0), ("left_knee", 1.6), ("right_knee", 1.6)):
        j = SMPL22.index(j)
        rot[:, j] = rot[:, j] @ axis_angle_to_matrix(torch.tensor([a, 0.0, 0.0])).to(rot.dtype)
    out = Motion(m.trans.clone(), rot, m.fps, SMPL22, "crouched " + m.name)
    out.trans[:, 2] -= torch.from_numpy(P.lowest_joint_height(out) - P.lowest_joint_height(m)).to(out.trans.dtype)
    return out


def test_crouched_walk_fails_stature_and_nothing_else_of_the_floor(walk, ref):
    """Five minutes of walking in a deep crouch: feet on the floor, head up, poses near real ones;
    only the distribution of the pelvis height above the feet gives it away."""
    tiled = C.concatenate([walk] * 13, "tiled walk")  # 321 s
    assert tiled.duration >= P.SPEED_LONG_S
    real = P.assess(tiled, ref)
    assert real["stature_w1"].applies and real["stature_w1"].passed, real.table()
    crouched = _crouched(tiled)
    v = _fails(crouched, "stature_w1", ref)
    assert np.median(P.stature(crouched)) < 0.65 < 0.85 < np.median(P.stature(tiled))
    assert v["stature_w1"].value > 2 * P.THRESHOLDS["stature_w1"].value
    for n in ("ground_contact", "airborne_s", "penetration_m", "upright"):
        assert v[n].passed, (n, v.table())
    assert not P.assess(walk, ref)["stature_w1"].applies  # 25 s: too short to judge


def test_crumpled_body_fails_nearest_pose(walk, ref):
    g = torch.Generator().manual_seed(0)
    axes = torch.nn.functional.normalize(torch.randn(21, 3, generator=g), dim=-1)
    folded = axis_angle_to_matrix(axes * 2.5)  # every joint bent 143° about a random axis
    rot = walk.rot.clone()
    rot[:, 1:] = folded
    v = _fails(Motion(walk.trans, rot, walk.fps, SMPL22, "crumpled"), "nearest_pose", ref)
    # random extreme poses sit 3.0-4.0 x as far from the corpus as held-out people (seeds 0-3,
    # 1.5-3 rad); real lying or crawling poses reach 3.3-3.8 x (DeepMimic crawl, getup_facedown)
    assert v["nearest_pose"].value > 1.5 * P.THRESHOLDS["nearest_pose"].value


def test_non_finite_motion_fails_finite_and_skips_the_rest(walk, ref):
    t = walk.trans.clone()
    t[10, 1] = float("nan")
    with pytest.raises(ValueError, match="NaN"):  # a Motion refuses it when built ...
        Motion(t, walk.rot, walk.fps, SMPL22, "nan")
    bad = Motion(walk.trans.clone(), walk.rot, walk.fps, SMPL22, "nan")
    bad.trans[10, 1] = float("nan")  # ... but one written into afterwards is caught by assess
    v = P.assess(bad, ref)
    assert v.failed() == ["finite"] and not v.ok
    assert "not computed" in v.table()


# --------------------------------------------------------------------------- definitions
def test_measures_are_fps_aware(walk, ref):
    """The same motion at 60 fps: the same seconds airborne and frozen, the same verdict."""
    t = walk.trans.clone()
    t[90:120, 2] += 0.4  # a 1-s hop, 30 frames at 30 fps
    m = Motion(t, walk.rot, walk.fps, SMPL22, "hop")
    fast = m.resample(60.0)
    assert P.longest_airborne(m) == pytest.approx(1.0, abs=0.1)
    assert P.longest_airborne(fast) == pytest.approx(P.longest_airborne(m), abs=0.05)
    assert P.foot_skating(fast) == pytest.approx(P.foot_skating(m), rel=0.3)
    a, b = P.assess(m, ref), P.assess(fast, ref)
    assert a.failed() == b.failed() == ["airborne_s"]


def test_heading_free_pose_ignores_position_and_facing(walk):
    R = rotation_about_z(torch.tensor(1.1)).to(walk.rot.dtype)
    rot = walk.rot.clone()
    rot[:, 0] = R @ rot[:, 0]
    moved = Motion(walk.trans @ R.T + torch.tensor([3.0, -2.0, 0.0]), rot, walk.fps, SMPL22)
    assert np.abs(P.heading_free_pose(moved) - P.heading_free_pose(walk)).max() < 1e-4
    assert np.abs(np.angle(np.exp(1j * (P.heading(moved) - P.heading(walk) - 1.1)))).max() < 1e-4


def test_measure_formulas_on_known_signals(walk):
    m = _held(walk, 0, 61)  # 2 s standing
    h = P.lowest_joint_height(m)
    assert h.shape == (61,) and abs(h[0]) < 0.1
    for dz, contact, air in ((0.0, 1.0, 0.0), (0.2, 0.0, 61 / 30), (-0.2, 0.0, 0.0)):
        t = m.trans.clone()
        t[:, 2] += dz
        lifted = Motion(t, m.rot, m.fps, SMPL22)
        assert P.ground_contact(lifted) == contact and P.longest_airborne(lifted) == pytest.approx(air)
        assert P.floor_penetration(lifted) == pytest.approx(h[0] + dz, abs=1e-5)
    assert P.upright_fraction(m) == 1.0 and P.longest_frozen(m) == pytest.approx(m.duration)
    s = P.stature(m)  # standing: the pelvis about 0.9 m above the feet, wherever the floor is
    assert s.shape == (61,) and 0.8 < s[0] < 1.0 and np.ptp(s) < 1e-6
    lifted = Motion(m.trans + torch.tensor([0.0, 0.0, 0.3]), m.rot, m.fps, SMPL22)
    assert np.allclose(P.stature(lifted), s, atol=1e-5)
    assert P.foot_skating(m) < 1e-4 and P.jitter(m) == pytest.approx(1.0, abs=1e-3)
    assert P.pelvis_speed(m).shape == (61 - 15,) and P.pelvis_speed(m).max() < 1e-6


def test_concatenate_joins_clips_without_a_jump(clips):
    a, b = clips[WALK], clips["139_30"]
    c = C.concatenate([a, b], "ab")
    assert len(c) == len(a) + len(b) and c.name == "ab"
    seam = (c.trans[len(a), :2] - c.trans[len(a) - 1, :2]).norm()
    assert seam < 1e-5
    assert torch.allclose(c.trans[len(a):, 2], b.trans[:, 2])
    ws = C.windows(c, 10.0, 5.0)
    assert all(w.duration == pytest.approx(10.0) for w in ws) and ws[1].name == "ab 5-15 s"


# --------------------------------------------------------------------------- bad input
def test_bad_input_is_refused_with_the_reason(walk, ref):
    with pytest.raises(ValueError, match=r"lasts 0.50 s; needs at least 1 s"):
        P.assess(walk[:16], ref)
    with pytest.raises(ValueError, match=r"loop_fraction needs at least 10 s"):
        P.loop_fraction(walk[:100])
    with pytest.raises(ValueError, match=r"pose_spread needs at least 60 s"):
        P.pose_spread(walk)
    with pytest.raises(ValueError, match=r"has 1 frames .* foot_skating needs at least 2"):
        P.foot_skating(walk[:1])
    with pytest.raises(TypeError, match="expected a lab.motion.Motion"):
        P.assess(walk.trans, ref)
    with pytest.raises(ValueError, match="thresholds missing for \\['loop'\\]"):
        P.assess(walk, ref, {k: v for k, v in P.THRESHOLDS.items() if k != "loop"})
    with pytest.raises(ValueError, match="split must be 'val' or 'test'"):
        C.calibration_figures("train", ref)


def test_verdict_table_and_dict(walk, ref):
    v = P.assess(walk, ref)
    text = v.table()
    assert text.splitlines()[0] == f"plausibility of {WALK} ({walk.duration:.1f} s): PASS"
    assert len(text.splitlines()) == 1 + len(P.THRESHOLDS)
    assert "n/a" in text and "needs >= 60 s" in text and f"<= {P.THRESHOLDS['nearest_pose'].value:g} x held-out" in text
    d = v.to_dict()
    assert d["ok"] is True and d["measures"]["upright"]["threshold"]["value"] == P.THRESHOLDS["upright"].value
    json.dumps(d)


# --------------------------------------------------------------------------- the CLI's summary
def test_cli_generate_prints_the_verdict(tmp_path, capsys, ref):
    from lab.cli import main

    args = ["generate", "--seed-clip", "walk", "--no-progress", "--threads", "1", "--samples", "2"]
    assert main([*args, "--frames", "360", "--out", str(tmp_path / "m.npz")]) == 0  # 12 s: assessed
    out = capsys.readouterr().out
    table = out[out.index("plausibility of walk sample 0 (12.0 s): "):].splitlines()
    assert table[0].endswith(("PASS", "FAIL")) and len(table) == 1 + len(P.THRESHOLDS) + 1
    assert any(line.split()[1:2] == ["ground_contact"] for line in table[1:])
    assert table[-1].startswith("plausibility of walk sample 1: ")
    assert main([*args, "--frames", "60", "--out", str(tmp_path / "s.npz")]) == 0  # 2 s: not assessed
    assert "plausibility: not assessed (the motion lasts 2.0 s" in capsys.readouterr().out


def test_joints_once_runs_the_kinematics_once_for_its_motion_only(walk, monkeypatch):
    """Inside ``joints_once(m)`` every measure gets m's joints from one forward-kinematics pass
    (read-only, so no measure can change them for the next); another motion still gets its own;
    outside, every call computes afresh. ``assess`` gives the same figures either way."""
    calls = []
    fk = Motion.joint_positions
    monkeypatch.setattr(Motion, "joint_positions", lambda self: calls.append(self.name) or fk(self))
    other = Motion(walk.trans + torch.tensor([0.0, 0.0, 0.5]), walk.rot, walk.fps, name="lifted")
    with P.joints_once(walk):
        a, b = P.joints(walk), P.joints(walk)
        lifted = P.joints(other)
    assert a is b and not a.flags.writeable
    with pytest.raises(ValueError, match="read-only"):
        a[0, 0, 0] = 1.0
    np.testing.assert_allclose(lifted[..., 2] - a[..., 2], 0.5, atol=1e-6)  # the other motion's own joints
    assert calls == [walk.name, "lifted"]
    assert np.array_equal(P.joints(walk), a) and P.joints(walk) is not a  # outside: computed again
    assert len(calls) == 4

    monkeypatch.setattr(P, "joints_once", lambda m: contextlib.nullcontext())  # assess without it
    long_walk = C.concatenate([walk] * 3)
    before = len(calls)
    plain = _values(P.assess(long_walk))
    assert len(calls) - before > 5  # each measure its own pass
    monkeypatch.undo()
    assert _values(P.assess(long_walk)) == plain and "loop" in plain
