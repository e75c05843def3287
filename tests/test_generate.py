"""Rollouts: shapes, finite, seeded, different seeds differ, back in the seed's world frame."""

import numpy as np
import pytest
import torch

from lab.data import load_sample
from lab.generate import rollout, rollout_features, seed_features
from lab.geometry.rotations import geodesic_angle, rot6d_to_matrix, rotation_about_z
from lab.geometry.skeleton import SMPL22
from lab.models import TwoStreamVRNN, VRNNConfig, load_pretrained
from lab.motion import Motion
from lab.train import prepare_clips

TINY = dict(trans_embed=8, pose_embed=16, trans_hidden=16, pose_hidden=32, trans_latent=4, pose_latent=8)


@pytest.fixture(scope="module")
def walk():
    torch.set_num_threads(1)
    return load_sample("walk").resample(30.0) if load_sample("walk").fps != 30.0 else load_sample("walk")


@pytest.fixture(scope="module")
def model(walk):
    torch.manual_seed(0)
    m = TwoStreamVRNN(VRNNConfig(**TINY))
    m.fit_normalization(prepare_clips([walk]))
    return m.eval()


def _moved(m: Motion, angle=1.0, shift=(5.0, -3.0, 0.0)) -> Motion:
    R = rotation_about_z(torch.tensor(angle)).to(m.rot.dtype)
    rot = m.rot.clone()
    rot[:, 0] = R @ m.rot[:, 0]
    return Motion(m.trans @ R.T + torch.tensor(shift, dtype=m.trans.dtype), rot, m.fps, m.skeleton, m.name)


def test_rollout_shapes_finite_seeded(model, walk):
    seed = walk[:1]
    a = rollout(model, seed, 40, n_samples=3, seed=7)
    b = rollout(model, seed, 40, n_samples=3, seed=7)
    c = rollout(model, seed, 40, n_samples=3, seed=8)
    assert len(a) == 3 and all(len(m) == 41 for m in a)
    assert all(torch.isfinite(m.trans).all() and torch.isfinite(m.rot).all() for m in a)
    for x, y in zip(a, b):
        assert torch.equal(x.trans, y.trans) and torch.equal(x.rot, y.rot)
    assert not torch.allclose(a[0].trans, c[0].trans)
    assert not torch.allclose(a[0].trans[1:], a[1].trans[1:])  # samples in a batch differ
    # sample k of a seed does not depend on how many samples were asked for
    one = rollout(model, seed, 40, n_samples=1, seed=7)[0]
    five = rollout(model, seed, 40, n_samples=5, seed=7)
    assert torch.allclose(one.trans, a[0].trans, atol=1e-6) and torch.allclose(five[2].trans, a[2].trans, atol=1e-6)
    assert torch.allclose(one.rot, five[0].rot, atol=1e-6)
    # rotations stay rotations
    eye = torch.eye(3).expand(41, 22, 3, 3)
    assert torch.allclose(a[0].rot @ a[0].rot.transpose(-1, -2), eye, atol=1e-4)


def test_rollout_with_prefix(model, walk):
    out = rollout(model, walk[:10], 5, n_samples=2, seed=0)
    assert len(out[0]) == 15
    assert torch.equal(out[0].trans[:10], walk.trans[:10].float())


def test_rollout_back_in_original_world(model, walk):
    moved = _moved(walk[:1])
    out = rollout(model, moved, 5, n_samples=2, seed=1)[0]
    # first generated frame is close to the seed frame in the ORIGINAL world (5 m away from 0)
    assert (out.trans[1] - moved.trans[0]).norm() < 0.3
    assert geodesic_angle(out.rot[1, 0], moved.rot[0, 0]).item() < 0.5
    # and the same as the unmoved rollout, moved
    ref = _moved(rollout(model, walk[:1], 5, n_samples=2, seed=1)[0])
    assert torch.allclose(out.trans, ref.trans, atol=1e-3)
    assert torch.allclose(out.rot, ref.rot, atol=1e-3)


