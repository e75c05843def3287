"""Two test tiers: `make test` runs everything not marked `full` (the fast tier), `make test-all`
runs everything, and CI runs `make test-all`. A notebook is in the full tier when its header's
measured execution time is over lab.pytest_plugin.FAST_NOTEBOOK_S."""

import subprocess
import sys
from pathlib import Path

import nbformat
import pytest

from lab.pytest_plugin import FAST_NOTEBOOK_S, notebook_seconds

ROOT = Path(__file__).resolve().parents[2]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))


def _make_n(target: str) -> str:
    out = subprocess.run(["make", "-n", target], cwd=ROOT, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    return out.stdout


def test_make_test_is_the_fast_tier_and_ci_runs_everything():
    assert '-m pytest -m "not full"' in _make_n("test")
    all_ = [ln for ln in _make_n("test-all").splitlines() if "-m pytest" in ln]
    assert all_ and all("-m " not in ln.split("-m pytest", 1)[1] for ln in all_), all_
    ci = (ROOT / ".ci" / "run").read_text()
    assert "\nmake test-all\n" in ci and "\nmake test\n" not in ci


def test_every_notebook_states_its_time_and_the_quick_ones_are_in_the_fast_tier():
    quick = [p.name for p in NOTEBOOKS if notebook_seconds(nbformat.read(p, as_version=4)) <= FAST_NOTEBOOK_S]
    assert all(notebook_seconds(nbformat.read(p, as_version=4)) is not None for p in NOTEBOOKS)
    assert "00_start_here.ipynb" in quick and "02_canonical_frame.ipynb" in quick
    assert len(quick) >= len(NOTEBOOKS) // 2, quick


@pytest.mark.parametrize("tier", ["not full", "full"])
def test_the_plugin_puts_each_notebook_in_its_tier(tier):
    """Collected with -m, the notebooks' cells land in the tier their header's time says."""
    out = subprocess.run([sys.executable, "-m", "pytest", "--collect-only", "-q", "-m", tier, "notebooks"],
                         cwd=ROOT, capture_output=True, text=True, timeout=300)
    collected = {line.split("::")[0].removeprefix("notebooks/") for line in out.stdout.splitlines() if "::" in line}
    want = {p.name for p in NOTEBOOKS
            if (notebook_seconds(nbformat.read(p, as_version=4)) > FAST_NOTEBOOK_S) == (tier == "full")}
    assert collected == want, out.stdout[-2000:]
