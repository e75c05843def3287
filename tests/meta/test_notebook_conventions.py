"""Course conventions every notebook keeps: a header (learning goals, prerequisites, measured
time) after the title, a closing checklist, and numbers quoted in markdown that match the outputs
they quote (cells list them in ``metadata.quotes``: ``quotes=[...]`` on the cell's line of its
script, notebooks/NAME.py); plus the nbval failure
report that names a cell by its position in the file and the command that refreshes it."""

import json
import re
import subprocess
import sys
from pathlib import Path

import nbformat
import pytest

ROOT = Path(__file__).resolve().parents[2]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))
PENDING: set[str] = set()  # notebooks whose header and checklist are still to come (strict xfail)
TIME = re.compile(r"\*\*Time\.\*\* about \d+ min on a 2-core laptop \(executing the notebook: \d+ s, measured\)\.")


def _param(p):
    return pytest.param(p, id=p.name, marks=pytest.mark.xfail(p.name in PENDING, strict=True, reason="header to come"))


@pytest.mark.parametrize("path", [_param(p) for p in NOTEBOOKS])
def test_header_and_checklist(path):
    cells = nbformat.read(path, as_version=4).cells
    assert cells[0].cell_type == "markdown" and cells[0].source.startswith("# "), "the first cell is the title"
    head = cells[1].source
    assert cells[1].cell_type == "markdown" and head.startswith("**Learning goals.**\n\n- "), head[:80]
    assert "\n**Prerequisites.** " in head
    assert TIME.search(head), f"{path.name}: no measured time line in the header"
    last = cells[-1]
    assert last.cell_type == "markdown" and last.source.startswith("## Checklist\n")
    assert re.findall(r"^- \[ \] \S", last.source, re.M), "the checklist has no '- [ ]' items"


def _number_in(number: str, text: str) -> bool:
    return re.search(rf"(?<![\d.]){re.escape(number)}(?![\d])", text) is not None


def _output_text(cell) -> str:
    parts = []
    for o in cell.get("outputs", []):
        if "text" in o:
            parts.append(o["text"])
        for mime in ("text/plain", "text/markdown", "text/html"):
            if mime in o.get("data", {}):
                parts.append(o["data"][mime])
    return "\n".join(parts)


def quote_problems(cells) -> list[str]:
    """Each quoted number must be in its markdown cell and in the output of a code cell above it."""
    problems, outputs = [], ""
    for pos, cell in enumerate(cells):
        if cell.cell_type == "code":
            outputs += "\n" + _output_text(cell)
        for q in cell.get("metadata", {}).get("quotes", []):
            if not _number_in(q, cell.source):
                problems.append(f"cell [{pos}] lists {q!r} as quoted, but its text does not contain it")
            elif not _number_in(q, outputs):
                problems.append(f"cell [{pos}] quotes {q!r}, which no output above it shows (stale prose?)")
    return problems


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_quoted_numbers_match_the_outputs(path):
    problems = quote_problems(nbformat.read(path, as_version=4).cells)
    assert not problems, f"{path.name}:\n" + "\n".join(problems)


def test_quotes_are_used_in_the_notebooks_owned_here():
    quoted = {p.name for p in NOTEBOOKS
              if any(c.get("metadata", {}).get("quotes") for c in json.loads(p.read_text())["cells"])}
    assert {"01_rotations.ipynb", "03_elbo.ipynb", "07_evaluation.ipynb"} <= quoted, quoted


def test_quote_check_catches_stale_prose():
    md = nbformat.v4.new_markdown_cell("the worst error is 169.7°")
    md.metadata["quotes"] = ["169.7"]
    out = nbformat.v4.new_code_cell("print(e)")
    out.outputs = [nbformat.v4.new_output("stream", name="stdout", text="worst error 122.7\n")]
    assert "stale prose" in quote_problems([out, md])[0]
    out.outputs[0]["text"] = "worst error 169.7 at 142.2\n"
    assert quote_problems([out, md]) == []
    assert "does not contain" in quote_problems([out, _with_quotes("no number here", ["1.5"])])[0]
    assert quote_problems([md, out]), "an output below the text does not count"
    out.outputs[0]["text"] = "worst error 1169.75\n"
    assert quote_problems([out, md]), "a number inside a longer number does not count"


