"""The student edition (`make student`, `make lab-student`, lab.student): solutions out, a check cell
after every exercise, of the outputs only the figures that do not come from an exercise; it builds
for every notebook and runs up to its first exercise."""

import json

import nbformat
import pytest
from conftest import ROOT

from lab import student

NOTEBOOKS = ROOT / "notebooks"


def _tags(c):
    return c.get("metadata", {}).get("tags", [])


@pytest.fixture(scope="module")
def edition(tmp_path_factory):
    out = tmp_path_factory.mktemp("student")
    assert student.main(["--out", str(out)]) == 0
    return out


# notebooks whose exercises are not yet split into tagged exercise/solution cells: strict xfail, so
# the test starts failing, as a reminder to drop the entry, once they are (none left)
PENDING: set[str] = set()
NAMES = sorted(p.name for p in NOTEBOOKS.glob("*.ipynb"))


def test_every_notebook_has_a_student_edition(edition):
    assert sorted(p.name for p in edition.glob("*.ipynb")) == NAMES


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.xfail(n in PENDING, strict=True,
                                  reason="exercises not tagged yet")) for n in NAMES])
def test_student_edition_has_no_solutions_and_checks_every_exercise(edition, name):
    full = nbformat.read(NOTEBOOKS / name, as_version=4)
    st = nbformat.read(edition / name, as_version=4)
    assert not [c for c in st.cells if "solution" in _tags(c)], name
    outputs = [o for c in st.cells if c.cell_type == "code" for o in c.outputs]
    # only figures are left: nothing printed, no table, no error, no widget
    assert all(o.output_type == "display_data" and set(o.data) <= set(student.FIGURE_TYPES) for o in outputs), name
    assert "widgets" not in st.metadata
    # ... and every figure outside the solutions is (none comes from an exercise in these notebooks)
    assert student.exercise_outputs(full.cells) == {}, name
    figures = [o for c in full.cells if c.cell_type == "code" and "solution" not in _tags(c) for o in c.outputs
               if set(o.get("data", {})) & set(student.FIGURE_TYPES)]
    assert len(outputs) == len(figures), name
    assert not any("<details>" in c.source and "Solution" in c.source for c in st.cells), name
    n_sol = sum("solution" in _tags(c) for c in full.cells)
    n_ex = sum("exercise" in _tags(c) for c in full.cells)
    assert len(st.cells) == len(full.cells) - n_sol + n_ex, name
    for i, c in enumerate(st.cells):  # each exercise is followed by its check cell
        if "exercise" in _tags(c):
            nxt = st.cells[i + 1]
            assert "check" in _tags(nxt) and f'check("{c.metadata["exercise"]}", answer)' in nxt.source
            assert "answer = ..." in nxt.source


def test_the_full_edition_is_left_as_it_is(edition):
    before = {p.name: p.read_bytes() for p in NOTEBOOKS.glob("*.ipynb")}
    student.build(edition)
    assert before == {p.name: p.read_bytes() for p in NOTEBOOKS.glob("*.ipynb")}


def test_the_student_edition_runs_to_its_first_exercise(edition):
    """Notebook 03 up to and including its first check cell (a few seconds): the cells before the
    exercise run without the solutions, and the check asks for an answer without giving it."""
    from nbclient import NotebookClient

    nb = nbformat.read(edition / "03_elbo.ipynb", as_version=4)
    first = next(i for i, c in enumerate(nb.cells) if "check" in _tags(c))
    nb.cells = nb.cells[: first + 1]
    NotebookClient(nb, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(edition)}}).execute()
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs if o.output_type == "error"]
    assert not errors, errors
    shown = nb.cells[first].outputs[-1]["data"]["text/markdown"]
    assert "no answer yet" in shown and "Set `answer`" in shown


