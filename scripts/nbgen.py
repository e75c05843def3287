"""Helpers shared by the notebook generators (``scripts/make_nb_*.py``).

A generator lists a notebook's cells as ``md(...)`` / ``code(...)`` calls on indented
triple-quoted strings (dedented here) and hands them to ``write``.

Conventions every notebook follows (the student edition, ``lab.student``, relies on them):

- the first cell is the title; right after it ``header(...)``: learning goals, prerequisites,
  time; the last cell is ``checklist(...)`` (``## Checklist`` with ``- [ ]`` items);
- an exercise is ``exercise("07.1", text)``: a markdown cell tagged ``exercise`` whose metadata
  names the exercise id that ``lab.exercises`` checks; its solution cells (markdown or code)
  are ``solution_md(...)`` / ``solution_code(...)``, tagged ``solution``; the student edition
  drops them and puts a ``check`` cell after each exercise;
- a number that markdown quotes from an output is listed in ``quotes=[...]``; a test checks
  that it is in the cell's text and in the output of a code cell above it.
"""

from __future__ import annotations

import pathlib
import sys
import textwrap

import nbformat

ROOT = pathlib.Path(__file__).resolve().parents[1]


def _meta(cell, tags=None, quotes=None, **extra):
    if tags:
        cell.metadata["tags"] = list(tags)
    if quotes:
        cell.metadata["quotes"] = [str(q) for q in quotes]
    cell.metadata.update(extra)
    return cell


def md(text: str, tags=None, quotes=None, **extra):
    """A markdown cell; ``tags`` are cell tags, ``quotes`` the output numbers its text quotes."""
    return _meta(nbformat.v4.new_markdown_cell(textwrap.dedent(text).strip("\n")), tags, quotes, **extra)


def code(text: str, tags=None, **extra):
    return _meta(nbformat.v4.new_code_cell(textwrap.dedent(text).strip("\n")), tags, **extra)


def exercise(ex_id: str, text: str, quotes=None):
    """An exercise cell (tag ``exercise``, ``metadata.exercise`` = its id in ``lab.exercises``)."""
    return md(text, tags=["exercise"], quotes=quotes, exercise=ex_id)


def solution_md(text: str, quotes=None):
    return md(text, tags=["solution"], quotes=quotes)


def solution_code(text: str):
    return code(text, tags=["solution"])


def header(goals: list[str], prerequisites: str, minutes: int, seconds: int | None):
    """The cell after the title: learning goals, prerequisites, and the time a student needs.

    ``seconds`` is the measured time of executing the notebook (``python -m lab.notebooks``)
    on this lab's 2-core machine.
    """
    measured = f"executing the notebook: {seconds} s, measured" if seconds is not None else "not measured yet"
    lines = ["**Learning goals.**", ""] + [f"- {g}" for g in goals] + [
        "", f"**Prerequisites.** {prerequisites}", "",
        f"**Time.** about {minutes} min on a 2-core laptop ({measured}).",
    ]
    return md("\n".join(lines), tags=["header"])


def checklist(items: list[str]):
    return md("\n".join(["## Checklist", ""] + [f"- [ ] {i}" for i in items]), tags=["checklist"])


def _code_sources(nb) -> list[str]:
    return [c.source for c in nb.cells if c.cell_type == "code"]


def write(cells, path: str | pathlib.Path, keep_outputs: bool | None = None) -> None:
    """Write ``cells`` as a Python 3 notebook; a bare file name goes to ``notebooks/``.

    With ``keep_outputs`` (or ``--keep-outputs`` on the generator's command line) the outputs of
    the existing notebook are kept when its code cells are exactly the new ones, in order (only
    markdown changed, so no output can be stale); otherwise the notebook is written unexecuted
    and has to be executed (``python -m lab.notebooks NAME``).
    """
    if keep_outputs is None:
        keep_outputs = "--keep-outputs" in sys.argv
    path = pathlib.Path(path)
    if not path.is_absolute() and path.parent == pathlib.Path("."):
        path = ROOT / "notebooks" / path
    nb = nbformat.v4.new_notebook()
    nb.cells = cells
    nb.metadata["kernelspec"] = {"display_name": "Python 3", "language": "python", "name": "python3"}
    nb.metadata["language_info"] = {"name": "python"}
    note = ""
    if path.exists():  # a cell whose type and text are unchanged keeps its id (smaller diffs)
        old = nbformat.read(path, as_version=4)
        ids = {}
        for c in old.cells:
            ids.setdefault((c.cell_type, c.source), []).append(c.get("id"))
        for c in nb.cells:
            same = ids.get((c.cell_type, c.source))
            if same and same[0]:
                c["id"] = same.pop(0)
    if keep_outputs and path.exists():
        if _code_sources(old) == _code_sources(nb):
            old_code = iter([c for c in old.cells if c.cell_type == "code"])
            for c in nb.cells:
                if c.cell_type == "code":
                    o = next(old_code)
                    c.outputs, c.execution_count = o.outputs, o.execution_count
            if "widgets" in old.metadata:
                nb.metadata["widgets"] = old.metadata["widgets"]
            note = " (outputs kept: code cells unchanged)"
        else:
            note = f" (code cells changed: execute it, python -m lab.notebooks {path.name})"
    path.parent.mkdir(parents=True, exist_ok=True)
    from lab.utils import atomic_path

    with atomic_path(path) as tmp:
        nbformat.write(nb, tmp)
    print("wrote", path.relative_to(ROOT) if path.is_relative_to(ROOT) else path, note)
