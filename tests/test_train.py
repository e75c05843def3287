"""Training: loss goes down, seeded reproducibility, NaN detection, checkpoints, resume."""

import dataclasses

import pytest
import torch

from lab.data import load_split
from lab.models import CheckpointError, TwoStreamVRNN, VRNNConfig, load_checkpoint
from lab.train import TrainConfig, TrainingDiverged, prepare_clips, sample_batch, train

TINY = dict(trans_embed=8, pose_embed=16, trans_hidden=16, pose_hidden=32, trans_latent=4, pose_latent=8)


@pytest.fixture(scope="module")
def clips():
    torch.set_num_threads(1)
    return prepare_clips(load_split("train", fps=30.0)[:4])  # 4 real clips + mirrors


def _cfg(**kw):
    base = dict(steps=12, batch_size=8, seq_len=24, lambda_vp=0.0, seed=3)
    base.update(kw)
    return TrainConfig(**base)


def _model(seed=0, **kw):
    torch.manual_seed(seed)
    return TwoStreamVRNN(VRNNConfig(**{**TINY, **kw}))


def test_prepare_clips_and_batches(clips):
    assert len(clips) == 8 and all(c.shape[1] == 135 for c in clips)
    assert torch.allclose(clips[0][0, :3], torch.zeros(3), atol=1e-5)  # canonical: pelvis at origin
    g = torch.Generator().manual_seed(0)
    b = sample_batch(clips, 5, 24, g)
    assert b.shape == (5, 24, 135) and torch.isfinite(b).all()
    with pytest.raises(ValueError, match="seq_len"):
        sample_batch(clips, 5, 10_000, g)


def test_training_learns_beyond_collapse(clips):
    """Fitting 8 fixed windows, the C-model (alpha-residual 0.9) learns to pass the pose through
    z: it predicts the next frame better than copying the current one, which a collapsed
    posterior cannot (the decoder sees only z, so with q(z) = N(0, I) the best it can do is
    ~0.9 n_i + 0.1 const, ``collapsed`` below). Judged on those windows with fixed posterior
    noise in raw units, so the check does not depend on the loss's scale. With the L1 in raw
    units instead of per-feature step units the posterior collapses (the reason for
    ``rec_units="step"``, see lab.losses)."""
    from lab.losses import reconstruction_loss

    L = 16
    windows = torch.stack([c[:L] for c in clips])  # 4 clips + mirrors, fixed windows
    eps = torch.randn(len(windows), L - 1, 40, generator=torch.Generator().manual_seed(5))

    def pose_l1(pred):
        return float(reconstruction_loss(pred, windows[:, 1:], reduction="sum")["pose"])

    def fit(units):
        m = _model(trans_embed=16, pose_embed=32, trans_hidden=32, pose_hidden=64, trans_latent=8, pose_latent=32,
                   rotate_z=False)
        cfg = _cfg(steps=200, batch_size=8, seq_len=L, lr=1e-2, lr_final=3e-3, rec_units=units)
        return m, train(m, list(windows), cfg, progress=False).history

    m, h = fit("step")
    assert len(h["loss"]) == 200 and all(torch.isfinite(torch.tensor(h["loss"])))
    assert sum(h["loss"][-20:]) < 0.85 * sum(h["loss"][:20])
    with torch.no_grad():
        n = m.normalize(m.representation(windows))[:, :-1]
        collapsed = pose_l1(m.from_representation(m.denormalize(0.9 * n), windows[:, :-1]))
        trained = pose_l1(m(windows, eps).pred)
    zero_velocity = pose_l1(windows[:, :-1])
    assert trained < 0.95 * zero_velocity < collapsed, (trained, zero_velocity, collapsed)
    kl_step = sum(h["kl_raw_1"][-20:]) / 20  # nats per sequence
    assert kl_step > 20.0

    _, h_raw = fit("raw")
    assert sum(h_raw["kl_raw_1"][-20:]) / 20 < 0.25 * kl_step  # raw units: (nearly) collapsed


