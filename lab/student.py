"""Build the student edition of the course: ``python -m lab.student [--out dist/student]`` (``make student``).

From each notebook in ``notebooks/``: cells tagged ``solution`` are dropped, every cell tagged
``exercise`` is followed by a ``check`` cell (``answer = ...`` then
``lab.exercises.check("NN.k", answer)``), and of the outputs only the figures stay, so that the
prose's "the figure above" has a figure before the student runs anything, while nothing printed
(a number, a table, an error) is left that could give an answer away. A cell that uses a name a
solution cell defines draws from the exercise: its outputs are cleared too, and a comment at its
top says which exercise to answer first (``exercise_outputs``). Widgets are not kept: a widget
shows only in a running kernel. The full edition in ``notebooks/`` stays as it is, for
instructors (``make lab``); ``make lab-student`` builds this edition and opens JupyterLab on it.
"""

from __future__ import annotations

import argparse
import ast
import copy
import pathlib
import sys

from .exercises import EXERCISES
from .utils import atomic_path

NOTEBOOKS_DIR = pathlib.Path(__file__).resolve().parents[1] / "notebooks"
DEFAULT_OUT = NOTEBOOKS_DIR.parent / "dist" / "student"


class StudentEditionError(ValueError):
    """A notebook breaks the exercise conventions (the message names the file and cell)."""


def _tags(cell) -> list[str]:
    return list(cell.get("metadata", {}).get("tags", []))


def check_cell_source(ex_id: str) -> str:
    ex = EXERCISES[ex_id]
    return (f"# Exercise {ex_id}: set `answer` to {ex.expects}, then run this cell.\n"
            "import lab.exercises\n\n"
            "answer = ...\n"
            f'lab.exercises.check("{ex_id}", answer)')


FIGURE_TYPES = ("image/png", "image/jpeg", "image/svg+xml", "image/gif")


def _names(source: str) -> tuple[set[str], set[str], set[str]] | None:
    """(names a code cell assigns or defines, names it imports, names it reads), or None where it
    does not parse."""
    code = "\n".join(ln for ln in source.splitlines() if not ln.lstrip().startswith(("%", "!")))
    try:
        tree = ast.parse(code)
    except SyntaxError:
        return None
    stores, imported, loads = set(), set(), set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Name):
            (stores if isinstance(node.ctx, (ast.Store, ast.Del)) else loads).add(node.id)
        elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            stores.add(node.name)
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            imported |= {(a.asname or a.name).split(".")[0] for a in node.names}
    return stores, imported, loads


def exercise_outputs(cells) -> dict[int, list[str]]:
    """``position -> exercise ids`` of the code cells (not solutions) whose outputs draw from an
    exercise: they read a name that a solution cell above them assigned or defined (an import does
    not count) and no cell redefined since; a cell that assigns the name itself gives it its own
    value, and a cell that does not parse reads every such name."""
    defined: dict[str, str] = {}  # name -> the exercise whose solution defined it
    current, found = None, {}
    for pos, cell in enumerate(cells):
        tags = _tags(cell)
        if "exercise" in tags:
            current = cell.get("metadata", {}).get("exercise")
        if cell.get("cell_type") != "code":
            continue
        names = _names(cell.get("source", ""))
        if "solution" in tags:
            if names:
                defined.update(dict.fromkeys(names[0], current or "?"))
            continue
        used = set(defined) if names is None else (names[2] - names[0]) & set(defined)
        if used:
            found[pos] = sorted({defined[n] for n in used})
        if names:
            for n in (names[0] | names[1]) - used:
                defined.pop(n, None)
    return found


def _figures_only(outputs) -> list:
    """The outputs' figures, each as a display_data output holding only its image(s)."""
    import nbformat

    kept = []
    for o in outputs:
        data = {k: v for k, v in o.get("data", {}).items() if k in FIGURE_TYPES}
        if data:
            meta = {k: v for k, v in o.get("metadata", {}).items() if k in FIGURE_TYPES}
            kept.append(nbformat.v4.new_output("display_data", data=data, metadata=meta))
    return kept


def student_notebook(nb, name: str = "notebook"):
    """The student edition of one notebook (an ``nbformat`` node; the input is not changed)."""

    import nbformat

    out = copy.deepcopy(nb)
    cells = []
    from_exercise = exercise_outputs(nb.cells)
    for pos, cell in enumerate(nb.cells):
        tags = _tags(cell)
        if "solution" in tags and "exercise" in tags:
            raise StudentEditionError(f"{name}: cell [{pos}] is tagged both exercise and solution")
        if "solution" in tags:
            continue
        cell = copy.deepcopy(cell)
        if cell.cell_type == "code":
            if pos in from_exercise:
                ids = ", ".join(from_exercise[pos])
                cell.source = f"# This cell's output comes from your answer to Exercise {ids}: run it after that.\n" \
                    + cell.source
                cell.outputs = []
            else:
                cell.outputs = _figures_only(cell.outputs)
            cell.execution_count = None
        cells.append(cell)
        if "exercise" in tags:
            ex_id = cell.metadata.get("exercise")
            if not ex_id:
                raise StudentEditionError(f"{name}: exercise cell [{pos}] has no metadata 'exercise' (its id)")
            if ex_id not in EXERCISES:
                raise StudentEditionError(f"{name}: exercise cell [{pos}] names {ex_id!r}, which lab.exercises "
                                          "does not know")
            if "<details>" in cell.source:
                raise StudentEditionError(f"{name}: exercise cell [{pos}] ({ex_id}) has a <details> block; "
                                          "put the solution in its own cell tagged 'solution'")
            check = nbformat.v4.new_code_cell(check_cell_source(ex_id))
            check.metadata["tags"] = ["check"]
            check.metadata["exercise"] = ex_id
            cells.append(check)
    out.cells = cells
    out.metadata.pop("widgets", None)
    out.metadata.pop("jupytext", None)  # a handout: no script beside each notebook
    return out


def build(out_dir: str | pathlib.Path = DEFAULT_OUT, src_dir: str | pathlib.Path = NOTEBOOKS_DIR,
          names: list[str] | None = None) -> list[pathlib.Path]:
    """Write the student edition of every notebook in ``src_dir`` (or ``names``) to ``out_dir``."""
    import nbformat

    src_dir, out_dir = pathlib.Path(src_dir), pathlib.Path(out_dir)
    paths = [src_dir / n for n in names] if names else sorted(src_dir.glob("*.ipynb"))
    if not paths:
        raise FileNotFoundError(f"{src_dir}: no notebooks")
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for p in paths:
        if not p.is_file():
            raise FileNotFoundError(f"{p}: no such notebook")
        try:
            nb = nbformat.read(p, as_version=4)
        except Exception as e:
            raise StudentEditionError(f"{p}: not a readable notebook ({e})") from e
        student = student_notebook(nb, p.name)
        target = out_dir / p.name
        with atomic_path(target) as tmp:
            nbformat.write(student, tmp)
        written.append(target)
    return written


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", help="notebook file names (default: all in notebooks/)")
    parser.add_argument("--out", default=str(DEFAULT_OUT), help="output folder (default: dist/student)")
    args = parser.parse_args(argv)
    try:
        written = build(args.out, names=args.names or None)
    except (StudentEditionError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    import nbformat

    cells = [c for p in written for c in nbformat.read(p, as_version=4).cells]
    n_checks = sum("check" in _tags(c) for c in cells)
    n_figures = sum(len(c.get("outputs", [])) for c in cells)
    print(f"wrote the student edition of {len(written)} notebooks to {args.out} ({n_checks} exercise checks, "
          f"{n_figures} figures kept)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
