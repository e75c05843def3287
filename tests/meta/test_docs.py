"""The README is a course's front page, at most 200 lines, and every relative link in it and in
docs/ resolves (a file that exists, a heading that exists); every repository path the README and
docs/ name in backticks exists (docs/history/ is a record and may name what has gone)."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
README_MAX_LINES = 200
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
LINK = re.compile(r"(?<!!)\[[^\]\n]*\]\(([^)\s]+)\)")
SPAN = re.compile(r"`([^`\n]+)`")
TRACKED_TOP = ("lab/", "docs/", "notebooks/", "tests/", "benchmarks/", "data_samples/", "results/", "scripts/", ".ci/")
HEADING = re.compile(r"^#{1,6}\s+(.+?)\s*$")


def slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces to hyphens."""
    return re.sub(r"[^\w\- ]", "", heading.lower()).replace(" ", "-")


def anchors(path: Path) -> set[str]:
    fenced, out = False, set()
    for line in path.read_text(encoding="utf-8").splitlines():
        if line.lstrip().startswith("```"):
            fenced = not fenced
        elif not fenced and (m := HEADING.match(line)):
            out.add(slug(m.group(1).replace("`", "")))
    return out


def link_problems(page: Path, root: Path = ROOT) -> list[str]:
    """Relative links of ``page`` that point at nothing: a missing file or a missing heading."""
    problems, text = [], page.read_text(encoding="utf-8")
    for n, line in enumerate(text.splitlines(), 1):
        for target in LINK.findall(line):
            if re.match(r"[a-z]+:", target):  # https:, mailto:
                continue
            path, _, anchor = target.partition("#")
            file = (page.parent / path).resolve() if path else page
            if not file.exists():
                problems.append(f"{page.relative_to(root)}:{n}: {target}: no such file")
            elif anchor and file.suffix == ".md" and anchor not in anchors(file):
                problems.append(f"{page.relative_to(root)}:{n}: {target}: no heading #{anchor}")
    return problems


def path_problems(page: Path, root: Path = ROOT) -> list[str]:
    """Backticked repository paths of ``page`` (``lab/...``, ``docs/...``) that do not exist."""
    problems = []
    for n, line in enumerate(page.read_text(encoding="utf-8").splitlines(), 1):
        for span in SPAN.findall(line):
            path = span.split(":")[0].split("::")[0]
            if not path.startswith(TRACKED_TOP) or re.search(r"[<>*{} ]|NAME|\.\.\.", path):
                continue
            if not (root / path).exists():
                problems.append(f"{page.relative_to(root)}:{n}: {path}: no such path")
    return problems


def test_readme_is_short():
    lines = (ROOT / "README.md").read_text(encoding="utf-8").splitlines()
    assert len(lines) <= README_MAX_LINES, f"README.md has {len(lines)} lines; move detail to docs/"


def test_readme_names_the_set_up_the_tiers_and_notebook_00():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    for needed in ("make lab", "make test", "make test-all", "00_start_here.ipynb", "make lab-student", "make site",
                   "LICENSE"):
        assert needed in text, needed


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_resolve(page):
    problems = link_problems(page)
    assert not problems, "\n".join(problems)


# docs/history/ is a record and may name what has gone; PAPER_MAP.md has its own, stricter check
CURRENT = [p for p in PAGES if "history" not in p.parts and p.name != "PAPER_MAP.md"]


@pytest.mark.parametrize("page", CURRENT, ids=lambda p: str(p.relative_to(ROOT)))
def test_named_paths_exist(page):
    problems = path_problems(page)
    assert not problems, "\n".join(problems)


def test_the_checks_catch_broken_links_and_paths(tmp_path):
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "A.md").write_text("# A\n\n## Run times\n")
    page = tmp_path / "README.md"
    page.write_text("[a](docs/A.md) [b](docs/B.md) [c](docs/A.md#run-times) [d](docs/A.md#nope) "
                    "[e](https://example.org/x) ![img](pic.png)\n`lab/nowhere.py` `lab/<file>.py` `docs/A.md`\n")
    problems = "\n".join(link_problems(page, tmp_path))
    assert "docs/B.md: no such file" in problems and "no heading #nope" in problems
    assert "docs/A.md:" not in problems.replace("docs/A.md#nope", "") and "example.org" not in problems
    paths = "\n".join(path_problems(page, tmp_path))
    assert "lab/nowhere.py: no such path" in paths and "<file>" not in paths and "docs/A.md" not in paths


def test_the_licence_is_the_one_pyproject_names():
    assert 'license = "MIT"' in (ROOT / "pyproject.toml").read_text()
    text = (ROOT / "LICENSE").read_text()
    assert text.startswith("MIT License") and "Perpetual Motion Lab contributors" in text
    assert (ROOT / "data_samples" / "NOTICE").is_file() and (ROOT / "data_samples" / "cmu" / "NOTICE").is_file()
