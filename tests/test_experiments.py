"""lab.runs.experiments: model family, claims logic, a tiny end-to-end run, the stored results."""

import json
import subprocess
import sys
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest

from lab import intervals
from lab.data import corpus_manifest, load_corpus
from lab.runs import experiments as E

ROOT = Path(__file__).resolve().parents[1]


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
    assert E.build_model("VQ", cfg)[0].noise_dim == cfg.q_model.noise
    with pytest.raises(ValueError, match=r"models: unknown \['C-nope'\]"):
        E.ExperimentConfig(models=("C-nope",))


def _rows(**figures):
    """A results dict whose rows have the given (seeds, clips) matrices: name=(figure, matrix)."""
    models = {}
    for name, (figure, m) in figures.items():
        models.setdefault(name.replace("_", "-"), {"values": {}})["values"][figure] = m
    return {"models": models}


def _claim(results, key):
    return next(c for c in E.check_claims(results) if c["key"] == key)


def test_claims_are_judged_from_intervals():
    rng = np.random.default_rng(0)
    low = (rng.normal(0.02, 0.002, (3, 40))).tolist()
    high = (rng.normal(0.2, 0.002, (3, 40))).tolist()
    same = (rng.normal(0.02, 0.002, (3, 40))).tolist()
    r = {"models": {"C-aRes-LSTM": {"values": {"e_rec": low}}, "C-LSTM": {"values": {"e_rec": high}},
                    "VQ-aRes": {"values": {"e_rec": low}}, "VQ": {"values": {"e_rec": high}}}}
    c = _claim(r, "alpha_residual")
    assert c["verdict"] == "reproduced" and all(p["diff"]["hi"] < 0 for p in c["pairs"])
    r["models"]["C-LSTM"]["values"]["e_rec"] = low  # reversed: the residual row is worse
    r["models"]["C-aRes-LSTM"]["values"]["e_rec"] = high
    r["models"]["VQ-aRes"]["values"]["e_rec"] = high
    r["models"]["VQ"]["values"]["e_rec"] = low
    assert _claim(r, "alpha_residual")["verdict"] == "contradicted"
    r["models"]["VQ-aRes"]["values"]["e_rec"] = same  # VQ pair indistinguishable, C pair contradicted
    assert _claim(r, "alpha_residual")["verdict"] == "mixed"
    r["models"]["C-aRes-LSTM"]["values"]["e_rec"] = same
    r["models"]["C-LSTM"]["values"]["e_rec"] = low
    assert _claim(r, "alpha_residual")["verdict"] == "undecided"
    del r["models"]["VQ"]
    assert _claim(r, "alpha_residual")["verdict"] == "not tested"
    r["models"]["VQ"] = {"values": {"e_rec": [[float("nan")] * 40] * 3}}  # a diverged row is not a number
    assert _claim(r, "alpha_residual")["verdict"] == "not tested"
    assert all(c["verdict"] == "not tested" for c in E.check_claims({"models": {}}))


def test_claims_against_a_study_row_swap_only_that_row():
    C = 10
    div = lambda v: {"values": {"diversity": [[v] * C] * 3}}  # noqa: E731
    family = {"models": {"C-aRes-GRU": div(0.004), "C-aRes-LSTM": div(0.005), "VQ-aRes": div(0.01), "S": div(0.0)}}
    study = {"models": {"psi-seq-0.01": div(0.001)}}
    assert _claim(family, "diversity")["verdict"] == "mixed"  # beats S, not the family's VQ-αRes
    (c,) = E.claims_against_study(family, study, "psi-seq-0.01", keys=("diversity",))
    assert [(p["a"], p["b"]) for p in c["pairs"]] == [("C-aRes-GRU", "VQ-aRes"), ("C-aRes-LSTM", "VQ-aRes")]
    assert c["verdict"] == "reproduced" and c["claim"].count("λ_KL = 0.01") == 1 and " and S" not in c["claim"]
    assert family["models"]["VQ-aRes"] == div(0.01)  # the family's results are left alone


def test_higher_claims_and_seed_level_figures():
    psi = [[0.9], [0.8], [0.85]]  # active fraction: one figure per seed
    std = [[0.1], [0.2], [0.15]]
    r = {"models": {"C-aRes-GRU": {"values": {"active_fraction": psi}},
                    "C-aRes-GRU-stdKL": {"values": {"active_fraction": std}}}}
    assert _claim(r, "active_units")["verdict"] == "reproduced"
    r["models"]["C-aRes-GRU"]["values"]["active_fraction"] = std
    r["models"]["C-aRes-GRU-stdKL"]["values"]["active_fraction"] = psi
    assert _claim(r, "active_units")["verdict"] == "contradicted"


