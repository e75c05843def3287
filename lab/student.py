"""Build the student edition of the course: ``python -m lab.student [--out dist/student]`` (``make student``).

From each notebook in ``notebooks/``: cells tagged ``solution`` are dropped, every cell tagged
``exercise`` is followed by a ``check`` cell (``answer = ...`` then
``lab.exercises.check("NN.k", answer)``), and all outputs are cleared, so nothing of a solution
is left in the file (not even a printed result). The full edition in ``notebooks/`` stays as it
is, for instructors.
"""

from __future__ import annotations

import argparse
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


def student_notebook(nb, name: str = "notebook"):
    """The student edition of one notebook (an ``nbformat`` node; the input is not changed)."""

    import nbformat

    out = copy.deepcopy(nb)
    cells = []
    for pos, cell in enumerate(nb.cells):
        tags = _tags(cell)
        if "solution" in tags and "exercise" in tags:
            raise StudentEditionError(f"{name}: cell [{pos}] is tagged both exercise and solution")
        if "solution" in tags:
            continue
        cell = copy.deepcopy(cell)
        if cell.cell_type == "code":
            cell.outputs, cell.execution_count = [], None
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

    n_checks = sum("check" in _tags(c) for p in written for c in nbformat.read(p, as_version=4).cells)
    print(f"wrote the student edition of {len(written)} notebooks to {args.out} ({n_checks} exercise checks)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
