"""Every notebook is its own source: ``notebooks/NAME.ipynb`` and its jupytext script
``notebooks/NAME.py`` hold the same cells (``lab.notebooks``), and an edit on either side, in
JupyterLab (jupytext's contents manager, what JupyterLab saves through) or in the script, survives
``python -m lab.notebooks`` (``make notebooks``)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import nbformat
import pytest

from lab import notebooks as N

ROOT = Path(__file__).resolve().parents[2]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))
CHEAP = "03_elbo"  # the quickest notebook to execute (about 10 s)


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_each_pair_agrees(path):
    assert N.pair_difference(path) is None, (
        f"{path.name} and {N.pair_path(path).name} disagree (python -m lab.notebooks --sync "
        f"{path.name} takes the one modified last):\n{N.pair_difference(path)}")


def test_every_notebook_is_paired_in_its_metadata_and_no_script_is_orphaned():
    for path in NOTEBOOKS:
        assert nbformat.read(path, 4).metadata.get("jupytext", {}).get("formats") == "ipynb,py:percent", path.name
    scripts = {p.stem for p in (ROOT / "notebooks").glob("*.py")}
    assert scripts == {p.stem for p in NOTEBOOKS}


def _copy(tmp_path, stem=CHEAP) -> Path:
    for suffix in (".ipynb", ".py"):
        shutil.copy2(ROOT / "notebooks" / f"{stem}{suffix}", tmp_path / f"{stem}{suffix}")
    return tmp_path / f"{stem}.ipynb"


def _later(path: Path, seconds: float = 5.0) -> None:
    t = time.time() + seconds
    os.utime(path, (t, t))


def _cells(path):
    return nbformat.read(path, 4).cells


def test_a_script_edit_reaches_the_notebook_and_keeps_every_other_output(tmp_path):
    nb = _copy(tmp_path)
    before = _cells(nb)
    script = N.pair_path(nb)
    text = script.read_text()
    script.write_text(text.replace("# %% [markdown]\n", "# %% [markdown]\n# An instructor's note.\n#\n", 1))
    _later(script)
    assert "An instructor's note." in N.pair_difference(nb)
    assert N.sync_pair(nb).endswith("(modified last)")
    after = _cells(nb)
    assert N.pair_difference(nb) is None
    first_md = next(i for i, c in enumerate(after) if c.cell_type == "markdown")
    assert after[first_md].source.startswith("An instructor's note.")
    assert [c.get("outputs") for c in after] == [c.get("outputs") for c in before]
    assert [c.id for c in after] == [c.id for c in before]
    assert [c.metadata for c in after] == [c.metadata for c in before]


def test_a_notebook_edit_reaches_the_script(tmp_path):
    nb = _copy(tmp_path)
    doc = nbformat.read(nb, 4)
    doc.cells[-1].source += "\n- [ ] a new checklist item"
    nbformat.write(doc, nb)
    _later(nb)
    assert N.sync_pair(nb).startswith(N.pair_path(nb).name)
    assert "# - [ ] a new checklist item" in N.pair_path(nb).read_text()
    assert N.pair_difference(nb) is None and N.sync_pair(nb).endswith("in sync")


def test_a_missing_or_broken_half_is_named(tmp_path):
    nb = _copy(tmp_path)
    N.pair_path(nb).unlink()
    assert "is missing" in N.pair_difference(nb)
    assert N.sync_pair(nb).endswith("(modified last)") and N.pair_difference(nb) is None
    nb.write_text("{ not json")
    with pytest.raises(ValueError, match=f"{nb.name}: not a readable notebook"):
        N.pair_difference(nb)
    r = subprocess.run([sys.executable, "-m", "lab.notebooks", "--check", str(nb)], capture_output=True, text=True)
    assert r.returncode == 2 and f"{nb}: not a readable notebook" in r.stderr and "Traceback" not in r.stderr


def test_check_exits_1_on_a_pair_that_disagrees(tmp_path):
    nb = _copy(tmp_path)
    script = N.pair_path(nb)
    script.write_text(script.read_text() + "\n# %%\nprint('a cell only the script has')\n")
    r = subprocess.run([sys.executable, "-m", "lab.notebooks", "--check", str(nb)], capture_output=True, text=True)
    assert r.returncode == 1, r.stderr
    assert "disagree" in r.stderr and "a cell only the script has" in r.stderr and "0 of 1 pairs agree" in r.stdout


@pytest.mark.slow
@pytest.mark.full
def test_an_edit_saved_in_jupyterlab_survives_make_notebooks(tmp_path):
    """JupyterLab saves through jupytext's contents manager (installed with the lab): the edit
    lands in both files; ``python -m lab.notebooks`` then executes the notebook and keeps it."""
    from jupytext import TextFileContentsManager

    nb = _copy(tmp_path)
    manager = TextFileContentsManager(root_dir=str(tmp_path))
    model = manager.get(nb.name)
    cells = model["content"].cells
    code = next(c for c in cells if c.cell_type == "code" and not c.source.startswith("import"))
    code.source += "\nprint('edited in JupyterLab:', 6 * 7)"
    cells[0].source += "\n\n*Edited in JupyterLab.*"
    manager.save(model, nb.name)
    assert "edited in JupyterLab" in N.pair_path(nb).read_text()
    assert N.pair_difference(nb) is None

    r = subprocess.run([sys.executable, "-m", "lab.notebooks", str(nb)], capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    after = _cells(nb)
    assert after[0].source.endswith("*Edited in JupyterLab.*")
    edited = next(c for c in after if "edited in JupyterLab" in c.source and c.cell_type == "code")
    assert "edited in JupyterLab: 42" in "".join(o.get("text", "") for o in edited.outputs)
    assert N.pair_difference(nb) is None
    assert N.pair_path(nb).stat().st_mtime >= nb.stat().st_mtime  # JupyterLab opens it without a complaint