@pytest.mark.full
def test_quick_run_end_to_end(tmp_path, capsys):
    """The CI configuration itself: ``python -m lab experiments --quick`` (every row, 2 seeds, about 90 s)."""
    assert E.main(["--quick", "--out", str(tmp_path), "--no-progress"]) == 0
    assert "wrote" in capsys.readouterr().out
    cfg = E.ExperimentConfig.quick()
    j = json.loads((tmp_path / "experiments_quick.json").read_text())
    assert j["command"] == f"python -m lab experiments --quick --out {tmp_path} --no-progress"
    md = (tmp_path / "experiments_quick.md").read_text()
    assert list(j["models"]) == list(cfg.models) + list(E.BASELINE_NAMES)
    assert j["paper"]["table2"]["H"]["C-aRes-GRU-ACCAD"] == [0.031, 0.002, 0.043]  # the paper's numbers ride along
    test = j["data"]["test"]
    C, K = len(test["clips"]), len(test["long_clips"])
    assert C == 8 and len(set(test["categories"])) == 8 and K == 3  # one clip per activity
    man = {c["clip"]: c for c in corpus_manifest()["clips"]}
    assert all(man[c]["split"] == "test" for c in test["clips"])  # held-out subjects only
    for name, m in j["models"].items():
        v, s = m["values"], m["summary"]
        seeds = 1 if m["kind"] == "trivial" else len(cfg.seeds)
        pser = tuple(f"pser@{p}" for p in E.PREFIXES)
        for key in ("e_rec", "e_trec", "neg_log_p", "abs_pser", "pskld", "diversity") + pser:
            assert np.asarray(v[key]).shape == (seeds, C), (name, key)
            e = s[key]
            assert e["lo"] <= e["mean"] <= e["hi"] and e["seeds"] == seeds and e["clips"] == C, (name, key)
        assert np.asarray(v["plausible"]).shape == (seeds, K)
        assert set(np.unique(v["plausible"])) <= {0.0, 1.0}
        stochastic = name not in ("Q", *E.BASELINE_NAMES)
        assert ("active_fraction" in v) == stochastic
        # the deterministic rows repeat themselves ("0" up to float rounding: on some CPUs a batched
        # matmul rounds each row of the batch differently, measured on AMD EPYC: 1.4e-9)
        assert (s["diversity"]["mean"] < 1e-6) == (not stochastic), (name, s["diversity"])
        if not stochastic:  # a point-mass latent: -log P is the reconstruction term alone
            assert np.asarray(v["kl"]).max() == 0
    zv, cv, lin = (np.asarray(j["models"][n]["values"]["e_rec"]) for n in E.BASELINE_NAMES)
    assert cv.mean() < zv.mean()  # real motion at 30 fps: the velocity carries over
    assert [c["key"] for c in j["claims"]] == [c[0] for c in E.CLAIMS]
    assert all(c["verdict"] in (*intervals.VERDICTS, "mixed", "not tested") for c in j["claims"])
    for header in ("Table 2", "Table 3", "Table 4", "Beyond the paper", "claims"):
        assert header in md
    assert md == E.to_markdown(j)
    z = np.load(tmp_path / "rollouts_quick.npz", allow_pickle=False)
    keep = int(cfg.keep_s * cfg.fps)
    assert z["C-aRes-GRU"].shape == (cfg.keep_clips, keep, 135) and list(z["clips"]) == test["long_clips"]
    assert z["gen__S"].shape == (cfg.n_samples, test["frames"] - 1, 135) and z["real"].shape == (test["frames"], 135)

    # the loaders the notebooks use
    assert E.load_results(tmp_path / "experiments_quick.json")["models"].keys() == j["models"].keys()
    ro = E.load_rollouts(tmp_path / "rollouts_quick.npz")
    assert set(ro["long"]) == set(ro["samples"]) == set(j["models"]) and ro["sample_clip"] == test["sample_clip"]
    first = ro["long"]["zero-velocity"][0]  # in the world, on the floor: frame 0 is the real clip's
    real0 = load_corpus("test")
    real0 = next(m for m in real0 if m.name == test["long_clips"][0])
    assert len(first) == keep and np.allclose(first.trans[0].numpy(), real0.trans[0].numpy(), atol=1e-4)
    assert np.abs(ro["samples"]["Q"][0] - ro["samples"]["Q"][1]).max() < 1e-4  # deterministic Q
    secs = E.markdown_sections(j)
    assert set(secs) == {"header", "Table 2", "Table 3", "Table 4", "Beyond the paper", "claims"}
    assert secs["Table 2"].startswith("## Table 2") and "C-αRes-GRU" in secs["Table 2"]

    # the KL regime study: every regime from every seed, Ψ's gradient factor where each applies Ψ
    k = json.loads((tmp_path / "kl_study_quick.json").read_text())
    assert list(k["models"]) == list(E.KL_REGIMES) and k["model"] == "C-aRes-GRU"
    for r, row in k["models"].items():
        assert [t["kl_mode"] for t in row["train"]] == [E.KL_REGIMES[r][0]] * len(cfg.seeds)
        assert [t["lambda_kl"] for t in row["train"]] == [E.KL_REGIMES[r][1]] * len(cfg.seeds)
        g = np.asarray(row["values"]["psi_grad_sequence"])
        assert g.shape == (len(cfg.seeds), C) and ((0 <= g) & (g < 1)).all()
        assert "plausible" not in row["values"]  # no long rollouts in the study
    assert [c["key"] for c in k["claims"]] == [c[0] for c in E.KL_CLAIMS]
    assert (tmp_path / "kl_study_quick.md").read_text() == E.study_markdown(k)
    assert "study" not in k and E.load_kl_study(tmp_path / "kl_study_quick.json") == k

    # the VQ study: VQ-αRes in the paper's regime and three weaker KL terms, each claim against the first
    v = E.load_study("vq", tmp_path / "vq_study_quick.json")
    assert v["study"] == "vq" and v["model"] == "VQ-aRes" and list(v["models"]) == list(E.VQ_REGIMES)
    assert list(v["models"])[0] == "psi-seq-1"
    for r, row in v["models"].items():
        assert row["class"] == "QuaterNetRNN"
        assert [t["lambda_kl"] for t in row["train"]] == [E.REGIMES[r][1]] * len(cfg.seeds)
        assert np.asarray(row["values"]["active_fraction"]).shape == (len(cfg.seeds), 1)
    assert [c["key"] for c in v["claims"]] == [c[0] for c in E.VQ_CLAIMS]
    assert all(p["b"] == "psi-seq-1" for c in v["claims"] for p in c["pairs"])
    md = (tmp_path / "vq_study_quick.md").read_text()
    assert md == E.study_markdown(v) and md.startswith("# The VQ collapse study (quick)")