def test_training_is_reproducible(clips):
    a = train(_model(), clips, _cfg(), progress=False).history["loss"]
    b = train(_model(), clips, _cfg(), progress=False).history["loss"]
    c = train(_model(), clips, _cfg(seed=4), progress=False).history["loss"]
    assert a == b
    assert a != c


def test_nan_detection(clips):
    bad = [c.clone() for c in clips]
    for c in bad:
        c[5, 10] = float("nan")
    with pytest.raises(TrainingDiverged, match="non-finite loss at step 0"):
        train(_model(), bad, _cfg(), progress=False)


def test_checkpoint_round_trip_and_mismatch(clips, tmp_path):
    r = train(_model(), clips, _cfg(steps=3), progress=False)
    path = tmp_path / "m.pt"
    r.save(path)
    ck = torch.load(path, weights_only=True)  # plain data only
    assert ck["model_class"] == "TwoStreamVRNN" and ck["model_config"]["pose_hidden"] == 32
    assert len(ck["data_stats"]["feat_mean"]) == 135 and isinstance(ck["data_stats"]["feat_std"][0], float)
    m2 = load_checkpoint(path)
    for k, v in r.model.state_dict().items():
        assert torch.equal(v, m2.state_dict()[k]), k
    x = clips[0][None, :10]
    eps = torch.randn(1, 9, m2.noise_dim)
    assert torch.allclose(r.model(x, eps).pred, m2(x, eps).pred)
    with pytest.raises(CheckpointError, match="pose_hidden: checkpoint 32 vs model 64"):
        load_checkpoint(path, config=VRNNConfig(**{**TINY, "pose_hidden": 64}))
    with pytest.raises(CheckpointError, match="pose_hidden"):
        train(_model(pose_hidden=64), clips, _cfg(steps=5), resume=path, progress=False)
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="junk.pt"):
        load_checkpoint(tmp_path / "junk.pt")
    with pytest.raises(FileNotFoundError):
        load_checkpoint(tmp_path / "missing.pt")


def test_resume_continues_identically(clips, tmp_path):
    cfg = _cfg(steps=10)
    full = train(_model(), clips, cfg, progress=False)
    half = train(_model(), clips, cfg, progress=False, until=5)
    half.save(tmp_path / "half.pt")
    resumed = train(_model(seed=99), clips, cfg, resume=tmp_path / "half.pt", progress=False)
    assert resumed.history["loss"] == full.history["loss"]
    for k, v in full.model.state_dict().items():
        assert torch.allclose(v, resumed.model.state_dict()[k], atol=1e-6), k


def test_resume_with_a_fitted_prior_process_and_own_rollouts_continues_identically(clips, tmp_path):
    """A stopped run's checkpoint carries a fitted prior process; the resumed run must still
    roll its own windows out with the N(0, I) prior the uninterrupted run trains with."""
    kw = dict(decoder_sees_frame=True, posterior_sees_next=True, prior_process="fitted")
    cfg = _cfg(steps=8, own_rollout=0.5, own_rollout_ramp=0.0)
    full = train(_model(**kw), clips, cfg, progress=False)
    half = train(_model(**kw), clips, cfg, progress=False, until=4)
    assert not torch.equal(half.model.z_phi, torch.zeros_like(half.model.z_phi))  # the stopped run was fitted
    half.save(tmp_path / "half.pt")
    resumed = train(_model(seed=99, **kw), clips, cfg, resume=tmp_path / "half.pt", progress=False)
    assert resumed.history["loss"] == full.history["loss"]
    for k, v in full.model.state_dict().items():
        assert torch.allclose(v, resumed.model.state_dict()[k], atol=1e-6), k


def test_bfloat16_precision_trains_like_float32(clips):
    """Mixed precision (TrainConfig.precision="bfloat16", torch.autocast): the same batches and
    noise, losses within bfloat16's rounding of float32's, weights still float32."""
    f32 = train(_model(), clips, _cfg(steps=6), progress=False)
    bf16 = train(_model(), clips, _cfg(steps=6, precision="bfloat16"), progress=False)
    a, b = torch.tensor(f32.history["loss"]), torch.tensor(bf16.history["loss"])
    assert torch.isfinite(b).all() and not torch.equal(a, b)  # it did run in bfloat16 ...
    assert ((a - b).abs() / a.abs()).max() < 1e-2  # ... on the same path
    assert all(p.dtype == torch.float32 for p in bf16.model.parameters())
    with pytest.raises(ValueError, match="precision"):
        _cfg(precision="float16")