def _with_quotes(text, quotes):
    c = nbformat.v4.new_markdown_cell(text)
    c.metadata["quotes"] = quotes
    return c


def test_nbval_failure_names_position_heading_and_refresh_command(tmp_path):
    """A stale stored output fails nbval with the cell's position in the file (markdown counted),
    its heading and `python -m lab.notebooks NAME` (lab.pytest_plugin)."""
    nb = nbformat.v4.new_notebook()
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    ok = nbformat.v4.new_code_cell("print(1)")
    ok.outputs = [nbformat.v4.new_output("stream", name="stdout", text="1\n")]
    stale = nbformat.v4.new_code_cell("print(2 + 2)")
    stale.outputs = [nbformat.v4.new_output("stream", name="stdout", text="5\n")]
    nb.cells = [nbformat.v4.new_markdown_cell("# t"), ok, nbformat.v4.new_markdown_cell("## 2 · Sums\n\ntext"),
                nbformat.v4.new_markdown_cell("more text"), stale]
    folder = ROOT / "artifacts" / "nbval_naming"  # under the repository, so its pyproject (addopts) applies
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "stale_demo.ipynb"
    nbformat.write(nb, path)
    try:
        r = subprocess.run([sys.executable, "-m", "pytest", str(path), "-p", "no:cacheprovider", "-q"],
                           cwd=ROOT, capture_output=True, text=True, timeout=300)
    finally:
        path.unlink()
    out = r.stdout + r.stderr
    assert r.returncode == 1, out[-3000:]
    assert "stale_demo.ipynb: cell [4] of 5" in out and "'## 2 · Sums'" in out, out[-3000:]
    assert "python -m lab.notebooks stale_demo.ipynb" in out


def test_describe_cell_without_a_heading():
    from lab.notebooks import describe_cell

    cells = [nbformat.v4.new_code_cell("x = 1")]
    text = describe_cell("notebooks/a.ipynb", cells, cells[0])
    assert text.startswith("a.ipynb: cell [0] of 1") and "heading" not in text.splitlines()[0]


def test_nbval_cells_wait_longer_for_their_output():
    """lab.pytest_plugin raises nbval's 5 s wait for a finished cell's output messages on notebook
    cells only, and nbval still reads the attribute it sets (a renamed one would be a silent no-op)."""
    import inspect

    from nbval.plugin import IPyNbCell as NbvalCell

    from lab import pytest_plugin

    class IPyNbCell:  # the hook goes by the class name, as nbval's items have it
        output_timeout = 5

    class Other:
        output_timeout = 5

    items = [IPyNbCell(), Other()]
    pytest_plugin.pytest_collection_modifyitems(items)
    assert items[0].output_timeout == pytest_plugin.NBVAL_OUTPUT_WAIT_S > 5 and items[1].output_timeout == 5
    source = inspect.getsource(NbvalCell)
    assert "self.output_timeout = 5" in source and "timeout=self.output_timeout" in source


