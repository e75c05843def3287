"""lab.runs.ablation: configuration checks, one tiny real run, the on-disk cache, the CLI and the app."""

import json
import warnings
from dataclasses import asdict

import numpy as np
import pytest
import torch

from lab.apps.ablation_app import AblationApp
from lab.motion import Motion
from lab.runs import ablation as A
from lab.runs import experiments as E
from lab.viz import figure_image

torch.set_num_threads(1)

TINY = dict(steps=3, batch_size=4, seq_len=24, embed=(4, 8), hidden=(4, 8), latent=(2, 2), long_s=7.0, keep_s=1.0,
            long_clips=2)


def tiny(**kw) -> A.AblationConfig:
    return A.AblationConfig(**{**TINY, **kw})


def test_cache_key_covers_every_source_file_of_the_package(tmp_path, monkeypatch):
    """An edit anywhere in lab/ -- an evaluator, a data table, a subpackage -- gives new keys."""
    (tmp_path / "metrics.py").write_text("A = 1\n")
    (tmp_path / "models").mkdir()
    (tmp_path / "models" / "vrnn.py").write_text("B = 1\n")
    (tmp_path / "calibration.json").write_text("{}")
    monkeypatch.setattr(A, "LAB_DIR", tmp_path)
    keys = []
    for edit in (None, "metrics.py", "models/vrnn.py", "calibration.json"):
        if edit:
            (tmp_path / edit).write_text((tmp_path / edit).read_text() + " ")
        A._code_fingerprint.cache_clear()
        keys.append(A.config_key(A.AblationConfig()))
    A._code_fingerprint.cache_clear()
    assert len(set(keys)) == len(keys)


def test_config_validation_and_rounding():
    assert A.AblationConfig(alpha=0.9000000001).alpha == 0.9
    assert A.AblationConfig(lambda_kl=0.031622776).lambda_kl == 0.0316
    assert A.config_key(A.AblationConfig(alpha=0.9000000001)) == A.config_key(A.AblationConfig())
    assert A.config_key(A.AblationConfig(alpha=0.5)) != A.config_key(A.AblationConfig())
    assert A.config_key(A.AblationConfig(kl="standard")) != A.config_key(A.AblationConfig())
    assert A.config_key(A.AblationConfig(seed=1)) != A.config_key(A.AblationConfig())  # a run is one seed ...
    one, two = (asdict(A.AblationConfig(seed=s)) for s in (0, 1))
    assert A._configuration(one) == A._configuration(two)  # ... of one configuration
    for bad, msg in ((dict(seed=-1), "seed"), (dict(seed=1.5), "seed"), (dict(alpha=1.0), "alpha"),
                     (dict(alpha=-0.1), "alpha"), (dict(lambda_kl=0.0), "lambda_kl"),
                     (dict(kl="psi"), "kl must be one of"), (dict(cell="rnn"), "cell must be one of")):
        with pytest.raises(ValueError, match=msg):
            A.AblationConfig(**bad)


def test_sweep_varies_one_knob_at_a_time():
    paper = A.AblationConfig()
    cfgs = A.sweep()
    assert len(cfgs) == len(set(cfgs)) == 14 and paper in cfgs
    knobs = ("alpha", "lambda_kl", "kl", "cell")
    for c in cfgs:  # each differs from the paper's in one knob, or in one knob and the KL term
        changed = [k for k in knobs if getattr(c, k) != getattr(paper, k)]
        assert len(changed) <= 1 or (len(changed) == 2 and "kl" in changed and c.kl == "standard"), c


def test_stored_files_are_refused_clearly(tmp_path):
    with pytest.raises(FileNotFoundError, match="--sweep --save"):
        A.load_stored(tmp_path / "nope.json")
    (tmp_path / "bad.json").write_text('{"rows": [{"alpha": 1}]}')
    with pytest.raises(ValueError, match="bad.json: not a stored ablation file"):
        A.load_stored(tmp_path / "bad.json")
    (tmp_path / "worse.json").write_text("{")
    with pytest.raises(ValueError, match="worse.json: not valid JSON"):
        A.load_stored(tmp_path / "worse.json")


def test_stored_sweep_is_consistent():
    """The committed one-knob sweep notebook 08 plots: every configuration of ``sweep()`` from
    two seeds or more, its table regenerated from its rows."""
    path = E.RESULTS_DIR / "ablations.json"
    if not path.exists():
        pytest.skip("results/ablations.json not produced yet (python -m lab ablations --sweep --save ...)")
    rows = A.load_stored(path)
    groups = A.configurations(rows)
    assert {g["label"] for g in groups} == {c.label for c in A.sweep()}
    assert all(len(g["seeds"]) >= 2 for g in groups)
    doc = json.loads(path.read_text())
    assert path.with_suffix(".md").read_text() == A.stored_markdown(doc)