def test_prepare_clips_floor_height_keeps_the_pelvis_height_above_the_floor():
    walk, crawl = load_split("train", fps=30.0)[0], [m for m in load_split("train", fps=30.0) if m.name == "crawl"][0]
    for m in (walk, crawl):
        rel = prepare_clips([m], mirror=False)[0]
        abs_ = prepare_clips([m], mirror=False, floor_height=True)[0]
        h = m.trans[:, 2].float()
        assert torch.allclose(abs_[:, 2], h, atol=1e-4)  # world floor is z = 0
        assert torch.allclose(rel[:, 2], h - h[0], atol=1e-4)  # the paper's frame: relative to frame 0
        assert torch.equal(abs_[:, 3:], rel[:, 3:]) and torch.equal(abs_[:, :2], rel[:, :2])
    # the point of it: a lying crawl and a standing walk no longer share z = 0
    assert prepare_clips([crawl], mirror=False, floor_height=True)[0][0, 2] < 0.3
    assert prepare_clips([walk], mirror=False, floor_height=True)[0][0, 2] > 0.8


def test_trained_model_carries_its_settings_for_rollout(clips, tmp_path):
    """rollout() reads fps from model.checkpoint_info and floor_height from model.config: a
    freshly trained model must carry the same as its saved and reloaded checkpoint."""
    motions = load_split("train", fps=30.0)[:3]
    r = train(_model(floor_height=True), motions, _cfg(steps=2, fps=25.0), progress=False)
    stored = r.model.checkpoint_info["train_config"]
    assert stored["fps"] == 25.0 and "floor_height" not in stored
    r.save(tmp_path / "m.pt")
    back = load_checkpoint(tmp_path / "m.pt")
    assert back.checkpoint_info["train_config"] == r.model.checkpoint_info["train_config"]
    assert back.config == r.model.config and back.config.floor_height is True


def test_older_checkpoints_keep_their_representation_choices(tmp_path):
    """A checkpoint written while floor_height and rotate_z were TrainConfig fields (the shipped
    one) loads with both in its model config; one that sets them in both places keeps the model's."""
    from lab.models import save_checkpoint

    m = _model()
    save_checkpoint(tmp_path / "old.pt", m, train_config=_cfg())
    ck = torch.load(tmp_path / "old.pt", weights_only=True)
    for name in ("floor_height", "rotate_z"):
        del ck["model_config"][name]
    ck["train_config"].update(floor_height=True, rotate_z=False)
    torch.save(ck, tmp_path / "old.pt")
    back = load_checkpoint(tmp_path / "old.pt")
    assert back.config.floor_height is True and back.config.rotate_z is False
    ck["model_config"]["floor_height"] = False
    torch.save(ck, tmp_path / "old.pt")
    assert load_checkpoint(tmp_path / "old.pt").config.floor_height is False
    ck["train_config"]["rotate_z"] = "yes"  # moved, then checked like every model field
    torch.save(ck, tmp_path / "old.pt")
    with pytest.raises(CheckpointError, match=r"old.pt: VRNNConfig.rotate_z = 'yes': must be true or false"):
        load_checkpoint(tmp_path / "old.pt")


