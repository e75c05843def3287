"""lab.ablation: configuration checks, one tiny real run, the on-disk cache, the CLI and the app."""

import json
import warnings

import numpy as np
import pytest
import torch

from lab import ablation as A
from lab.motion import Motion

torch.set_num_threads(1)

TINY = dict(steps=3, batch_size=4, seq_len=24, embed=(4, 8), hidden=(4, 8), latent=(2, 2), long_s=7.0, keep_s=1.0)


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
    for bad, msg in ((dict(alpha=1.0), "alpha"), (dict(alpha=-0.1), "alpha"), (dict(lambda_kl=0.0), "lambda_kl"),
                     (dict(kl="psi"), "kl must be one of"), (dict(cell="rnn"), "cell must be one of")):
        with pytest.raises(ValueError, match=msg):
            A.AblationConfig(**bad)


def test_grid_is_the_product():
    g = A.grid(alphas=(0.0, 0.9), lambdas=(1.0,), kls=("standard", "charbonnier"), cells=("gru",), base=tiny())
    assert len(g) == 4 and {(c.alpha, c.kl) for c in g} == {(0.0, "standard"), (0.0, "charbonnier"),
                                                              (0.9, "standard"), (0.9, "charbonnier")}
    assert all(c.steps == 3 for c in g)
    assert len(A.grid()) == 4 * 3 * 2 * 2


def test_run_cache_and_rollout(tmp_path, monkeypatch):
    cfg = tiny(alpha=0.5, kl="standard", cell="lstm")
    row = A.run_config(cfg, tmp_path, progress=False)
    assert row["cached"] is False and (row["alpha"], row["kl"], row["cell"]) == (0.5, "standard", "lstm")
    for k in ("e_rec", "e_trec", "pser", "pskld", "diversity", "apd_m", "foot_skating_mps", "freeze"):
        assert np.isfinite(row[k]), k
    assert row["e_rec"] > 0 and row["diversity"] > 0 and row["pskld"] >= 0  # stochastic model samples differ
    assert 0 <= row["active_units"] <= row["latent_dim"] == 4
    key = A.config_key(cfg)
    assert (tmp_path / f"{key}.json").exists() and (tmp_path / f"{key}.npz").exists()

    # the model that was trained really has the configuration's knobs
    model, tc = A._build(cfg)
    assert model.config.alpha == 0.5 and model.config.rnn == "lstm" and tc.kl_mode == "standard"

    # second call: from the cache, without training (train would raise)
    def boom(*a, **k):
        raise AssertionError("trained although cached")

    monkeypatch.setattr("lab.train.train", boom)
    again = A.run_config(cfg, tmp_path, progress=False)
    assert again["cached"] is True
    strip = lambda r: {k: v for k, v in r.items() if k not in ("cached", "_rollout", "_clips")}  # noqa: E731
    assert strip(again) == strip(row)

    # the rollout: one Motion per test clip, keep_s seconds, first frame = the real first frame
    ms = A.load_rollout(again, tmp_path)
    assert [m.name for m in ms] == ["run", "dance_b", "spinkick"]
    assert all(isinstance(m, Motion) and len(m) == 30 for m in ms)
    _, test = A._data(30.0)
    f0 = ms[0].to_features()[0]
    assert torch.allclose(f0.float(), test[0][1][0].float(), atol=1e-5)
    mem = A.load_rollout(row, tmp_path)  # in-memory copy of the uncached run gives the same frames
    assert [m.name for m in mem] == ["run", "dance_b", "spinkick"]  # ... and the same labels
    assert torch.allclose(mem[1].to_features(), ms[1].to_features())

    assert [r["key"] for r in A.cached_rows(tmp_path)] == [key]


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


