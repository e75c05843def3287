"""Helpers shared by the notebook generators (``scripts/make_nb_*.py``).

A generator lists a notebook's cells as ``md(...)`` / ``code(...)`` calls on indented
triple-quoted strings (dedented here) and hands them to ``write``.
"""

from __future__ import annotations

import pathlib
import textwrap

import nbformat

ROOT = pathlib.Path(__file__).resolve().parents[1]


def md(text: str):
    return nbformat.v4.new_markdown_cell(textwrap.dedent(text).strip("\n"))


def code(text: str):
    return nbformat.v4.new_code_cell(textwrap.dedent(text).strip("\n"))


def write(cells, path: str | pathlib.Path) -> None:
    """Write ``cells`` as a Python 3 notebook; a bare file name goes to ``notebooks/``."""
    path = pathlib.Path(path)
    if not path.is_absolute() and path.parent == pathlib.Path("."):
        path = ROOT / "notebooks" / path
    nb = nbformat.v4.new_notebook()
    nb.cells = cells
    nb.metadata["kernelspec"] = {"display_name": "Python 3", "language": "python", "name": "python3"}
    nb.metadata["language_info"] = {"name": "python"}
    path.parent.mkdir(parents=True, exist_ok=True)
    from lab.utils import atomic_path

    with atomic_path(path) as tmp:
        nbformat.write(nb, tmp)
    print("wrote", path.relative_to(ROOT) if path.is_relative_to(ROOT) else path)
