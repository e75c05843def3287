"""lab.experiments: model family, claims logic, a tiny end-to-end run, the stored results."""

import json

import numpy as np
import pytest

from lab import experiments as E


def test_build_model_family():
    cfg = E.ExperimentConfig.quick()
    expect = {  # name -> (class, alpha, rnn or None, kl_mode)
        "C-aRes-GRU": ("TwoStreamVRNN", 0.9, "gru", "charbonnier_sequence"),
        "C-aRes-LSTM": ("TwoStreamVRNN", 0.9, "lstm", "charbonnier_sequence"),
        "C-LSTM": ("TwoStreamVRNN", 0.0, "lstm", "charbonnier_sequence"),
        "C-aRes-GRU-stdKL": ("TwoStreamVRNN", 0.9, "gru", "standard"),
        "VQ-aRes": ("QuaterNetRNN", 0.9, None, "charbonnier_sequence"),
        "VQ": ("QuaterNetRNN", 0.0, None, "charbonnier_sequence"),
        "Q": ("QuaterNetRNN", 0.9, None, "charbonnier_sequence"),
        "S": ("STCN", 0.9, None, "standard"),
    }
    assert set(expect) == set(E.MODEL_NAMES)
    for name, (cls, alpha, rnn, kl) in expect.items():
        m, tc = E.build_model(name, cfg)
        assert type(m).__name__ == cls and m.config.alpha == alpha and tc.kl_mode == kl, name
        if rnn:
            assert m.config.rnn == rnn
    q, tq = E.build_model("Q", cfg)
    assert q.noise_dim == 0 and tq.lambda_vp == 0.0
    assert E.build_model("VQ", cfg)[0].noise_dim == cfg.q_noise
    with pytest.raises(ValueError, match="unknown model"):
        E.ExperimentConfig(models=("C-nope",))


def _fake(table2=None, gen=None):
    models = {}
    for n, er in (table2 or {}).items():
        models.setdefault(n, {})["table2"] = {"e_rec": er}
    for n, (pser, div) in (gen or {}).items():
        models.setdefault(n, {})["table3_4"] = {p: {"pser": pser, "diversity": div} for p in E.PREFIXES}
    return {"models": models}


def test_claims_logic():
    r = _fake({"C-aRes-LSTM": 0.01, "C-LSTM": 0.2, "VQ-aRes": 0.02, "VQ": 0.3},
              {"C-aRes-GRU": (-0.1, 0.2), "C-aRes-LSTM": (0.2, 0.3), "VQ-aRes": (-0.5, 0.1), "S": (0.6, 0.05)})
    c = {x["claim"].split(" (")[0]: x for x in E.check_claims(r)}
    assert c["α-residual lowers e_rec"]["reproduced"] is True
    assert c["C-models have PSER nearer 0 than VQ and S"]["reproduced"] is True  # |-0.1| < |-0.5|, |0.6|
    assert c["C-models are more diverse than VQ and S"]["reproduced"] is True
    r = _fake({"C-aRes-LSTM": 0.3, "C-LSTM": 0.2},
              {"C-aRes-GRU": (-0.9, 0.01), "C-aRes-LSTM": (-0.9, 0.01), "VQ-aRes": (-0.5, 0.1)})
    c = {x["claim"].split(" (")[0]: x for x in E.check_claims(r)}
    assert c["α-residual lowers e_rec"]["reproduced"] is False
    assert c["C-models have PSER nearer 0 than VQ and S"]["reproduced"] is False
    assert c["C-models are more diverse than VQ and S"]["reproduced"] is False
    assert E.check_claims({"models": {}})[0]["reproduced"] is None  # nothing to compare