def test_run_metadata_is_stripped_and_widget_ids_are_stable():
    """Re-executing an unchanged notebook rewrites only what really changed: nbclient's
    timestamps go, widget model ids (random at every run) are renamed by where they are
    referenced and saved in that order whatever order the run saved them in, and a print cut
    into pieces by the kernel's flushes is one output."""
    import uuid

    import nbformat

    from lab.notebooks import strip_run_metadata

    def run(saved_order, cut):  # what one execution leaves: fresh random ids, timestamps, flushes
        a, b, c, d = (uuid.uuid4().hex for _ in range(4))
        nb = nbformat.v4.new_notebook()
        cell = nbformat.v4.new_code_cell("player", id="player")
        cell.metadata["execution"] = {"iopub.execute_input": str(uuid.uuid4())}
        text = "trained in 3 s\nfixed-batch loss 9996\n"
        cell.outputs = [nbformat.v4.new_output("stream", name="stdout", text=text[:cut]),
                        nbformat.v4.new_output("stream", name="stdout", text=text[cut:]),
                        nbformat.v4.new_output("display_data", data={
                            "application/vnd.jupyter.widget-view+json": {"model_id": a, "version_major": 2,
                                                                         "version_minor": 0},
                            "text/plain": "Box()"})]
        nb.cells = [cell]
        nb.metadata["language_info"] = {"name": "python", "version": "3.11.9"}
        models = {b: {"model_name": "LayoutModel", "state": {}},
                  c: {"model_name": "HTMLModel", "state": {"value": "0.00 s"}},
                  d: {"model_name": "ButtonModel", "state": {"description": "play"}},
                  a: {"model_name": "BoxModel", "state": {"layout": f"IPY_MODEL_{b}",
                                                          "children": [f"IPY_MODEL_{c}", f"IPY_MODEL_{d}"]}}}
        keys = list(models)
        nb.metadata["widgets"] = {"application/vnd.jupyter.widget-state+json": {
            "state": {keys[i]: models[keys[i]] for i in saved_order}, "version_major": 2, "version_minor": 0}}
        strip_run_metadata(nb)
        return nb, (a, b, c, d)

    (one, ids), (two, _) = run([0, 1, 2, 3], cut=5), run([3, 2, 0, 1], cut=20)
    assert nbformat.writes(one) == nbformat.writes(two)
    text = nbformat.writes(one)
    assert not any(i in text for i in ids) and "iopub" not in text and "3.11.9" not in text
    assert [o["output_type"] for o in one.cells[0].outputs] == ["stream", "display_data"]
    assert "".join(one.cells[0].outputs[0]["text"]) == "trained in 3 s\nfixed-batch loss 9996\n"
    state = one.metadata["widgets"]["application/vnd.jupyter.widget-state+json"]["state"]
    view = one.cells[0].outputs[1]["data"]["application/vnd.jupyter.widget-view+json"]["model_id"]
    assert state[view]["model_name"] == "BoxModel"  # the output still points at its model ...
    child = state[view]["state"]["layout"][len("IPY_MODEL_"):]
    assert state[child]["model_name"] == "LayoutModel"  # ... and it at its child
    assert [m["model_name"] for m in state.values()] == ["BoxModel", "HTMLModel", "ButtonModel", "LayoutModel"]


def test_notebook_runner_polls_for_replies_in_slices():
    """A poll that misses its wake-up costs one slice, not the cell's whole time limit, and Empty
    still comes when the time limit is up (``lab.notebooks.poll_in_slices``)."""
    import asyncio
    import queue
    import time

    from lab.notebooks import poll_in_slices

    class MissingWakeups:  # only a fresh poll sees a message that came in while it slept
        def __init__(self, ready_after_s):
            self.ready_at, self.polls = time.monotonic() + ready_after_s, []

        async def get_msg(self, timeout=None):
            fresh = time.monotonic() >= self.ready_at
            self.polls.append(timeout)
            if fresh:
                return {"msg_type": "execute_reply"}
            await asyncio.sleep(timeout)  # asleep for the whole poll, whatever arrives
            raise queue.Empty

    ch = MissingWakeups(0.3)
    poll_in_slices(ch, slice_s=0.2)
    t0 = time.monotonic()
    assert asyncio.run(ch.get_msg(timeout=60)) == {"msg_type": "execute_reply"}
    assert time.monotonic() - t0 < 2 and all(p <= 0.2 for p in ch.polls) and len(ch.polls) >= 2
    ch = MissingWakeups(1e9)
    poll_in_slices(ch, slice_s=0.2)
    t0 = time.monotonic()
    with pytest.raises(queue.Empty):
        asyncio.run(ch.get_msg(timeout=0.5))
    assert 0.45 < time.monotonic() - t0 < 1.5