def test_rollout_errors(model, walk):
    with pytest.raises(ValueError):
        rollout(model, walk[:1], 5, n_samples=0)


def test_pretrained_loads_and_rolls_out(walk):
    from lab.pretrained.train_shipped import MODEL_CONFIG

    m = load_pretrained()
    assert type(m).__name__ == "TwoStreamVRNN" and m.config.rnn == "gru" and m.config == MODEL_CONFIG
    out = rollout(m, walk[:1], 60, n_samples=2, seed=0)
    assert all(torch.isfinite(o.trans).all() for o in out)
    assert (out[0].trans[-1] - out[1].trans[-1]).norm() > 1e-4


@pytest.mark.parametrize("floor_height", [False, True])
def test_rollout_floor_height_round_trips_the_height(walk, floor_height):
    """With its config's floor_height the model works on the height above the floor; rollout must
    add the seed's first-frame pelvis height going in and take it off coming out, or a
    near-identity model (alpha close to 1) would jump by ~0.9 m on its first generated frame."""
    torch.manual_seed(0)
    m = TwoStreamVRNN(VRNNConfig(**{**TINY, "alpha": 0.99, "floor_height": floor_height}))
    m.fit_normalization(prepare_clips([walk], floor_height=floor_height))
    out = rollout(m.eval(), walk[:1], 5, seed=0)[0]
    assert abs(float(out.trans[1, 2] - walk.trans[0, 2])) < 0.05


# --- the compiled loop (lab.models.vrnn_compiled) against the reference (TwoStreamVRNN.step) ------
FAST_CONFIGS = {  # the shipped model's family, and each way the compiled loop draws z
    "shipped-like": dict(trans_input="heading", decoder_sees_frame=True, posterior_sees_next=True),
    "paper posterior": dict(trans_input="heading"),
    "fitted prior process": dict(trans_input="heading", decoder_sees_frame=True, posterior_sees_next=True,
                                 prior_process="fitted"),
    "fitted prior process, linear residual but the step": dict(trans_input="heading", decoder_sees_frame=True,
                                                               posterior_sees_next=True, prior_process="fitted",
                                                               residual="linear_except_step"),
}


def _heading_model(walk, **kw):
    torch.manual_seed(1)
    m = TwoStreamVRNN(VRNNConfig(**TINY, **kw))
    m.fit_normalization(prepare_clips([walk]))
    with torch.no_grad():  # untrained weights are near 0; make every layer matter
        for p in m.parameters():
            p.mul_(3.0)
        if m.config.prior_process == "fitted":  # a process far from N(0, I), so that its recursion matters
            m.z_mean.uniform_(-0.5, 0.5)
            m.z_phi.fill_(0.9)
            m.z_gain.fill_(0.6)
            m.z_theta.fill_(0.4)
    return m.eval()


def test_rollout_with_gravity_takes_the_compiled_loop_at_larger_batches(walk, monkeypatch):
    """rollout's default gravity goes into the loop choice: at a batch where the compiled loop
    leads only with gravity, it runs there with gravity and the reference runs without."""
    import lab.generate as generate

    shipped = load_pretrained()
    taken = []
    choose = generate.generation_path
    monkeypatch.setattr(generate, "generation_path", lambda *a, **k: taken.append(choose(*a, **k)) or taken[-1])
    batch = generate.COMPILED_MAX_BATCH + 1
    rollout(shipped, walk[:1], 2, n_samples=batch, seed=0)
    rollout(shipped, walk[:1], 2, n_samples=batch, seed=0, gravity=None)
    assert taken == ["compiled", "reference"]


