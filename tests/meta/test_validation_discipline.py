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


def _is_test(node: ast.AST) -> bool:
    return isinstance(node, ast.Constant) and node.value == "test"


def _names_bound_to_test(tree: ast.AST) -> set[str]:
    """Names that may hold "test": assigned the string, or a loop or comprehension variable over
    a literal tuple, list or set that contains it (``for s in ("val", "test")``)."""
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Assign, ast.AnnAssign)) and node.value is not None and _is_test(node.value):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            names |= {t.id for t in targets if isinstance(t, ast.Name)}
        elif isinstance(node, (ast.For, ast.comprehension)) and isinstance(node.iter, (ast.Tuple, ast.List, ast.Set)):
            if any(_is_test(e) for e in node.iter.elts) and isinstance(node.target, ast.Name):
                names.add(node.target.id)
    return names


def _test_split_calls(path: Path) -> list[str]:
    """``name(...)`` calls of ``SPLIT_TAKERS`` in ``path`` that pass the string "test" as an
    argument, or a variable that may hold it (``_names_bound_to_test``), and any ``split="test"``
    keyword anywhere; as "line: source"."""
    source = path.read_text()
    tree = ast.parse(source, str(path))
    bound = _names_bound_to_test(tree)
    hits = []
    for node in ast.walk(tree):
        if not isinstance(node, ast.Call):
            continue
        name = node.func.attr if isinstance(node.func, ast.Attribute) else getattr(node.func, "id", "")
        args = list(node.args) + [k.value for k in node.keywords]
        named = [k.value for k in node.keywords if k.arg == "split"]
        names_test = [a for a in args if _is_test(a) or (isinstance(a, ast.Name) and a.id in bound)]
        if (name in SPLIT_TAKERS and names_test) or any(_is_test(a) for a in named):
            hits.append(f"{node.lineno}: {ast.get_source_segment(source, node)}")
    return hits


@pytest.mark.parametrize("script", SELECTION)
def test_selection_scripts_never_read_the_test_split(script):
    assert not _test_split_calls(ROOT / script), f"{script} reads the test subjects"


def test_the_check_finds_a_test_split_read(tmp_path):
    """The check above can fail: it finds each way of naming the test split."""
    bad = tmp_path / "bad.py"
    bad.write_text('load_corpus("test", fps=30)\nE.benchmark_seeds(30.0, 4, split="test")\n'
                   'x = corpus_seeds("test", 6)\nf(split="test")\nload_corpus("val")\n'
                   'figures = {s: calibration_figures(s, ref) for s in ("val", "test")}\n'
                   'for split in ["val", "test"]:\n    load_split(split)\n'
                   'held = "test"\nC.load_corpus(held)\n'
                   'for part in ("train", "val"):\n    load_corpus(part)\n')
    assert sorted(int(h.split(":")[0]) for h in _test_split_calls(bad)) == [1, 2, 3, 4, 6, 8, 10]
