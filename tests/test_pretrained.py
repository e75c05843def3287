"""The shipped models: they load with weights_only, are configured as documented, and roll out.

Behaviour only (no timings: ``benchmarks/perpetual_rollout.py`` prints those).
"""

import dataclasses
import json

import pytest
import torch

from lab.data import load_sample, load_split
from lab.eval.plausibility import THRESHOLDS, longest_frozen
from lab.eval.rollout_stats import pelvis_height, reference_stats
from lab.generate import rollout
from lab.models import TwoStreamVRNN, load_pose_prior, load_pretrained
from lab.motion.features import FEATURE_FIELDS
from lab.pretrained import C_MODEL_PATH, POSE_PRIOR_PATH
from lab.pretrained.train_shipped import MODEL_CONFIG, TRAIN_CONFIG
from lab.train import REMOVED_OPTIONS, train_config_from_dict

N = 300  # 10 s at 30 fps


@pytest.fixture(scope="module")
def model():
    torch.set_num_threads(1)
    return load_pretrained()


@pytest.fixture(scope="module")
def seed_run():
    return load_sample("run").resample(30.0)[:1]


@pytest.fixture(scope="module")
def ref():
    return reference_stats(load_split("train", fps=30.0))


def test_files_are_plain_data_and_small():
    for path in (C_MODEL_PATH, POSE_PRIOR_PATH):
        ck = torch.load(path, map_location="cpu", weights_only=True)  # raises on pickled objects
        assert isinstance(ck, dict)
    assert C_MODEL_PATH.stat().st_size <= 10e6
    ck = torch.load(C_MODEL_PATH, weights_only=True)
    assert ck["model_class"] == "TwoStreamVRNN" and len(ck["data_stats"]["feat_std"]) == 135
    assert (C_MODEL_PATH.parent / "README.md").read_text().count("python -m lab.pretrained.train_shipped") >= 1


def test_config_as_documented(model):
    assert isinstance(model, TwoStreamVRNN) and not model.training
    c = model.config
    assert c == MODEL_CONFIG  # the recipe in lab/pretrained/train_shipped.py is what was shipped
    assert c.rnn == "gru" and c.alpha == 0.97 and c.residual == "linear_except_step"
    # generation's prior process was fitted after training (lab.models.latent_process), not
    # left at its N(0, I) start, with its slow part stretched (prior_timescale): phi^(1/8) >= 0.9
    # wherever the codes' own lag-1 autocorrelation is above 0.43
    assert c.prior_process == "fitted" and c.prior_timescale == 8.0 and float(model.z_phi.median()) > 0.9
    assert not torch.equal(model.z_gain, torch.ones_like(model.z_gain))
    tc = model.checkpoint_info["train_config"]
    # every stored field is the recipe's, or an option the lab removed since, at the value it kept
    # (REMOVED_OPTIONS); the representation choices it still records there are the model
    # config's now (load_checkpoint moved them, and MODEL_CONFIG above has them)
    assert set(tc) - set(FEATURE_FIELDS) - set(REMOVED_OPTIONS) <= set(dataclasses.asdict(TRAIN_CONFIG))
    assert {k: tc[k] for k in REMOVED_OPTIONS if k in tc} == {k: REMOVED_OPTIONS[k] for k in REMOVED_OPTIONS if k in tc}
    assert {k: tc[k] for k in FEATURE_FIELDS} == {k: getattr(MODEL_CONFIG, k) for k in FEATURE_FIELDS}
    assert train_config_from_dict(tc) == TRAIN_CONFIG
    assert tc["fps"] == 30.0 and tc["kl_mode"] == "charbonnier_sequence" and tc["lambda_vp"] == 1e-4
    assert tc["mirror"] and tc["seed"] == 0
    prior = load_pose_prior()
    assert prior.config.latent == 32 and prior.encoder_net[2].in_features == 63  # 21 joints x 3


def _in_range(m, ref) -> float:
    h = pelvis_height(m)
    return float(((h >= ref.height_min - 0.2) & (h <= ref.height_max + 0.2)).mean())


def test_short_rollout_finite_seeded_moving(model, seed_run, ref):
    a = rollout(model, seed_run, N, n_samples=2, seed=11)
    b = rollout(model, seed_run, N, n_samples=2, seed=11)
    c = rollout(model, seed_run, N, n_samples=2, seed=12)
    for x, y in zip(a, b):
        assert torch.equal(x.trans, y.trans) and torch.equal(x.rot, y.rot)
    assert (a[0].rot - c[0].rot).abs().max() > 1e-2  # another seed, another motion
    assert (a[0].rot - a[1].rot).abs().max() > 1e-2  # two samples of one batch differ
    for m in a + c:
        assert len(m) == N + 1
        assert torch.isfinite(m.trans).all() and torch.isfinite(m.rot).all()
        # still moving in the last 5 s: not one 1-s window frozen there (``longest_frozen``; 5 s is
        # below the calibrated threshold and above the real validation clips' 90th percentile, 2.9 s)
        assert longest_frozen(m[-150:]) < min(5.0, THRESHOLDS["frozen_s"].value)