@pytest.mark.parametrize("batch", [1, 2])
@pytest.mark.parametrize("name", list(FAST_CONFIGS))
def test_compiled_loop_equals_the_reference_to_float_rounding(walk, name, batch):
    m = _heading_model(walk, **FAST_CONFIGS[name])
    if m.forecast_coef is not None:  # a forecast whose both coefficients matter
        m.forecast_coef.copy_(torch.stack([torch.full((135,), 0.6), torch.full((135,), -0.3)]) * m._forecast_mask())
    a = rollout(m, walk[:3], 30, n_samples=batch, seed=5, path="reference")
    b = rollout(m, walk[:3], 30, n_samples=batch, seed=5, path="compiled")
    for x, y in zip(a, b):
        assert torch.equal(x.trans[:4], y.trans[:4]) and torch.equal(x.rot[:4], y.rot[:4])  # prefix + first step: torch
        # float32 rounding, grown by a recurrence whose weights were scaled up: ~1e-6 after 10 steps
        assert torch.allclose(x.trans[:13], y.trans[:13], atol=1e-5)
        assert torch.allclose(x.rot[:13], y.rot[:13], atol=1e-5)
        assert torch.allclose(x.trans, y.trans, atol=1e-3) and torch.allclose(x.rot, y.rot, atol=1e-3)


def test_generation_path_choice_and_errors(walk, model):
    from lab.generate import COMPILED_MAX_BATCH, GRAVITY_MAX_BATCH, PATHS, generation_path

    assert PATHS == ("auto", "reference", "compiled")
    shipped = load_pretrained()
    assert generation_path(shipped, 1) == "compiled" and generation_path(shipped, COMPILED_MAX_BATCH) == "compiled"
    assert generation_path(shipped, COMPILED_MAX_BATCH + 1) == "reference"  # batched torch matmuls win there
    # with gravity the compiled loop, whose gravity is part of its step, leads further
    assert COMPILED_MAX_BATCH < GRAVITY_MAX_BATCH
    assert generation_path(shipped, GRAVITY_MAX_BATCH, gravity=True) == "compiled"
    assert generation_path(shipped, GRAVITY_MAX_BATCH + 1, gravity=True) == "reference"
    assert generation_path(shipped, 1, path="reference") == "reference"
    assert generation_path(shipped, 1, dtype=torch.float64) == "reference"
    assert generation_path(model, 1) == "reference"  # velocity input: no compiled loop
    with pytest.raises(ValueError, match="trans_input='heading'"):
        generation_path(model, 1, path="compiled")
    with pytest.raises(ValueError, match="float32"):
        generation_path(shipped, 1, dtype=torch.float64, path="compiled")
    with pytest.raises(ValueError, match="path must be one of"):
        rollout(shipped, walk[:1], 3, path="numpy")


def test_compiled_loop_on_the_shipped_model_stays_with_the_reference_for_a_minute(monkeypatch):
    """The shipped model is not chaotic at this precision: from a real walking seed the compiled
    loop's pelvis path stays within a centimetre of the reference's for a minute. A loop that is
    subtly wrong -- here the residual without its fitted forecast -- walks off within the minute."""
    from lab.eval.benchmark import benchmark_seeds
    from lab.models import vrnn_compiled

    shipped = load_pretrained()
    walk = next(s.motion for s in benchmark_seeds(30.0) if s.category == "walk")
    ref = rollout(shipped, walk[:1], 1800, seed=100, path="reference")[0]
    fast = rollout(shipped, walk[:1], 1800, seed=100, path="compiled")[0]
    assert (ref.trans - fast.trans).norm(dim=-1).max() < 0.01
    assert (ref.rot - fast.rot).abs().max() < 0.01
    init = vrnn_compiled.CompiledRollout.__init__

    def no_forecast(self, *a, **k):  # the compiled code cannot be patched; its inputs can
        init(self, *a, **k)
        self.forecast[:] = 0.0

    monkeypatch.setattr(vrnn_compiled.CompiledRollout, "__init__", no_forecast)
    bad = rollout(shipped, walk[:1], 1800, seed=100, path="compiled")[0]
    assert (ref.trans - bad.trans).norm(dim=-1).max() > 0.1