def test_grid_is_the_product():
    g = A.grid(alphas=(0.0, 0.9), lambdas=(1.0,), kls=("standard", "charbonnier"), cells=("gru",), base=tiny())
    assert len(g) == 4 and {(c.alpha, c.kl) for c in g} == {(0.0, "standard"), (0.0, "charbonnier"),
                                                              (0.9, "standard"), (0.9, "charbonnier")}
    assert all(c.steps == 3 for c in g)
    assert len(A.grid()) == 4 * 3 * 2 * 2


@pytest.mark.full
def test_run_cache_and_rollout(tmp_path, monkeypatch):
    cfg = tiny(alpha=0.5, kl="standard", cell="lstm")
    row = A.run_config(cfg, tmp_path, progress=False)
    assert row["cached"] is False
    assert (row["alpha"], row["kl"], row["cell"], row["seed"]) == (0.5, "standard", "lstm", 0)
    for k in A.ROW_FIGURES:
        assert row[k] is not None and np.isfinite(row[k]), k
    assert row["e_rec"] > 0 and row["diversity"] > 0 and row["pskld"] >= 0  # stochastic model samples differ
    assert 0 <= row["active_units"] <= row["latent_dim"] == 4 and row["active_fraction"] == row["active_units"] / 4
    assert 0 <= row["plausible"] <= 1 and len(row["failed_long"]) == len(row["long_clips"]) == cfg.long_clips
    assert {"ground_contact", "skating", "nearest_pose"} <= set(row["long_measures"])
    key = A.config_key(cfg)
    assert (tmp_path / f"{key}.json").exists() and (tmp_path / f"{key}.npz").exists()

    # the model that was trained really has the configuration's knobs
    model, tc = A._build(cfg)
    assert model.config.alpha == 0.5 and model.config.rnn == "lstm" and tc.kl_mode == "standard"
    _, tc = A._build(tiny(kl="charbonnier_element"))
    assert (tc.kl_mode, tc.reduction) == ("charbonnier_mean", "mean")

    # the figures are lab.runs.experiments' on its test clips: the same evaluator, the same numbers
    e = A.ablation_test_config(cfg)
    test = E.prepared_data(e)["test"]
    assert len(test.clips) == 15 and len(set(test.categories)) == 8
    assert all(s in (16, 90, 103, 120, 133, 139) for s in test.subjects)
    assert row["long_clips"] == [test.clips[i] for i in test.long]

    # second call: from the cache, without training (train would raise)
    def boom(*a, **k):
        raise AssertionError("trained although cached")

    monkeypatch.setattr(A, "train", boom)
    again = A.run_config(cfg, tmp_path, progress=False)
    assert again["cached"] is True
    strip = lambda r: {k: v for k, v in r.items() if k not in ("cached", "_rollout")}  # noqa: E731
    assert strip(again) == strip(row)

    # the rollout: one Motion per long-rollout clip, keep_s seconds in the world, frame 0 the real one
    ms = A.load_rollout(again, tmp_path)
    assert [m.name for m in ms] == row["long_clips"]
    assert all(isinstance(m, Motion) and len(m) == 30 for m in ms)
    real = test.seeds[test.long[0]]
    assert torch.allclose(ms[0].trans[0].float(), real.trans[0].float(), atol=1e-4)
    mem = A.load_rollout(row, tmp_path)  # in-memory copy of the uncached run gives the same frames and labels
    assert [m.name for m in mem] == row["long_clips"]
    assert torch.allclose(mem[1].to_features(), ms[1].to_features())

    assert [r["key"] for r in A.cached_rows(tmp_path)] == [key]


