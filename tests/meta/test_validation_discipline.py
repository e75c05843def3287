"""Choices are made on the validation subjects; the test subjects are scored once per shipped
model (``benchmarks/perpetual_rollout.py --split test``). No script that selects a recipe, an
option, a seed or a threshold may read the test split: each is read with ``ast`` here for a
call that names it."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
# the scripts whose figures choose what ships
SELECTION = ("benchmarks/recipe_variant.py", "lab/pretrained/recipe_ablation.py", "lab/runs/recipe.py",
             "lab/pretrained/train_shipped.py", "lab/eval/calibration.py")
# functions whose first argument or ``split=`` names a split of the corpus
SPLIT_TAKERS = {"load_corpus", "corpus_seeds", "sampled_windows", "benchmark_seeds", "load_split",
                "calibration_figures"}


def _test_split_calls(path: Path) -> list[str]:
    """``name(...)`` calls of ``SPLIT_TAKERS`` in ``path`` that pass the string "test" as an
    argument, and any ``split="test"`` keyword anywhere; as "line: source"."""
    tree = ast.parse(path.read_text(), str(path))
    hits = []
    for node in ast.walk(tree):
        if not isinstance(node, ast.Call):
            continue
        name = node.func.attr if isinstance(node.func, ast.Attribute) else getattr(node.func, "id", "")
        args = list(node.args) + [k.value for k in node.keywords]
        named = [k.value for k in node.keywords if k.arg == "split"]
        if (name in SPLIT_TAKERS and any(isinstance(a, ast.Constant) and a.value == "test" for a in args)) or any(
                isinstance(a, ast.Constant) and a.value == "test" for a in named):
            hits.append(f"{node.lineno}: {ast.get_source_segment(path.read_text(), node)}")
    return hits


@pytest.mark.parametrize("script", SELECTION)
def test_selection_scripts_never_read_the_test_split(script):
    assert not _test_split_calls(ROOT / script), f"{script} reads the test subjects"


def test_the_check_finds_a_test_split_read(tmp_path):
    """The check above can fail: it finds each way of naming the test split."""
    bad = tmp_path / "bad.py"
    bad.write_text('load_corpus("test", fps=30)\nE.benchmark_seeds(30.0, 4, split="test")\n'
                   'x = corpus_seeds("test", 6)\nf(split="test")\nload_corpus("val")\n')
    assert len(_test_split_calls(bad)) == 4