def test_own_rollout_targets_are_the_real_frames_where_the_inputs_are_real(clips):
    from lab.models.common import rotate_features_z
    from lab.train import own_rollout_targets

    x = sample_batch(clips, 4, 24, torch.Generator().manual_seed(0)).double()
    assert torch.allclose(own_rollout_targets(x, x), x[:, 1:], atol=1e-9)
    # inputs that drifted (turned by 1 rad and moved 2 m from frame 10 on): the targets of those
    # frames are the real next poses, moved and turned with the drifted body
    c, s = torch.tensor(0.5403).double(), torch.tensor(0.8415).double()
    drift = rotate_features_z(x, c, s)
    drift[..., :2] += 2.0
    inputs = torch.cat([x[:, :10], drift[:, 10:]], 1)
    t = own_rollout_targets(x, inputs)
    assert torch.allclose(t[:, 10:], drift[:, 11:], atol=1e-3)  # c, s rounded to 4 digits
    assert torch.allclose(t[:, :9], x[:, 1:10], atol=1e-9)
    assert torch.allclose(t[:, 10:, 9:], x[:, 11:, 9:], atol=1e-9)  # local joints: the real ones


def test_own_rollout_training_runs_reproducibly(clips):
    cfg = _cfg(own_rollout=0.5, own_rollout_ramp=0.0, steps=6)
    a = train(_model(trans_input="heading"), clips, cfg, progress=False).history["loss"]
    b = train(_model(trans_input="heading"), clips, cfg, progress=False).history["loss"]
    plain = train(_model(trans_input="heading"), clips, _cfg(steps=6), progress=False).history["loss"]
    assert a == b and all(map(torch.isfinite, torch.tensor(a)))
    assert a[1:] != plain[1:]  # the own-rollout windows change the loss


def test_foot_contact_loss_sees_sliding_feet_only():
    from lab.data import load_sample
    from lab.losses import foot_contact_loss

    x = prepare_clips([load_sample("walk")], mirror=False)[0][None].double()
    exact = float(foot_contact_loss(x[:, 1:], x, x))
    # the same prediction with the whole body pushed 3 cm further per frame: planted feet slide
    glide = x[:, 1:].clone()
    glide[..., 0] += 0.03
    slid = float(foot_contact_loss(glide, x, x))
    assert exact < 0.3 * slid
    # a foot in the air (the real foot moves) may move: only planted frames count
    assert float(foot_contact_loss(glide, x, x, reduction="mean")) > 0


def test_training_with_the_contact_term_runs(clips):
    r = train(_model(trans_input="heading"), clips, _cfg(lambda_contact=5.0, steps=4), progress=False)
    assert len(r.history["contact"]) == 4 and all(v >= 0 for v in r.history["contact"])


def test_joint_loss_is_the_mean_joint_distance_in_cm():
    from lab.data import load_sample
    from lab.geometry.rotations import axis_angle_to_matrix, matrix_to_rot6d, rot6d_to_matrix
    from lab.geometry.skeleton import SMPL22
    from lab.losses import joint_loss

    x = prepare_clips([load_sample("walk")], mirror=False, floor_height=True)[0][None].double()
    target = x[:, 1:]
    assert float(joint_loss(target, target, reduction="mean")) < 1e-3  # the norm's 1e-6 m guard
    # the whole body 3 cm to the side: every joint 3 cm off, per frame and per sequence
    moved = target.clone()
    moved[..., 1] += 0.03
    torch.testing.assert_close(float(joint_loss(moved, target, reduction="mean")), 3.0, rtol=1e-6, atol=1e-6)
    assert float(joint_loss(moved, target)) == pytest.approx(3.0 * target.shape[1])
    # one rotation's error costs by what hangs below it: the spine's more than a wrist's
    def turned(joint):
        out = target.clone()
        sl = slice(3 + 6 * joint, 3 + 6 * (joint + 1))
        out[..., sl] = matrix_to_rot6d(rot6d_to_matrix(target[..., sl]) @ axis_angle_to_matrix(
            torch.tensor([0.1, 0.0, 0.0], dtype=x.dtype)))
        return float(joint_loss(out, target, reduction="mean"))

    names = list(SMPL22.names)
    assert turned(names.index("spine1")) > 3 * turned(names.index("left_wrist")) > 0


def test_training_with_the_forecast_and_joint_terms_runs(clips):
    r = train(_model(trans_input="heading", posterior_sees_next=True, decoder_sees_frame=True, floor_height=True),
              clips, _cfg(lambda_forecast=1.0, lambda_joint=1.0, steps=4), progress=False)
    assert len(r.history["forecast"]) == 4 and all(v > 0 for v in r.history["forecast"])
    assert len(r.history["joint"]) == 4 and all(v > 0 for v in r.history["joint"])