def test_ten_seconds_stay_in_height_range(model, ref):
    for seed in ("run", "dance_b", "spinkick"):
        m = rollout(model, load_sample(seed).resample(30.0)[:1], N, n_samples=4, seed=11)
        assert min(_in_range(x, ref) for x in m) >= 0.99, seed


def test_recipe_ablation_tables_have_one_cell_per_column():
    import types

    from lab.pretrained import recipe_ablation as RA

    args = types.SimpleNamespace(steps=10, seeds=2, minutes=1.0)
    one = {"model": {"e_rec": 0.0123}, "copy last frame": {"e_rec": 0.02}, "constant velocity": {"e_rec": 0.006}}
    rows = [dict(name="a", rec=1.0, kl_pose=2.0, plausible=0.5, failing=[("jitter", 3)], speed=0.2, diverge_3s=0.1,
                 seconds=3.0, one_step=one)]
    text = RA.to_markdown(rows, args)
    table = [line for line in text.splitlines() if line.startswith("|")]
    assert len(table) == 3 and all(line.count("|") == 8 + 1 for line in table), table
    assert "0.0123" not in text  # the one-step errors are stored in the JSON, not shown


def test_recipe_ablation_ends_on_the_shipped_recipe():
    """The paper table's last row trains exactly the shipped recipe (but for its short schedule),
    and the rows up to recipe r2's keep the recipe they were measured on (docs/history/RECIPES.md)."""
    from lab.pretrained import recipe_ablation as RA

    name, model_kw, train_kw = RA.ROWS[-1]
    assert "(shipped)" in name
    assert RA.row_configs(model_kw, train_kw, TRAIN_CONFIG.steps) == (MODEL_CONFIG, TRAIN_CONFIG)
    old = [i for i, (n, _, _) in enumerate(RA.ROWS) if "(recipe r2)" in n][0]
    for _, model_kw, train_kw in RA.ROWS[: old + 1]:
        mc, tc = RA.row_configs(model_kw, train_kw, 2500)
        assert (mc.alpha, mc.residual, mc.prior_timescale, tc.lambda_forecast, tc.lambda_joint) == (
            0.9, "alpha", 1.0, 0.0, 0.0)


def test_recipe_ablation_rows_come_from_the_stored_table_or_fail_early(tmp_path, capsys):
    """--rows trains only some rows; the rest must be stored, measured with the same settings.
    Every failure here happens before any data is loaded or model trained."""
    from lab.pretrained import recipe_ablation as RA

    out = tmp_path / "ABLATION.md"
    with pytest.raises(SystemExit):  # no stored rows at all
        RA.main(["--rows", "0", "--out", str(out)])
    assert "holds no row" in capsys.readouterr().err
    stored = json.loads((RA.PRETRAINED_DIR / "ABLATION.json").read_text())
    (tmp_path / "ABLATION.json").write_text(json.dumps(stored))
    with pytest.raises(SystemExit):  # other settings than the stored rows'
        RA.main(["--rows", "0", "--steps", "10", "--out", str(out)])
    assert "measured with" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        RA.main(["--rows", "99", "--out", str(out)])
    assert "the table has rows" in capsys.readouterr().err
    (tmp_path / "ABLATION.json").write_text("{not json")
    with pytest.raises(SystemExit):
        RA.main(["--rows", "0", "--out", str(out)])
    assert "ABLATION.json: not a stored ablation table" in capsys.readouterr().err
    assert not out.exists()


def test_stored_rows_render_the_committed_table(tmp_path):
    """``--rows`` alone trains nothing and renders the Markdown from the stored JSON: the
    committed ABLATION.md is exactly that rendering of the committed ABLATION.json."""
    from lab.pretrained import recipe_ablation as RA

    stored = json.loads((RA.PRETRAINED_DIR / "ABLATION.json").read_text())
    assert [r["name"] for r in stored["rows"]] == [name for name, _, _ in RA.ROWS]
    (tmp_path / "ABLATION.json").write_text(json.dumps(stored))
    s = stored["settings"]
    assert RA.main(["--rows", "--steps", str(s["steps"]), "--seeds", str(s["seeds"]),
                    "--minutes", str(s["minutes"]), "--out", str(tmp_path / "ABLATION.md")]) == 0
    assert (tmp_path / "ABLATION.md").read_text() == (RA.PRETRAINED_DIR / "ABLATION.md").read_text()
    assert json.loads((tmp_path / "ABLATION.json").read_text()) == stored
