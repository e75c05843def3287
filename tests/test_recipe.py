"""``lab.runs.recipe``: the one evaluator of a recipe variant, which ``lab.pretrained.recipe_ablation``
and ``benchmarks/recipe_variant.py`` both call, measuring on the stored table's data."""

import importlib.util
import json
from pathlib import Path

import pytest
import torch

from lab.eval.benchmark import benchmark_reference
from lab.models import load_pretrained
from lab.pretrained import recipe_ablation as RA
from lab.pretrained.train_shipped import MODEL_CONFIG, TRAIN_CONFIG
from lab.runs import recipe as R

ROOT = Path(__file__).resolve().parents[1]


def _variant_script():
    spec = importlib.util.spec_from_file_location("recipe_variant", ROOT / "benchmarks" / "recipe_variant.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_both_scripts_train_and_measure_with_the_one_evaluator():
    variant = _variant_script()
    for script in (RA, variant):
        assert script.measure is R.measure and script.train_recipe is R.train_recipe
        assert script.recipe_configs is R.recipe_configs
    assert R.recipe_configs({}, {}) == (MODEL_CONFIG, TRAIN_CONFIG)
    mc, tc = R.recipe_configs({"alpha": 0.5}, {"steps": 7})
    assert (mc.alpha, tc.steps, mc.residual) == (0.5, 7, MODEL_CONFIG.residual)
    with pytest.raises(TypeError, match="stesp"):
        R.recipe_configs({}, {"stesp": 3})


def test_the_ablation_measures_the_stored_tables_windows_and_figures():
    """The ablation's selection (256 windows of the validation subjects the table records, evenly
    spaced clips) is the one its stored rows were measured on: the trivial predictors, which need
    no training, score on it what ABLATION.json holds; a row's figures are the stored rows' fields."""
    torch.set_num_threads(1)
    model = load_pretrained()
    table = json.loads((RA.PRETRAINED_DIR / "ABLATION.json").read_text())
    stored = table["rows"]
    windows = R.sampled_windows("val", subjects=table["settings"]["window_subjects"])
    seeds = R.corpus_seeds("test", 2)
    assert windows.shape == (256, TRAIN_CONFIG.seq_len, 135) and [s.source for s in seeds] == ["cmu test"] * 2
    f = R.measure(model, windows, seeds, 0.05, benchmark_reference(), gravity=None, samples=2)
    for trivial in ("copy last frame", "constant velocity"):
        for row in stored:
            assert f.one_step[trivial] == pytest.approx(row["one_step"][trivial], rel=1e-5), trivial
    row = RA.row_figures(f)
    assert set(row) | {"name", "seconds"} == set(stored[0])
    assert len(f.rollouts) == 2 and 0 <= row["plausible"] <= 1 and row["diverge_3s"] > 0  # two samples differ
    assert f.ceiling is not None and f.rec > 0 and f.kl_pose > 0
    one = R.measure(model, windows[:8], seeds[:1], 0.05, benchmark_reference(), samples=1)
    assert one.diverge_3s is None and len(one.rollouts) == 1
