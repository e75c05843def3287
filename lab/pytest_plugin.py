"""pytest plugin (``-p lab.pytest_plugin`` in pyproject's addopts): nbval failures a person can act on.

nbval names a failing notebook cell "Cell 9", counting code cells only. This adds a report section
naming the cell by its position in the file (markdown cells counted, from 0, as the issues and the
generators count), its nearest heading, and the command that refreshes the notebook's outputs
(``lab.notebooks.describe_cell``).

It also gives each notebook cell a longer wait for its output messages once the kernel has replied
(``NBVAL_OUTPUT_WAIT_S``): nbval waits 5 s, and on a shared, loaded machine a cell that has
finished can miss that ("Timeout of 5 seconds exceeded waiting for output"). The cell's own time
limit stays ``--nbval-cell-timeout``.

And it sorts the notebooks into the two test tiers: a notebook whose header's measured execution
time (``**Time.** ... (executing the notebook: N s, measured)``) exceeds ``FAST_NOTEBOOK_S`` has
its cells marked ``full``, so ``make test`` (``-m "not full"``) leaves it to ``make test-all``.
"""

import pytest

from lab.notebooks import TIME_LINE, describe_cell

NBVAL_OUTPUT_WAIT_S = 60
FAST_NOTEBOOK_S = 60


def notebook_seconds(nb) -> int | None:
    """The measured execution time a notebook's header states, or None where it has none."""
    for cell in nb.cells[:3]:
        if cell.cell_type == "markdown" and (m := TIME_LINE.search(cell.source)):
            return int(m.group(2))
    return None


@pytest.hookimpl(tryfirst=True)  # before -m deselects by marker
def pytest_collection_modifyitems(items):
    full = {}
    for item in items:
        if type(item).__name__ != "IPyNbCell":
            continue
        item.output_timeout = NBVAL_OUTPUT_WAIT_S
        notebook = getattr(item, "parent", None)
        if getattr(notebook, "nb", None) is None:
            continue
        if notebook not in full:
            seconds = notebook_seconds(notebook.nb)
            full[notebook] = seconds is None or seconds > FAST_NOTEBOOK_S
        if full[notebook]:
            item.add_marker(pytest.mark.full)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    if not report.failed or type(item).__name__ != "IPyNbCell":
        return

    notebook = item.parent
    report.sections.append(("where in the notebook", describe_cell(notebook.fspath, notebook.nb.cells, item.cell)))
