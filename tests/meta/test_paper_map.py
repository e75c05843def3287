"""docs/PAPER_MAP.md: every reference resolves, and every numbered part of the paper has a row.

The map's tables have a header row starting ``| Paper |``; each row's first cell starts with a
paper item (``Eq. 7``, ``Sec. 4.4.1``, ``Fig. A.2``, ``Table B.3``, ``App. A.1``, ``Proposition 1``).
Anywhere in the file, ```lab/x.py:name``` / ```lab/x.py:Class.attr``` must be defined in that file
(read with ``ast``, nothing is imported), a backticked repository path must exist, and
```NB.ipynb` § "heading"`` must name a notebook with a markdown heading of exactly that text.
The paper's items are hard-coded below (from its text), so the test needs no copy of the paper.
"""

import ast
import json
import re
from functools import lru_cache
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
MAP = ROOT / "docs" / "PAPER_MAP.md"

# Every numbered item of the paper (main text and appendix). Equations: the labels (1)-(9);
# Fig. 1 is the teaser, whose caption the text has without a number.
EQUATIONS = tuple(f"Eq. {i}" for i in range(1, 10))
FIGURES = ("Fig. 1", "Fig. 2", "Fig. A.1", "Fig. A.2", "Fig. A.3", "Fig. B.1")
TABLES = tuple(f"Table {i}" for i in range(1, 6)) + tuple(f"Table B.{i}" for i in range(1, 5))
SECTIONS = ("Sec. 1", "Sec. 2", "Sec. 3", "Sec. 3.1", "Sec. 3.2", "Sec. 3.3", "Sec. 4", "Sec. 4.1", "Sec. 4.2",
            "Sec. 4.3", "Sec. 4.4", "Sec. 4.4.1", "Sec. 4.4.2", "Sec. 4.4.3", "Sec. 5",
            "App. A", "App. A.1", "App. A.2", "App. B", "App. B.1", "App. B.2")
STATEMENTS = ("Proposition 1",)
PAPER_ITEMS = EQUATIONS + FIGURES + TABLES + SECTIONS + STATEMENTS

COLUMNS = ("Paper", "Code", "Notebook", "Notes")
LABEL = re.compile(r"(?:(?:Eq\.|Fig\.|Table|Sec\.|Proposition) (?:[AB]\.)?\d+(?:\.\d+)*|App\. [AB](?:\.\d+)?)(?![\w.])")
SPAN = re.compile(r"`([^`\n]+)`")
CODE_REF = re.compile(r"(lab/[\w/]+\.py):([A-Za-z_]\w*(?:\.[A-Za-z_]\w*)*)")
PATH = re.compile(r"[\w.-]+(?:/[\w.-]+)+/?")
# `NB.ipynb` § "heading": the heading ends at the quote that closes the cell or precedes a <br>
NB_REF = re.compile(r'`([^`\n]+\.ipynb)`(?:\s*§\s*"(.*?)"(?=\s*(?:<br>|$)))?')
HEADING = re.compile(r"^#{1,6}\s+(.+?)\s*$")
ANCHOR = re.compile(r"\]\(#([^)\s]+)\)")


def _cells(line: str) -> list[str]:
    """A Markdown table row -> its cells, split at unescaped pipes, ``\\|`` read as ``|``."""
    parts = re.split(r"(?<!\\)\|", line.strip())
    if parts and not parts[0].strip():
        parts = parts[1:]
    if parts and not parts[-1].strip():
        parts = parts[:-1]
    return [p.strip().replace("\\|", "|") for p in parts]


def map_rows(text: str) -> list[tuple[int, list[str]]]:
    """(line number, cells) of every body row of the tables whose header starts with ``| Paper |``."""
    rows, header, lines = [], None, text.splitlines()
    for n, line in enumerate(lines, 1):
        if not line.lstrip().startswith("|"):
            header = None
            continue
        cells = _cells(line)
        if header is None:
            header = cells
        elif all(re.fullmatch(r":?-{3,}:?", c) for c in cells):
            continue
        elif header[:1] == ["Paper"]:
            rows.append((n, cells))
    return rows


@lru_cache(maxsize=None)
def _module(path: Path) -> ast.Module:
    return ast.parse(path.read_text(encoding="utf-8"), filename=str(path))


def _names(body: list[ast.stmt]) -> dict[str, ast.AST]:
    """Names a module or class body defines: def, class, assignments (also under if / try)."""
    out: dict[str, ast.AST] = {}
    for node in body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            out[node.name] = node
        elif isinstance(node, ast.Assign):
            out.update({t.id: node for t in node.targets if isinstance(t, ast.Name)})
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            out[node.target.id] = node
        elif isinstance(node, (ast.If, ast.Try)):
            for block in (node.body, node.orelse, getattr(node, "finalbody", []),
                          *[h.body for h in getattr(node, "handlers", [])]):
                out.update(_names(block))
    return out