@pytest.mark.full
def test_seeds_differ_and_group_into_one_configuration(tmp_path):
    with pytest.raises(ValueError, match="at least two distinct seeds"):
        A.run_seeds(tiny(), (3,), tmp_path)
    with pytest.raises(ValueError, match="at least two distinct seeds"):
        A.run_seeds(tiny(), (1, 1), tmp_path)
    said = []
    rows = A.run_seeds(tiny(), (0, 1), tmp_path, progress=False, log=said.append)
    assert [r["seed"] for r in rows] == [0, 1] and rows[0]["key"] != rows[1]["key"]
    assert rows[0]["configuration"] == rows[1]["configuration"]
    assert rows[0]["e_rec"] != rows[1]["e_rec"]  # another seed is another network
    assert said[1].endswith("seed 0: trained in 0 s") or "seed 0: trained in" in said[1]
    again = []
    A.run_seeds(tiny(), (1, 0), tmp_path, progress=False, log=again.append)
    assert again == [f"{tiny().label}, seed {s}: from the cache" for s in (1, 0)]
    (g,) = A.configurations(rows + rows[:1])  # a repeated row counts once
    assert g["seeds"] == [0, 1] and len(g["rows"]) == 2
    e = g["e_rec"]
    assert e["min"] == min(r["e_rec"] for r in rows) < e["mean"] < e["max"] == max(r["e_rec"] for r in rows)
    other = A.run_seeds(tiny(alpha=0.0), (0, 1), tmp_path, progress=False, log=lambda s: None)
    assert [x["label"] for x in A.configurations(rows + other)] == [tiny().label, tiny(alpha=0.0).label]


def test_corrupt_cache_entry_is_recomputed(tmp_path):
    cfg = tiny()
    key = A.config_key(cfg)
    (tmp_path / f"{key}.json").write_text("{not json")
    with pytest.warns(UserWarning, match=f"{key}.json"):
        assert A.load_cached(cfg, tmp_path) is None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        row = A.run_config(cfg, tmp_path, progress=False)
    assert row["cached"] is False
    assert json.loads((tmp_path / f"{key}.json").read_text())["key"] == key
    (tmp_path / f"{key}.npz").unlink()  # a row without its rollout is not a usable entry
    with pytest.warns(UserWarning, match="rollout file"):
        assert A.load_cached(cfg, tmp_path) is None


def _fake_rows():
    """Two configurations, two seeds each, with made-up figures."""
    rows = []
    for a, lk, kl in ((0.0, 1.0, "charbonnier"), (0.9, 0.1, "standard")):
        for seed, bump in ((0, 0.0), (1, 0.002)):
            cfg = A.AblationConfig(alpha=a, lambda_kl=lk, kl=kl, seed=seed)
            rows.append({"key": A.config_key(cfg), "label": cfg.label, "alpha": a, "lambda_kl": lk, "kl": kl,
                         "cell": "gru", "seed": seed, "configuration": A._configuration(asdict(cfg)),
                         **{k: 0.1 * (1 - a) + bump for k in A.ROW_FIGURES}})
    return rows