@pytest.mark.full
def test_one_process_and_two_workers_agree(tmp_path):
    """A row's figures do not depend on where it ran or what ran before it (seeded weights)."""
    args = ["--quick", "--part", "family", "--models", "C-aRes-GRU", "--seeds", "3", "--long-s", "2", "--no-progress"]
    assert E.main(args + ["--out", str(tmp_path / "a"), "--workers", "1"]) == 0
    assert E.main(args + ["--out", str(tmp_path / "b"), "--workers", "2"]) == 0
    a, b = (json.loads((tmp_path / d / "experiments_quick.json").read_text()) for d in ("a", "b"))
    assert a["models"]["C-aRes-GRU"]["values"] == b["models"]["C-aRes-GRU"]["values"]


def test_every_model_is_built_from_its_spec():
    """A variant is one entry of ``MODELS``: its builder, cell, α, KL term, L_vp and paper row come
    from it (none from parsing its display name)."""
    cfg = E.ExperimentConfig.quick()
    classes = {"C": "TwoStreamVRNN", "Q": "QuaterNetRNN", "S": "STCN"}
    for name, spec in E.MODELS.items():
        model, tc = E.build_model(name, cfg, seed=3)
        assert type(model).__name__ == classes[spec.family], name
        assert (tc.kl_mode, tc.lambda_kl, tc.seed) == (spec.kl_mode, spec.lambda_kl, 3), name
        assert tc.lambda_vp == (cfg.train.lambda_vp if spec.vpose else 0.0), name
        if spec.family in ("C", "Q"):
            assert model.config.alpha == spec.alpha, name
        if spec.family == "C":
            assert model.config.rnn == spec.rnn, name
        if spec.family == "Q":
            assert model.config.stochastic == spec.stochastic, name
        assert spec.paper_row is None or spec.paper_row in E.PAPER["table2"]["H"], name
    assert E.MODEL_NAMES == {n: m.description for n, m in E.MODELS.items()}
    with pytest.raises(ValueError, match="unknown model 'C-RNN'"):
        E.build_model("C-RNN", cfg)