def test_quick_run_end_to_end(tmp_path, capsys):
    """The CI configuration itself: ``python -m lab experiments --quick`` (all models, ~30 s)."""
    assert E.main(["--quick", "--out", str(tmp_path), "--no-progress"]) == 0
    assert "wrote" in capsys.readouterr().out
    cfg = E.ExperimentConfig.quick()
    j = json.loads((tmp_path / "experiments_quick.json").read_text())
    res = j
    assert j["command"] == f"python -m lab experiments --quick --out {tmp_path} --no-progress"
    md = (tmp_path / "experiments_quick.md").read_text()
    assert set(j["models"]) == set(cfg.models) and j["seeds"] == {"train": 0, "eval": 1}
    assert j["paper"]["table2"]["H"]["C-aRes-GRU-ACCAD"] == [0.031, 0.002, 0.043]  # the paper's numbers ride along
    for name, m in j["models"].items():
        t2 = m["table2"]
        assert np.isfinite([t2["e_rec"], t2["e_trec"]]).all() and t2["e_rec"] > 0
        assert (t2["neg_log_p"] is None) == (name == "Q")
        for p in E.PREFIXES:
            g = m["table3_4"][p]
            assert g["pser"] is not None and g["pskld"] >= 0 and g["pskld_reverse"] >= 0
            # Q is deterministic, the rest sample; "0" up to float rounding: on some CPUs a batched
            # matmul rounds each row of the batch differently (measured on AMD EPYC: 1.4e-9)
            assert (g["diversity"] < 1e-6) == (name == "Q"), (name, g["diversity"])
        assert m["long"]["rollouts"] == 3
    assert j["models"]["Q"]["table3_4"]["1-frame"]["apd_m"] < 1e-6
    for header in ("Table 2", "Table 3", "Table 4", "Beyond the paper", "claims"):
        assert header in md
    assert md == E.to_markdown(res)
    z = np.load(tmp_path / "rollouts_quick.npz", allow_pickle=False)
    assert z["C-aRes-GRU"].shape == (3, 60, 135) and list(z["clips"]) == ["run", "dance_b", "spinkick"]
    T = j["data"]["test_frames"]["dance_b"]
    assert z["gen__S"].shape == (3, T - 1, 135) and z["real"].shape == (T, 135)

    # the loaders the notebooks use
    assert E.load_results(tmp_path / "experiments_quick.json")["models"].keys() == j["models"].keys()
    ro = E.load_rollouts(tmp_path / "rollouts_quick.npz")
    assert set(ro["long"]) == set(ro["samples"]) == set(cfg.models) and ro["sample_clip"] == "dance_b"
    first = ro["long"]["Q"][1]
    assert len(first) == 60 and np.allclose(first.to_features()[0].numpy(), z["real"][0], atol=1e-5)
    qd = np.abs(ro["samples"]["Q"][0] - ro["samples"]["Q"][1]).max()
    assert qd < 1e-4, qd  # deterministic Q: 3 identical samples (up to each row's float rounding, see above)
    secs = E.markdown_sections(res)
    assert set(secs) == {"header", "Table 2", "Table 3", "Table 4", "Beyond the paper", "claims"}
    assert secs["Table 2"].startswith("## Table 2") and "C-αRes-GRU" in secs["Table 2"]


def test_loaders_reject_bad_files(tmp_path):
    with pytest.raises(FileNotFoundError, match="python -m lab experiments"):
        E.load_results(tmp_path / "nope.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{}")
    with pytest.raises(ValueError, match="bad.json: not an experiments file"):
        E.load_results(bad)
    np.savez(tmp_path / "r.npz", fps=np.float32(30))
    with pytest.raises(ValueError, match="r.npz: not a rollouts file"):
        E.load_rollouts(tmp_path / "r.npz")


def test_stored_results_are_consistent():
    """The committed results: Markdown regenerated from the JSON, every model present."""
    path = E.RESULTS_DIR / "experiments.json"
    if not path.exists():
        pytest.skip("results/experiments.json not produced yet (python -m lab experiments)")
    j = json.loads(path.read_text())
    assert set(j["models"]) == set(E.MODEL_NAMES)
    assert (E.RESULTS_DIR / "experiments.md").read_text() == E.to_markdown(j)
    assert j["config"]["long_s"] == 600.0 and j["command"].startswith("python -m lab experiments")
    assert (E.RESULTS_DIR / "rollouts.npz").exists()


def test_mean_spectrum_finds_the_frequency():
    fps, T = 30.0, 90
    t = np.arange(T) / fps
    x = np.stack([np.sin(2 * np.pi * 2.0 * t), np.cos(2 * np.pi * 2.0 * t), np.zeros(T)], 1)  # 2 Hz; a zero feature
    f, p = E.mean_spectrum(x, fps)
    assert f[0] == 0 and f[1] == pytest.approx(fps / T) and np.all(f >= 0)
    assert f[np.argmax(p)] == pytest.approx(2.0)
    assert p[np.argmax(p)] == pytest.approx(0.5, abs=1e-6)  # half the power at +2 Hz, half at -2 Hz


def test_comparison_plot_has_ours_and_the_papers_bars():
    import matplotlib

    matplotlib.use("Agg")
    models = {n: {"table2": {"e_rec": 0.1}, "table3_4": {p: {"pser": -0.2, "diversity": 0.01} for p in E.PREFIXES}}
              for n in ("C-aRes-GRU", "C-aRes-GRU-stdKL", "Q")}
    ax = E.plot_comparison({"models": models}, "e_rec")
    # 3 of ours + the paper's C-aRes-GRU-ACCAD and Q-ACCAD (stdKL has no paper row)
    assert len(ax.patches) == 5
    ax = E.plot_comparison({"models": models}, "pser")
    assert len(ax.patches) == 3 * 3 + 3  # 3 prefixes; of the three, only C-aRes-GRU has a Table-3 row in the paper
    with pytest.raises(ValueError, match="metric"):
        E.plot_comparison({"models": models}, "e_trec")


def test_collapse_claim_uses_active_units():
    def r(au_psi, au_std):
        return {"models": {"C-aRes-GRU": {"table2": {"active_units": au_psi, "latent_dim": 24, "kl": 0.01}},
                           "C-aRes-GRU-stdKL": {"table2": {"active_units": au_std, "latent_dim": 24, "kl": 0.001}}}}

    claim = lambda res: [c for c in E.check_claims(res) if c["claim"].startswith("Charbonnier")][0]  # noqa: E731
    assert claim(r(10, 2))["reproduced"] is True
    c = claim(r(0, 0))
    assert c["reproduced"] is False and "both posteriors collapsed" in c["evidence"]
    assert claim(r(1, 3))["reproduced"] is False