@pytest.mark.full
def test_compiled_loop_stays_in_the_references_distribution_for_minutes():
    """Over minutes float rounding sends the two loops apart (the compiled loop sums its matmuls
    in another order than torch); what must agree is the motion's kind. From one seed of each
    benchmark category, 2-minute rollouts of both loops fail the same plausibility measures (if
    any) and walk at speeds within 0.15 m/s of each other (their median pelvis speeds)."""
    from lab.eval.benchmark import benchmark_seeds
    from lab.eval.plausibility import assess, pelvis_speed

    shipped = load_pretrained()
    seeds = {}
    for s in benchmark_seeds(30.0):
        seeds.setdefault(s.category, s.motion)
    for category, seed in seeds.items():
        a = rollout(shipped, seed[:1], 3600, seed=7, path="reference")[0]
        b = rollout(shipped, seed[:1], 3600, seed=7, path="compiled")[0]
        va, vb = assess(a), assess(b)
        assert va.failed() == vb.failed(), (category, str(va), str(vb))
        speed_a, speed_b = float(np.median(pelvis_speed(a))), float(np.median(pelvis_speed(b)))
        assert abs(speed_a - speed_b) < 0.15, (category, speed_a, speed_b)


def test_compiled_loop_gives_each_sample_the_same_numbers_whatever_its_block(monkeypatch):
    """The compiled loop steps ``CompiledRollout.block`` samples together (each weight row read
    once per block); a sample's frames are the same bits with blocks of 1, 3 (the last block
    short) and 8, gravity included."""
    from lab.models import vrnn_compiled
    from lab.motion.gravity import GRAVITY

    shipped = load_pretrained()
    f, _, _ = seed_features(shipped, load_sample("roll").resample(30.0)[:1])
    prefix = f.float()[None].repeat(10, 1, 1)
    runs = {}
    for block in (1, 3, 8):
        monkeypatch.setattr(vrnn_compiled.CompiledRollout, "block", block)
        runs[block] = rollout_features(shipped, prefix, 200, torch.Generator().manual_seed(4), path="compiled",
                                       gravity=GRAVITY)
    assert torch.equal(runs[1], runs[3]) and torch.equal(runs[1], runs[8])
    assert not torch.equal(runs[1][0], runs[1][1])  # ten different samples
    assert (runs[1][:, 1:] - runs[1][:, :-1]).abs().max() > 0  # that move


def test_compiled_forward_kinematics_is_gravitys_bit_for_bit():
    """The compiled loop's lowest joint (``vrnn_compiled_kernel.lowest_joint_height``) is
    ``lab.motion.gravity.lowest_joint_height``'s number, to the bit, on random poses (where the arms
    are often lowest) and on upright ones (where it skips them)."""
    from lab.models.common import normalize_6d
    from lab.models.vrnn_compiled_kernel import lowest_joint_height as compiled_lowest
    from lab.motion.gravity import fk_link_table, lowest_joint_height

    lower, upper, root, reach = fk_link_table()
    rows, heights = np.zeros((22, 3)), np.zeros(22)
    g = torch.Generator().manual_seed(0)
    frames = torch.cat([torch.randn(200, 3, generator=g), torch.randn(200, 132, generator=g)], 1)
    upright = torch.cat([torch.tensor([0.0, 0.0, 0.9]).expand(100, 3), torch.eye(3)[:, :2].T.reshape(6).repeat(100, 22)
                         + 0.05 * torch.randn(100, 132, generator=g)], 1)
    for x in torch.cat([frames, upright]):
        x = torch.cat([x[:3], normalize_6d(x[3:].reshape(22, 6)).reshape(132)]).float().numpy()
        want = lowest_joint_height(x.tolist(), 0.25)
        assert compiled_lowest(x.astype(np.float64), 0.25, lower, upper, root, reach, rows, heights) == want


# ------------------------------------------------------------------------- conforming the seed
@pytest.fixture(scope="module")
def corpus_model():
    """A tiny VRNN whose normalisation is fitted on real CMU corpus clips (whose retarget holds
    the collars, toes and spine2 fixed)."""
    from lab.data import load_corpus

    torch.manual_seed(0)
    m = TwoStreamVRNN(VRNNConfig(**TINY))
    m.fit_normalization(prepare_clips(load_corpus("train")[:12]))
    return m.eval()