def test_a_train_config_that_recorded_a_removed_option_reads_only_at_its_kept_value():
    """A checkpoint's train_config written before an option was removed records it: at the one
    value training now runs as it reads as today's TrainConfig; any other value is refused by
    name (a resumed run must not silently drop a term it was trained with)."""
    from lab.models import CheckpointError
    from lab.train import REMOVED_OPTIONS, train_config_from_dict

    assert REMOVED_OPTIONS == {"weight_decay": 0.0, "contact_labels": "real", "contact_windows": "all",
                               "lambda_floor": 0.0}
    tc = dataclasses.asdict(_cfg(steps=7))
    assert train_config_from_dict({**tc, **REMOVED_OPTIONS}) == _cfg(steps=7)
    for name, other in (("weight_decay", 0.01), ("contact_labels", "own"), ("contact_windows", "teacher_forced"),
                        ("lambda_floor", 5.0)):
        with pytest.raises(CheckpointError, match=rf"x.pt: TrainConfig.{name} = .*removed"):
            train_config_from_dict({**tc, name: other}, "x.pt")
        with pytest.raises(TypeError):
            TrainConfig(**{name: other})


# --- training's fast path (TrainConfig.path, issue 16) -----------------------------------------
SHIPPED_LIKE = dict(trans_input="heading", decoder_sees_frame=True, posterior_sees_next=True,
                    residual="linear_except_step", alpha=0.97)


@pytest.mark.parametrize("extra", [{}, {"posterior_sees_next": False}])
def test_forward_with_forecast_decodes_predict_in_the_same_pass(clips, extra):
    model = _model(**{**SHIPPED_LIKE, **extra}).train()
    x = sample_batch(clips, 6, 20, torch.Generator().manual_seed(1))
    eps = torch.randn(6, 19, model.noise_dim, generator=torch.Generator().manual_seed(2))
    both = model(x, eps=eps, forecast=True)
    alone = model(x, eps=eps)
    torch.testing.assert_close(both.pred, alone.pred, rtol=1e-6, atol=1e-6)
    torch.testing.assert_close(both.extras["forecast"], model.predict(x, eps=torch.zeros_like(eps)),
                               rtol=1e-6, atol=1e-6)
    for q_both, q_alone in zip(both.posteriors, alone.posteriors):
        for a, b in zip(q_both, q_alone):
            torch.testing.assert_close(a, b, rtol=0, atol=0)
    assert "forecast" not in alone.extras


@pytest.mark.parametrize("reduction", ["sum", "mean"])
def test_joint_losses_are_the_separate_joint_losses(clips, reduction):
    from lab.losses import joint_loss, joint_losses

    target = sample_batch(clips, 5, 16, torch.Generator().manual_seed(4))[:, 1:]
    preds = [target + 0.05 * torch.randn(target.shape, generator=torch.Generator().manual_seed(s)) for s in (5, 6)]
    separate = [joint_loss(p, target, reduction=reduction) for p in preds]
    for a, b in zip(joint_losses(preds, target, reduction=reduction), separate):
        torch.testing.assert_close(a, b, rtol=1e-6, atol=0)
    # the compiled forward kinematics: the same values and gradients to float32 rounding
    grads = []
    for compiled in (False, True):
        leaves = [p.clone().requires_grad_() for p in preds]
        losses = joint_losses(leaves, target, reduction=reduction, compiled=compiled)
        (losses[0] + 2 * losses[1]).backward()
        grads.append([p.grad for p in leaves] + [torch.stack(losses).detach()])
    for a, b in zip(*grads):
        torch.testing.assert_close(b, a, rtol=1e-4, atol=1e-4 * float(a.abs().max()))


