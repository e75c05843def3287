"""pytest plugin (``-p lab.pytest_plugin`` in pyproject's addopts): nbval failures a person can act on.

nbval names a failing notebook cell "Cell 9", counting code cells only. This adds a report section
naming the cell by its position in the file (markdown cells counted, from 0, as the issues and the
generators count), its nearest heading, and the command that refreshes the notebook's outputs
(``lab.notebooks.describe_cell``).

It also gives each notebook cell a longer wait for its output messages once the kernel has replied
(``NBVAL_OUTPUT_WAIT_S``): nbval waits 5 s, and on a shared, loaded machine a cell that has
finished can miss that ("Timeout of 5 seconds exceeded waiting for output"). The cell's own time
limit stays ``--nbval-cell-timeout``.
"""

import pytest

from lab.notebooks import describe_cell

NBVAL_OUTPUT_WAIT_S = 60


@pytest.hookimpl(trylast=True)
def pytest_collection_modifyitems(items):
    for item in items:
        if type(item).__name__ == "IPyNbCell":
            item.output_timeout = NBVAL_OUTPUT_WAIT_S


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    if not report.failed or type(item).__name__ != "IPyNbCell":
        return

    notebook = item.parent
    report.sections.append(("where in the notebook", describe_cell(notebook.fspath, notebook.nb.cells, item.cell)))