def test_bad_exercise_cells_are_refused_naming_file_and_cell(tmp_path):
    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_markdown_cell("# t"), nbformat.v4.new_markdown_cell("**Exercise 1.**")]
    nb.cells[1].metadata["tags"] = ["exercise"]
    with pytest.raises(student.StudentEditionError, match=r"x\.ipynb: exercise cell \[1\] has no metadata"):
        student.student_notebook(nb, "x.ipynb")
    nb.cells[1].metadata["exercise"] = "99.9"
    with pytest.raises(student.StudentEditionError, match="99.9"):
        student.student_notebook(nb, "x.ipynb")
    nb.cells[1].metadata["exercise"] = "01.1"
    nb.cells[1].source += "\n<details><summary>Solution</summary>x</details>"
    with pytest.raises(student.StudentEditionError, match="<details>"):
        student.student_notebook(nb, "x.ipynb")
    (tmp_path / "src").mkdir()
    (tmp_path / "src" / "broken.ipynb").write_text("{not json")
    with pytest.raises(student.StudentEditionError, match="broken.ipynb: not a readable notebook"):
        student.build(tmp_path / "out", src_dir=tmp_path / "src")


def test_make_student_target_writes_dist_student():
    import subprocess

    out = subprocess.run(["make", "-n", "student"], cwd=ROOT, capture_output=True, text=True)
    assert out.returncode == 0 and "-m lab.student --out dist/student" in out.stdout
    assert "dist/" in (ROOT / ".gitignore").read_text().split()
    out = subprocess.run(["make", "-n", "lab-student"], cwd=ROOT, capture_output=True, text=True)
    assert out.returncode == 0 and "-m lab.student --out dist/student" in out.stdout
    assert "jupyter lab --notebook-dir=dist/student" in out.stdout


def _code(source, outputs=(), tags=()):
    cell = nbformat.v4.new_code_cell(source)
    cell.outputs = list(outputs)
    if tags:
        cell.metadata["tags"] = list(tags)
    return cell


def _figure():
    return nbformat.v4.new_output("display_data", data={"image/png": "iVBORw0KGgo=", "text/plain": "<Figure>"})


def test_a_figure_drawn_from_an_exercise_is_cleared_and_says_which():
    """A cell that reads what a solution computed loses its outputs and names the exercise; an
    import in a solution does not count, and a name a later cell redefines is free again."""
    ex = nbformat.v4.new_markdown_cell("**Exercise 1.**")
    ex.metadata.update(tags=["exercise"], exercise="02.1")
    printed = nbformat.v4.new_output("stream", name="stdout", text="secret 0.42\n")
    cells = [nbformat.v4.new_markdown_cell("# t"), _code("x = 1", [_figure(), printed]), ex,
             _code("import math\nfit = math.pi * x", [printed], tags=["solution"]),
             _code("plt.plot(fit)", [_figure()]),          # draws from the exercise
             _code("print(math.e)", [printed]),           # an import of the solution: not from it
             _code("fit = 2\nplt.plot(fit)", [_figure()]),  # redefined: the lab's own figure again
             _code("plt.plot(fit)", [_figure()])]
    nb = nbformat.v4.new_notebook()
    nb.cells = cells
    assert student.exercise_outputs(cells) == {4: ["02.1"]}
    st = student.student_notebook(nb, "t.ipynb")
    kinds = [(c.source.splitlines()[0][:40], [list(o.data) for o in c.outputs])
             for c in st.cells if c.cell_type == "code"]
    assert kinds[0] == ("x = 1", [["image/png"]])  # the figure kept, its print dropped
    assert kinds[1][0].startswith("# Exercise 02.1")  # the check cell
    assert kinds[2] == ("# This cell's output comes from your ans", [])
    assert "Exercise 02.1" in st.cells[4].source and st.cells[4].source.endswith("plt.plot(fit)")
    assert kinds[3] == ("print(math.e)", []) and kinds[4][1] == kinds[5][1] == [["image/png"]]
    assert "secret" not in nbformat.writes(st)


def test_check_cells_name_what_to_answer():
    from lab.exercises import EXERCISES

    src = student.check_cell_source("04.2")
    assert EXERCISES["04.2"].expects in src and src.rstrip().endswith('lab.exercises.check("04.2", answer)')
    json.dumps(src)  # plain text