def code_problem(path: str, dotted: str, root: Path = ROOT) -> str | None:
    """Why ``path:dotted`` does not resolve, or None if it names a definition in that file."""
    file = root / path
    if not file.is_file():
        return f"{path}: no such file"
    body, where = _module(file).body, path
    for part in dotted.split("."):
        node = _names(body).get(part)
        if node is None:
            return f"{path}:{dotted}: {where} defines no {part!r}"
        body, where = getattr(node, "body", None), f"{where}:{part}"
        if not isinstance(node, ast.ClassDef):
            body = None
        if body is None and part != dotted.split(".")[-1]:
            return f"{path}:{dotted}: {part!r} is not a class, it has no attributes"
    return None


@lru_cache(maxsize=None)
def notebook_headings(path: Path) -> frozenset[str]:
    """The text of every markdown heading of a notebook (outside fenced code)."""
    out = set()
    for cell in json.loads(path.read_text(encoding="utf-8"))["cells"]:
        if cell["cell_type"] != "markdown":
            continue
        src = cell["source"] if isinstance(cell["source"], str) else "".join(cell["source"])
        fenced = False
        for line in src.splitlines():
            if line.lstrip().startswith("```"):
                fenced = not fenced
            elif not fenced and (m := HEADING.match(line)):
                out.add(m.group(1))
    return frozenset(out)


def slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces to hyphens."""
    return re.sub(r"[^\w\- ]", "", heading.lower()).replace(" ", "-")


def reference_problems(text: str, root: Path = ROOT) -> list[str]:
    """Everything in ``text`` (a paper map) that does not resolve, one line per problem."""
    problems = []
    for n, line in enumerate(text.splitlines(), 1):
        cells = _cells(line) if line.lstrip().startswith("|") else [line]
        for cell in cells:
            for span in SPAN.findall(cell):
                if "<" in span:  # a template such as `lab/<file>.py:<name>`
                    continue
                if m := CODE_REF.fullmatch(span):
                    if p := code_problem(m.group(1), m.group(2), root):
                        problems.append(f"line {n}: {p}")
                elif span.startswith("lab/") and ":" in span:
                    problems.append(f"line {n}: malformed code reference {span!r} (want lab/<file>.py:<name>)")
                elif PATH.fullmatch(span) and not (root / span).exists():
                    problems.append(f"line {n}: {span}: no such path")
            refs = NB_REF.findall(cell)
            if len(cells) > 1 and cell.count("§") != sum(1 for _, h in refs if h):  # table cells only
                problems.append(f"line {n}: a § heading is not written `NB.ipynb` § \"heading\" (or is not "
                                f"followed by <br> or the end of the cell)")
            for name, heading in refs:
                nb = root / "notebooks" / name
                if "<" in name:  # the template `<notebook>.ipynb`
                    continue
                if "/" in name or not nb.is_file():
                    problems.append(f"line {n}: notebooks/{name}: no such notebook")
                elif heading and heading not in notebook_headings(nb):
                    problems.append(f"line {n}: {name} has no markdown heading {heading!r}")
    slugs = {slug(m.group(1)) for line in text.splitlines() if (m := HEADING.match(line))}
    for n, line in enumerate(text.splitlines(), 1):
        problems += [f"line {n}: no heading for the link #{a}" for a in ANCHOR.findall(line) if a not in slugs]
    return problems


def row_problems(rows: list[tuple[int, list[str]]]) -> list[str]:
    """Rows with the wrong number of cells, an empty cell, or a first cell that is no paper item."""
    problems = []
    for n, cells in rows:
        if len(cells) != len(COLUMNS):
            problems.append(f"line {n}: {len(cells)} cells, want {len(COLUMNS)} {COLUMNS} (an unescaped |?)")
            continue
        if not all(cells):
            problems.append(f"line {n}: an empty cell (write — for nothing)")
        m = LABEL.match(cells[0].replace("*", ""))
        if m is None:
            problems.append(f"line {n}: the row does not start with a paper item: {cells[0][:40]!r}")
        elif m.group(0) not in PAPER_ITEMS:
            problems.append(f"line {n}: {m.group(0)!r} is not an item of the paper")
    return problems


def missing_items(rows: list[tuple[int, list[str]]]) -> list[str]:
    """The paper's items that no row's first cell names."""
    have = {m.group(0) for _, cells in rows if cells and (m := LABEL.match(cells[0].replace("*", "")))}
    return [item for item in PAPER_ITEMS if item not in have]


@pytest.fixture(scope="module")
def text() -> str:
    return MAP.read_text(encoding="utf-8")


def test_references_resolve(text):
    problems = reference_problems(text)
    assert not problems, "docs/PAPER_MAP.md:\n" + "\n".join(problems)


def test_rows_are_well_formed(text):
    rows = map_rows(text)
    assert len(rows) >= len(PAPER_ITEMS) - 4, f"only {len(rows)} rows parsed"
    problems = row_problems(rows)
    assert not problems, "docs/PAPER_MAP.md:\n" + "\n".join(problems)


def test_every_item_of_the_paper_has_a_row(text):
    assert missing_items(map_rows(text)) == []


def test_every_row_points_somewhere(text):
    """A row names code or a notebook section, unless its notes say why there is none."""
    for n, (_paper, code, notebook, notes) in map_rows(text):
        if code == "—" and notebook == "—":
            assert re.search(r"[Nn]ot (implemented|reproduced)|[Pp]arent section|Motivation", notes), f"line {n}"


BROKEN = """\
Intro: see [the table](#no-such-heading) and `lab/losses/kl.py:charbonnier`.

## Sec. 3.3 · Training loss

| Paper | Code | Notebook | Notes |
| --- | --- | --- | --- |
| Eq. 5 | `lab/losses/kl.py:charbonier_typo` | `04_charbonnier_kl.ipynb` § "0 · Computing $\\Psi$ stably" | ok |
| Eq. 7 | `lab/losses/kl.py:kl_loss.mode` | `04_charbonnier_kl.ipynb` § "9 · A section nobody wrote" | — |
| Eq. 10 | `lab/nope.py:anything` | `99_missing.ipynb` § "1 · Anything" | — |
| Fig. 2 | `lab/models/vrnn.py:TwoStreamVRNN.no_such_method` | `05_train_vrnn.ipynb` § "The α-residual" | — |
| Sec. 3.2 | `lab/models/vrnn.py:VRNNConfig.alpha` | see § "2 · The architecture" | — |
| Table 2 | `lab/nothing/here.md` | — | a | extra |
"""


def test_the_checker_catches_broken_references():
    problems = "\n".join(reference_problems(BROKEN))
    assert "defines no 'charbonier_typo'" in problems
    assert "'kl_loss' is not a class" in problems
    assert "lab/nope.py: no such file" in problems
    assert "defines no 'no_such_method'" in problems
    assert "has no markdown heading '9 · A section nobody wrote'" in problems
    assert "notebooks/99_missing.ipynb: no such notebook" in problems
    assert "lab/nothing/here.md: no such path" in problems
    assert "a § heading is not written" in problems
    assert "no heading for the link #no-such-heading" in problems
    # what is right in the same text is not reported
    for fine in ("'charbonnier'", "Computing", "VRNNConfig.alpha", "The α-residual"):
        assert fine not in problems, fine

    rows = map_rows(BROKEN)
    assert [cells[0] for _, cells in rows] == ["Eq. 5", "Eq. 7", "Eq. 10", "Fig. 2", "Sec. 3.2", "Table 2"]
    bad_rows = "\n".join(row_problems(rows))
    assert "'Eq. 10' is not an item of the paper" in bad_rows
    assert "5 cells" in bad_rows
    missing = missing_items(rows)
    assert "Eq. 1" in missing and "Table B.4" in missing and "Eq. 5" not in missing


def test_code_references_support_methods_fields_and_constants():
    assert code_problem("lab/losses/kl.py", "charbonnier") is None  # function
    assert code_problem("lab/losses/kl.py", "KL_MODES") is None  # module constant
    assert code_problem("lab/motion/canonical.py", "CanonicalFrame.invert") is None  # method
    assert code_problem("lab/models/vrnn.py", "VRNNConfig.posterior_sees_next") is None  # dataclass field
    assert code_problem("lab/motion/canonical.py", "CanonicalFrame.nope") is not None
    assert code_problem("lab/losses/kl.py", "kl_loss.mode") is not None
    assert code_problem("lab/losses/kl.py", "torch") is not None  # imported, not defined there


def test_labels_do_not_match_a_prefix_of_a_longer_number():
    assert LABEL.match("Sec. 4.4.1 Motion frequency").group(0) == "Sec. 4.4.1"
    assert LABEL.match("Table B.2 SO").group(0) == "Table B.2"
    assert LABEL.match("App. A.1 Details").group(0) == "App. A.1"
    assert LABEL.match("Eq. 10").group(0) == "Eq. 10"
    assert LABEL.match("Sec. 3.3. loss") is None