def test_bad_configurations_are_refused(capsys):
    assert E.main(["--quick", "--seeds", "1", "1", "--out", "/tmp"]) == 2
    assert "seeds must be distinct" in capsys.readouterr().err
    with pytest.raises(ValueError, match="unknown"):
        E.ExperimentConfig(baselines=("copy",))


def test_loaders_reject_bad_files(tmp_path):
    with pytest.raises(FileNotFoundError, match="python -m lab experiments"):
        E.load_results(tmp_path / "nope.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{}")
    with pytest.raises(ValueError, match="bad.json: not an experiments file"):
        E.load_results(bad)
    with pytest.raises(ValueError, match="bad.json: not a KL regime study file"):
        E.load_kl_study(bad)
    with pytest.raises(FileNotFoundError, match="--part kl"):
        E.load_kl_study(tmp_path / "nope.json")
    np.savez(tmp_path / "r.npz", fps=np.float32(30))
    with pytest.raises(ValueError, match="r.npz: not a rollouts file"):
        E.load_rollouts(tmp_path / "r.npz")


def test_stored_results_are_consistent():
    """The committed results: Markdown regenerated from the JSON, every row present, the
    configuration the README and notebook 07 describe."""
    path = E.RESULTS_DIR / "experiments.json"
    if not path.exists():
        pytest.skip("results/experiments.json not produced yet (python -m lab experiments)")
    j = json.loads(path.read_text())
    assert list(j["models"]) == list(E.MODEL_NAMES) + list(E.BASELINE_NAMES)
    assert (E.RESULTS_DIR / "experiments.md").read_text() == E.to_markdown(j)
    cfg = E.ExperimentConfig.full()
    assert j["config"]["long_s"] == 600.0 and j["config"]["seeds"] == list(cfg.seeds)
    assert j["config"]["lambda_vp"] == 1e-4 and j["command"].startswith("python -m lab experiments")
    assert j["claims"] == E.check_claims(j)  # the verdicts follow from the stored matrices
    assert (E.RESULTS_DIR / "rollouts.npz").stat().st_size < 5e6
    path = E.RESULTS_DIR / "vq_study.json"
    if path.exists():
        v = E.load_study("vq")
        assert list(v["models"]) == list(E.VQ_REGIMES) and v["config"]["seeds"] == list(cfg.seeds)
        assert (E.RESULTS_DIR / "vq_study.md").read_text() == E.study_markdown(v)
        assert v["claims"] == E.check_claims(v, E.VQ_CLAIMS)
        # the study's paper-recipe regime is the family's VQ-αRes, trained and scored again: the same numbers
        fam, again = j["models"]["VQ-aRes"]["values"], v["models"]["psi-seq-1"]["values"]
        common = set(again) & set(fam)  # the family's run predates the Ψ' figures
        assert {"e_rec", "neg_log_p", "kl", "active_fraction", "abs_pser", "pskld", "diversity"} <= common
        assert all(again[k] == fam[k] for k in common), [k for k in common if again[k] != fam[k]]
    path = E.RESULTS_DIR / "kl_study.json"
    if path.exists():
        k = json.loads(path.read_text())
        assert list(k["models"]) == list(E.KL_REGIMES) and k["config"]["seeds"] == list(cfg.seeds)
        assert (E.RESULTS_DIR / "kl_study.md").read_text() == E.study_markdown(k)
        assert k["claims"] == E.check_claims(k, E.KL_CLAIMS)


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
    est = {"mean": 0.1, "lo": 0.08, "hi": 0.12, "seeds": 3, "clips": 4}
    summary = {"e_rec": est} | {f"{k}@{p}": est for k in ("pser", "diversity") for p in E.PREFIXES}
    models = {n: {"summary": summary} for n in ("C-aRes-GRU", "C-aRes-GRU-stdKL", "Q", "linear")}
    ax = E.plot_comparison({"models": models}, "e_rec")
    # 4 of ours + the paper's C-aRes-GRU-ACCAD and Q-ACCAD (stdKL and the trivial row have no paper row)
    assert len(ax.patches) == 6
    ax = E.plot_comparison({"models": models}, "pser")
    assert len(ax.patches) == 4 * 3 + 3  # 3 prefixes; only C-aRes-GRU has a Table-3 row in the paper
    with pytest.raises(ValueError, match="metric"):
        E.plot_comparison({"models": models}, "e_trec")