def test_conform_seed_sets_what_the_training_data_held_fixed(corpus_model, walk):
    from lab.generate import seed_features
    from lab.models.common import normalize_6d

    m = corpus_model
    x, _, _ = seed_features(m, walk[:3])  # DeepMimic: identity collars, a spread spine
    y = m.conform_seed(x)
    fixed = (m.feat_std[9:] <= m.std_floor).unflatten(0, (21, 6)).all(-1)  # joints 1..21
    names = [SMPL22.names[1 + j] for j in fixed.nonzero()[:, 0].tolist()]
    assert {"left_collar", "right_collar"} <= set(names), f"the CMU corpus's collars should be fixed: {names}"
    j6 = lambda v: v[:, 9:].unflatten(-1, (21, 6))  # noqa: E731  (frames, 21 joints, 6)
    mean = m.feat_mean[9:].unflatten(0, (21, 6))
    # the fixed joints take the training rotation; the seed was far from it there
    assert torch.allclose(j6(y)[:, fixed], normalize_6d(mean[fixed]).expand(3, -1, -1), atol=1e-5)
    z = (j6(x)[:, fixed] - mean[fixed]).abs() / m.feat_std[9:].unflatten(0, (21, 6))[fixed]
    assert z.max() > 10
    # their children are turned back: each child's orientation relative to the fixed joint's
    # parent, R_j R_c, is the seed's, so the arms point where they did
    R, R2 = rot6d_to_matrix(x[:, 3:].unflatten(-1, (22, 6))), rot6d_to_matrix(y[:, 3:].unflatten(-1, (22, 6)))
    moved = set()
    for j in (1 + fixed.nonzero()[:, 0]).tolist():
        for c in SMPL22.children(j):
            assert torch.allclose(R2[:, j] @ R2[:, c], R[:, j] @ R[:, c], atol=1e-5), (SMPL22.names[j], SMPL22.names[c])
            moved.add(c)
        moved.add(j)
    assert {SMPL22.index("left_shoulder"), SMPL22.index("right_shoulder")} <= moved
    # pelvis, root orientation and every other joint are the seed's, bit for bit
    others = [k for k in range(1, 22) if k not in moved]
    assert torch.equal(y[:, :9], x[:, :9])
    assert torch.equal(y[:, 3:].unflatten(-1, (22, 6))[:, others], x[:, 3:].unflatten(-1, (22, 6))[:, others])
    r6 = y[:, 3:].unflatten(-1, (22, 6))
    assert torch.allclose(normalize_6d(r6), r6, atol=1e-6)  # still rotations
    assert torch.allclose(m.conform_seed(y), y, atol=1e-5)  # idempotent
    # a model whose normalisation was never fitted changes nothing
    unfitted = TwoStreamVRNN(VRNNConfig(**TINY))
    assert torch.equal(unfitted.conform_seed(x), x)


def test_rollout_feeds_the_model_the_conformed_seed(corpus_model, walk, monkeypatch):
    from lab.generate import rollout_features, seed_features

    m = corpus_model
    x = seed_features(m, walk[:1])[0][None]

    def run(prefix):
        return rollout_features(m, prefix, 20, [torch.Generator().manual_seed(3)], path="reference")

    conformed = run(x)
    assert torch.allclose(conformed, run(m.conform_seed(x)), atol=1e-4)
    monkeypatch.setattr(TwoStreamVRNN, "conform_seed", lambda self, v: v)
    assert not torch.allclose(conformed, run(x), atol=1e-3)  # the wiring is what made the difference
    # rollout() still returns the seed frame itself, bit for bit
    monkeypatch.undo()
    out = rollout(m, walk[:1], 5, seed=0)[0]
    assert torch.equal(out.rot[0], walk.rot[0]) and torch.equal(out.trans[0], walk.trans[0])
