"""The course map (notebook 00, the README, the site's syllabus) says what the notebooks' headers
say: each notebook's student time and measured execution time (``lab.notebooks.course_map``)."""

import json
import re
from pathlib import Path

from lab.notebooks import course_map, course_map_markdown

ROOT = Path(__file__).resolve().parents[2]
ROW = re.compile(r"^\| `(\d\d[a-z]?_\w+\.ipynb)` \| .* \| (\d+) min \| (\d+) s \|$")
TOTAL = re.compile(r"^\| \*\*all \w+\*\* \| \| \*\*about (\d+\.\d) hours\*\* \| \*\*(\d+) min\*\* \|$")


def test_every_notebook_is_on_the_map_in_order():
    names = [e.name for e in course_map()]
    assert names == sorted(p.name for p in (ROOT / "notebooks").glob("*.ipynb"))
    assert names[0] == "00_start_here.ipynb" and names.index("02b_motion_corpus.ipynb") == 3


def test_readme_course_table_matches_the_headers():
    lines = (ROOT / "README.md").read_text(encoding="utf-8").splitlines()
    rows = {m.group(1): (int(m.group(2)), int(m.group(3))) for ln in lines if (m := ROW.match(ln))}
    entries = course_map()
    assert rows == {e.name: (e.minutes, e.execute_s) for e in entries}, "README's course table != the headers"
    totals = [m for ln in lines if (m := TOTAL.match(ln))]
    assert len(totals) == 1, "the README's course table has no total row"
    hours, minutes = float(totals[0].group(1)), int(totals[0].group(2))
    assert hours == round(sum(e.minutes for e in entries) / 60, 1)
    assert minutes == round(sum(e.execute_s for e in entries) / 60)


def test_notebook_00_shows_the_map_of_the_headers():
    cells = json.loads((ROOT / "notebooks" / "00_start_here.ipynb").read_text())["cells"]
    shown = ["".join(o["data"]["text/markdown"]) for c in cells if c["cell_type"] == "code"
             for o in c.get("outputs", []) if "text/markdown" in o.get("data", {})]
    assert course_map_markdown() in shown, "re-execute notebook 00 (python -m lab.notebooks 00_start_here)"