def test_a_row_trains_with_the_configs_the_experiment_holds():
    """``ExperimentConfig`` holds the family's TrainConfig and one model config per family:
    ``build_model`` takes them whole and sets only what a row's spec says."""
    from dataclasses import replace

    cfg = E.ExperimentConfig.quick()
    for name, spec in E.MODELS.items():
        model, tc = E.build_model(name, cfg, seed=5)
        assert tc == replace(cfg.train, seed=5, kl_mode=spec.kl_mode, lambda_kl=spec.lambda_kl,
                             reduction=spec.reduction, lambda_vp=cfg.train.lambda_vp if spec.vpose else 0.0), name
        own = {"C": replace(cfg.c_model, rnn=spec.rnn, alpha=spec.alpha),
               "Q": replace(cfg.q_model, stochastic=spec.stochastic, alpha=spec.alpha), "S": cfg.s_model}[spec.family]
        assert model.config == own, name
    assert E.ExperimentConfig().train == E.FAMILY_TRAIN and E.ExperimentConfig().train is not E.FAMILY_TRAIN
    with pytest.raises(ValueError, match="fewer than two 40-frame windows"):
        E.ExperimentConfig(clip_s=2.0, train=replace(E.FAMILY_TRAIN, seq_len=40))


def test_a_config_written_today_renders_as_the_stored_flat_one():
    """The stored results carry the flat "config" of the files written before the config held a
    TrainConfig; the nested record ``run`` writes today, of the same run, gives the same Markdown."""
    for stem, render in (("experiments", E.to_markdown), ("kl_study", E.study_markdown),
                         ("vq_study", E.study_markdown)):
        path = E.RESULTS_DIR / f"{stem}.json"
        if not path.exists():
            continue
        stored = json.loads(path.read_text())
        assert "train" not in stored["config"] and stored["config"]["steps"] == E.FAMILY_TRAIN.steps
        today = stored | {"config": json.loads(json.dumps(asdict(E.ExperimentConfig.full())))}
        assert E.stored_config(today)["train"]["lr_final"] == E.FAMILY_TRAIN.lr_final
        assert render(today) == render(stored), stem
        assert E.stored_config(stored)["train"] == {k: stored["config"][k] for k in
                                                   ("steps", "batch_size", "seq_len", "lr", "lambda_vp", "fps")}


def _experiments_aliases(tree) -> set[str]:
    """The names a module binds to ``lab.runs.experiments`` (``from lab.runs import experiments as E``,
    ``from . import experiments``, ``from .runs import experiments``)."""
    import ast

    return {a.asname or a.name for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)
            and (node.module or "").split(".")[-1] in ("runs", "") and node.level <= 1
            for a in node.names if a.name == "experiments"}


def test_the_package_serves_every_name_its_users_read():
    """Every ``E.name`` the notebooks, tests, benchmarks and the rest of ``lab`` read from
    ``lab.runs.experiments`` is there, and none of them is private."""
    import ast

    users = [*ROOT.glob("notebooks/*.py"), *ROOT.glob("tests/*.py"), *ROOT.glob("benchmarks/*.py"),
             *(p for p in ROOT.glob("lab/**/*.py") if "experiments" not in p.relative_to(ROOT / "lab").parts[:2])]
    read = {}
    for path in users:
        tree = ast.parse(path.read_text(), str(path))
        aliases = _experiments_aliases(tree)
        for node in ast.walk(tree):
            if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in aliases:
                read.setdefault(node.attr, set()).add(path.relative_to(ROOT).as_posix())
    assert {"ExperimentConfig", "load_results", "main", "evaluate", "test_features"} <= set(read)  # the search works
    assert not [(n, sorted(p)) for n, p in read.items() if not hasattr(E, n)]
    assert not [(n, sorted(p)) for n, p in read.items() if n.startswith("_") and not n.startswith("__")]
    assert sorted(E.__all__) == sorted(set(E.__all__)) and all(hasattr(E, n) for n in E.__all__)


def test_python_dash_m_runs_the_command_line():
    r = subprocess.run([sys.executable, "-m", "lab.runs.experiments", "--help"], cwd=ROOT, capture_output=True,
                       text=True)
    assert r.returncode == 0 and "usage: python -m lab experiments" in r.stdout and "--part" in r.stdout, r.stderr
