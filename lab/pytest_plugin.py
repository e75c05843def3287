"""pytest plugin (``-p lab.pytest_plugin`` in pyproject's addopts): nbval failures a person can act on.

nbval names a failing notebook cell "Cell 9", counting code cells only. This adds a report section
naming the cell by its position in the file (markdown cells counted, from 0, as the issues and the
generators count), its nearest heading, and the command that refreshes the notebook's outputs
(``lab.notebooks.describe_cell``).
"""

import pytest


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    if not report.failed or type(item).__name__ != "IPyNbCell":
        return
    from lab.notebooks import describe_cell

    notebook = item.parent
    report.sections.append(("where in the notebook", describe_cell(notebook.fspath, notebook.nb.cells, item.cell)))