def test_markdown_and_plot():
    rows = _fake_rows()
    md = A.rows_to_markdown(rows)
    lines = md.splitlines()
    assert len(lines) == 4  # one line per configuration, not per seed
    assert lines[3].startswith("| 0.9 | 0.1 | standard | gru | 0,1 | 0.011 (0.010–0.012) |"), lines[3]
    import matplotlib

    matplotlib.use("Agg")
    axes = A.plot_rows(rows)
    assert axes.shape == (2, 4)
    assert axes[1, 0].get_xscale() == "log"
    # a panel varies one knob: the α row shows the runs at λ_KL = 1, the λ_KL row those at α = 0.9;
    # each configuration is its mean with a bar over the seeds, and one dot per seed
    from matplotlib.collections import PathCollection

    def points(ax):  # the seeds' dots
        dots = [c.get_offsets() for c in ax.collections if isinstance(c, PathCollection)]
        return sorted(tuple(float(v) for v in p) for p in np.round(np.concatenate(dots), 4)) if dots else []

    # each seed's dot sits just right of its bar (α + 0.02, λ_KL x 1.35), where the caps cannot hide it
    assert points(axes[0, 0]) == [(0.02, 0.1), (0.02, 0.102)]
    (bar,) = axes[0, 0].containers  # the mean, with a bar from the lowest to the highest seed
    line = bar.lines[0]
    assert line.get_xdata().tolist() == [0.0] and np.allclose(line.get_ydata(), [0.101])
    (span,) = bar.lines[2]
    assert np.allclose(span.get_segments()[0][:, 1], [0.1, 0.102])
    assert [x for x, _ in points(axes[1, 0])] == [0.135, 0.135]
    assert "λ_KL = 1" in axes[0, 0].get_xlabel() and "α = 0.9" in axes[1, 0].get_xlabel()
    axes = A.plot_rows(rows, at=A.AblationConfig(alpha=0.5, lambda_kl=10.0))
    assert [points(axes[i, 0]) for i in (0, 1)] == [[], []]  # neither configuration differs in one knob only
    img = figure_image(axes[0, 0].figure)
    assert img.data[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.full
def test_main_grid_and_list(tmp_path, capsys):
    argv = ["--grid", "--alphas", "0", "0.9", "--lambdas", "1", "--kl", "charbonnier", "--cells", "gru",
            "--steps", "2", "--long-s", "3", "--cache-dir", str(tmp_path), "--no-progress"]
    # the CLI keeps the default widths; cheap enough at 2 steps
    assert A.main(argv + ["--save", str(tmp_path / "out" / "abl.json")]) == 0
    out = capsys.readouterr().out
    assert "2 configurations x 2 seeds (4 runs trained, 0 from the cache)" in out
    stored = A.load_stored(tmp_path / "out" / "abl.json")  # what notebook 08 reads from results/
    assert [(r["alpha"], r["seed"]) for r in stored] == [(0.0, 0), (0.0, 1), (0.9, 0), (0.9, 1)]
    assert not any(k.startswith("_") or k == "cached" for r in stored for k in r)
    md = (tmp_path / "out" / "abl.md").read_text()
    assert "Command: `python -m lab ablations --grid" in md and A.rows_to_markdown(stored) in md
    assert A.main(argv) == 0
    assert "2 configurations x 2 seeds (0 runs trained, 4 from the cache)" in capsys.readouterr().out
    assert A.main(["--list", "--cache-dir", str(tmp_path)]) == 0
    listing = capsys.readouterr().out
    assert listing.count("| charbonnier | gru | 0,1 |") == 2
    with pytest.raises(SystemExit):
        A.main(["--seeds", "4", "--cache-dir", str(tmp_path)])
    assert "--seeds: need at least two distinct seeds, got 4" in capsys.readouterr().err


@pytest.mark.full
def test_app_trains_the_widget_configuration(tmp_path, capsys):
    app = AblationApp(base=tiny(), cache_dir=tmp_path)
    app.alpha.value, app.lambda_kl.value, app.kl.value, app.cell.value = 0.3, 0.1, "standard", "gru"
    assert app.config() == tiny(alpha=0.3, lambda_kl=0.1, kl="standard") and app.seed_list() == (0, 1)
    app.seeds.value = (4, 4)  # the seed control keeps a range of two or more
    assert app.seeds.value == (4, 5)
    app.seeds.value = (9, 9)
    assert app.seeds.value == (8, 9)
    app.seeds.value = (0, 1)
    rows = app.train()
    expected = [(0.3, 0.1, "standard", s) for s in (0, 1)]
    assert [(r["alpha"], r["lambda_kl"], r["kl"], r["seed"]) for r in rows] == expected
    assert len(app.rows) == 2
    # the log ends with how each run ended (outside a kernel the Output widgets print to stdout), the plot
    # is an image drawn without pyplot, and fresh rollouts are labelled by clip, as cached ones are
    out = capsys.readouterr().out
    label = rows[0]["label"]
    assert out.index(f"{label}, seed 0: training ...") < out.index(f"{label}, seed 0: trained in ")
    assert out.index(f"{label}, seed 1: training ...") < out.index(f"{label}, seed 1: trained in ")
    assert "seed 0's rollouts" in out and "<IPython.core.display.Image object>" in out
    assert [m.name for m in A.load_rollout(rows[0], tmp_path)] == rows[0]["long_clips"]
    app.train()  # same configuration again: from the cache, the table does not grow
    assert len(app.rows) == 2 and f"{label}, seed 1: from the cache" in capsys.readouterr().out
    app.seeds.value = (0, 2)  # one more seed: two from the cache, one trained
    assert len(app.train()) == 3 and len(app.rows) == 3
    app.alpha.value = 0.0
    app.train()
    assert [r["alpha"] for r in app.rows] == [0.3] * 3 + [0.0] * 3 and not app.button.disabled
    assert len(A.configurations(app.rows)) == 2


def test_button_reports_a_failed_run(tmp_path, monkeypatch, capsys):
    from lab.train import TrainingDiverged

    def diverge(*a, **k):
        raise TrainingDiverged("non-finite loss at step 7")

    monkeypatch.setattr(A, "run_config", diverge)
    app = AblationApp(base=tiny(), cache_dir=tmp_path)
    app.button.click()  # what pressing Train does
    assert "training failed: TrainingDiverged: non-finite loss at step 7" in capsys.readouterr().out
    assert app.rows == [] and not app.button.disabled