def test_fast_and_reference_paths_train_alike(clips):
    cfg = dict(lambda_forecast=1.0, lambda_joint=30.0, own_rollout=0.5, own_rollout_ramp=0.0,
               steps=10, kl_mode="charbonnier_sequence", rec_units="step")
    runs = {p: train(_model(**SHIPPED_LIKE, floor_height=True), clips, _cfg(path=p, **cfg), progress=False)
            for p in ("reference", "fast")}
    ref, fast = (torch.tensor(runs[p].history["loss"]) for p in ("reference", "fast"))
    # the same seed draws the same windows and noise: the losses start equal and stay close
    torch.testing.assert_close(fast[0], ref[0], rtol=1e-6, atol=0)
    torch.testing.assert_close(fast, ref, rtol=1e-3, atol=0)
    for key in ("joint", "forecast", "rec", "kl"):
        torch.testing.assert_close(torch.tensor(runs["fast"].history[key]),
                                   torch.tensor(runs["reference"].history[key]), rtol=1e-3, atol=1e-3)
    for a, b in zip(runs["fast"].model.parameters(), runs["reference"].model.parameters()):
        torch.testing.assert_close(a, b, rtol=1e-3, atol=1e-4)
    with pytest.raises(ValueError, match="TrainConfig.path"):
        TrainConfig(path="turbo")


def test_a_step_by_hand_is_the_first_step_of_train(clips):
    """fit_statistics + draw_batch + train_step, the loop train() runs, give train()'s own first
    step bit for bit: no hidden seed a notebook would have to copy."""
    import copy

    from lab.train import draw_batch, fit_statistics, learning_rate, train_step

    cfg = _cfg(lambda_forecast=1.0, lambda_joint=30.0, own_rollout=0.5, own_rollout_ramp=0.0, rec_units="step", steps=2)
    model = _model(**SHIPPED_LIKE)
    hand = copy.deepcopy(model)
    scale = fit_statistics(hand, clips, cfg)
    assert scale.shape == (135,) and bool((scale > 0).all())
    assert fit_statistics(copy.deepcopy(model), clips, dataclasses.replace(cfg, rec_units="raw")) is None
    hand.train()
    opt = torch.optim.Adam(hand.parameters(), lr=learning_rate(cfg, 0))
    batch = draw_batch(hand, clips, cfg, 0, torch.Generator().manual_seed(cfg.seed))
    assert batch.n_own == 4 and batch.x.shape == (8, 24, 135) and batch.target.shape == (8, 23, 135)
    parts, out = train_step(hand, opt, batch, cfg, rec_scale=scale)
    result = train(model, clips, cfg, progress=False)
    assert {k: result.history[k][0] for k in parts} == parts
    assert set(parts) >= {"loss", "rec", "kl", "joint", "forecast", "grad_norm", "kl_raw_0", "kl_raw_1"}


def test_each_training_option_accepts_exactly_its_listed_values():
    """The values each option of TrainConfig accepts, written out: adding one is a decision this
    test makes visible (every value is used by the shipped model or a stored result)."""
    from lab.losses.kl import KL_MODES
    from lab.train import PRECISIONS, TRAIN_PATHS

    assert PRECISIONS == ("float32", "bfloat16") and TRAIN_PATHS == ("fast", "reference")
    assert KL_MODES == ("standard", "charbonnier_sequence", "charbonnier_mean", "standard_mean")
    assert {f.name for f in dataclasses.fields(TrainConfig)} == {
        "lambda_ts", "lambda_kl", "lambda_vp", "kl_mode", "reduction", "rec_units", "steps", "batch_size", "seq_len",
        "lr", "lr_final", "grad_clip", "seed", "mirror", "fps", "own_rollout", "own_rollout_ramp", "lambda_contact",
        "lambda_forecast", "lambda_joint", "device", "precision", "path"}
    for name, allowed in (("precision", PRECISIONS), ("path", TRAIN_PATHS), ("kl_mode", KL_MODES),
                          ("reduction", ("sum", "mean")), ("rec_units", ("step", "raw"))):
        for value in allowed:
            TrainConfig(**{name: value})
        with pytest.raises(ValueError, match=name):
            TrainConfig(**{name: "other"})