def test_markdown_and_plot():
    rows = [{"alpha": a, "lambda_kl": lk, "kl": kl, "cell": "gru", "e_rec": 0.1 * (1 - a), "active_units": 3,
             "latent_dim": 24, "pser": -0.2, "pskld": 0.5, "diversity": 0.01, "apd_m": 0.1, "foot_skating_mps": 0.3,
             "freeze": 0.0} for a, lk, kl in ((0.0, 1.0, "charbonnier"), (0.9, 0.1, "standard"))]
    md = A.rows_to_markdown(rows)
    lines = md.splitlines()
    assert len(lines) == 4 and "| 0.9 | 0.1 | standard | gru | 0.010 | 3/24 |" in lines[3]
    import matplotlib

    matplotlib.use("Agg")
    axes = A.plot_rows(rows)
    assert axes.shape == (2, 4)
    assert axes[1, 0].get_xscale() == "log"
    # a panel varies one knob: the α row shows the runs at λ_KL = 1, the λ_KL row those at α = 0.9
    (alpha_pts,) = [c.get_offsets()[:, 0].tolist() for c in axes[0, 0].collections]
    (lam_pts,) = [c.get_offsets()[:, 0].tolist() for c in axes[1, 0].collections]
    assert alpha_pts == [0.0] and lam_pts == [0.1]
    assert "λ_KL = 1" in axes[0, 0].get_xlabel() and "α = 0.9" in axes[1, 0].get_xlabel()
    axes = A.plot_rows(rows, at=A.AblationConfig(alpha=0.5, lambda_kl=10.0))
    assert [len(axes[i, 0].collections) for i in (0, 1)] == [0, 0]  # neither run differs in one knob only
    img = A.figure_image(axes[0, 0].figure)
    assert img.data[:8] == b"\x89PNG\r\n\x1a\n"


def test_main_grid_and_list(tmp_path, capsys):
    argv = ["--grid", "--alphas", "0", "0.9", "--lambdas", "1", "--kl", "charbonnier", "--cells", "gru",
            "--steps", "2", "--long-s", "7", "--cache-dir", str(tmp_path), "--no-progress"]
    # the CLI keeps the default widths; cheap enough at 2 steps
    assert A.main(argv) == 0
    out = capsys.readouterr().out
    assert "2 configurations (2 trained, 0 from the cache)" in out
    assert A.main(argv) == 0
    assert "2 configurations (0 trained, 2 from the cache)" in capsys.readouterr().out
    assert A.main(["--list", "--cache-dir", str(tmp_path)]) == 0
    listing = capsys.readouterr().out
    assert listing.count("| charbonnier | gru |") == 2


def test_app_trains_the_widget_configuration(tmp_path, capsys):
    app = A.AblationApp(base=tiny(), cache_dir=tmp_path)
    app.alpha.value, app.lambda_kl.value, app.kl.value, app.cell.value = 0.3, 0.1, "standard", "gru"
    assert app.config() == tiny(alpha=0.3, lambda_kl=0.1, kl="standard")
    row = app.train()
    assert (row["alpha"], row["lambda_kl"], row["kl"]) == (0.3, 0.1, "standard") and len(app.rows) == 1
    # the log ends with how the run ended (outside a kernel the Output widgets print to stdout), the plot
    # is an image drawn without pyplot, and fresh rollouts are labelled by clip, as cached ones are
    out = capsys.readouterr().out
    assert out.index(f"{row['label']}: training ...") < out.index(f"{row['label']}: trained in ")
    assert "<IPython.core.display.Image object>" in out
    assert [m.name for m in A.load_rollout(row, tmp_path)] == row["_clips"] == ["run", "dance_b", "spinkick"]
    app.train()  # same configuration again: from the cache, the table does not grow
    assert len(app.rows) == 1 and f"{row['label']}: from the cache" in capsys.readouterr().out
    app.alpha.value = 0.0
    app.train()
    assert [r["alpha"] for r in app.rows] == [0.3, 0.0] and not app.button.disabled


def test_button_reports_a_failed_run(tmp_path, monkeypatch, capsys):
    from lab.train import TrainingDiverged

    def diverge(*a, **k):
        raise TrainingDiverged("non-finite loss at step 7")

    monkeypatch.setattr(A, "run_config", diverge)
    app = A.AblationApp(base=tiny(), cache_dir=tmp_path)
    app.button.click()  # what pressing Train does
    assert "training failed: TrainingDiverged: non-finite loss at step 7" in capsys.readouterr().out
    assert app.rows == [] and not app.button.disabled
