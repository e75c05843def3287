"""Sync and re-execute the course notebooks in place: ``python -m lab.notebooks [NAMES]``.

Every notebook ``notebooks/NAME.ipynb`` is paired (jupytext) with ``notebooks/NAME.py``, its
cells as a percent-format Python script: ``# %%`` starts a code cell, ``# %% [markdown]`` a
markdown cell, and the header line carries the cell's metadata (``tags=["exercise"]``,
``exercise="07.1"``, ``quotes=[...]``). Either file may be edited: in JupyterLab (where jupytext
saves both) or the script in any editor. Instructors run this (``make notebooks``) after
changing a notebook or ``lab``:

1. **sync**: where a pair's cells disagree, the file modified last is the source and the other
   is rewritten from it (the notebook keeps the outputs of the cells the script did not change);
2. **execute** each notebook top to bottom, in place, its run metadata stripped;
3. rewrite the script, so it is never older than its notebook (JupyterLab's jupytext refuses to
   open a pair whose script is older and differs).

``--sync`` stops after step 1; ``--check`` changes nothing and exits 1 where a pair disagrees
(a test runs it). nbval then checks the stored outputs in CI.
"""

from __future__ import annotations

import argparse
import difflib
import hashlib
import json
import pathlib
import queue
import re
import sys
import time
from dataclasses import dataclass

from .utils import atomic_path

NOTEBOOKS_DIR = pathlib.Path(__file__).resolve().parents[1] / "notebooks"
PAIR_FORMAT = "py:percent"  # the text half of each notebook's jupytext pair (notebook metadata says so too)


def pair_path(notebook: str | pathlib.Path) -> pathlib.Path:
    """The script paired with ``notebook`` (``NAME.ipynb`` -> ``NAME.py``)."""
    return pathlib.Path(notebook).with_suffix(".py")


def pair_text(nb) -> str:
    """The percent-format script of notebook ``nb`` (an nbformat node), as jupytext writes it."""
    import jupytext

    return jupytext.writes(nb, fmt=PAIR_FORMAT)


def _read_notebook(path: pathlib.Path):
    import nbformat

    try:
        return nbformat.read(path, as_version=4)
    except Exception as err:  # a person's edit broke the JSON: name the file, not nbformat's stack
        raise ValueError(f"{path}: not a readable notebook ({type(err).__name__}: {err})") from None


def pair_difference(notebook: str | pathlib.Path) -> str | None:
    """None where ``notebook``'s script holds exactly its cells (``pair_text``); else what
    differs, for a person: the missing file, or the first lines that differ (a unified diff)."""

    notebook = pathlib.Path(notebook)
    script = pair_path(notebook)
    if not script.exists():
        return f"{script.name} is missing (python -m lab.notebooks --sync {notebook.name} writes it)"
    want, have = pair_text(_read_notebook(notebook)), script.read_text(encoding="utf-8")
    if want == have:
        return None
    diff = difflib.unified_diff(have.splitlines(), want.splitlines(), script.name, f"{notebook.name} as a script",
                                lineterm="", n=1)
    return "\n".join(list(diff)[:14])


def sync_pair(notebook: str | pathlib.Path) -> str:
    """Make ``notebook`` and its script hold the same cells; returns what was done, in words.

    Where they already agree nothing is written. Otherwise the file modified last is the source:
    a newer script rewrites the notebook's cells (jupytext's ``combine_inputs_with_outputs``:
    cells it did not change keep their outputs and ids; a changed code cell's outputs are stale
    until the notebook is executed), a newer notebook rewrites the script. Both writes are atomic.
    A missing script is written from the notebook.
    """
    import jupytext
    import nbformat
    from jupytext.combine import combine_inputs_with_outputs

    notebook = pathlib.Path(notebook)
    script = pair_path(notebook)
    if pair_difference(notebook) is None:
        return f"{notebook.name}: in sync"
    if script.exists() and script.stat().st_mtime > notebook.stat().st_mtime:
        try:
            cells = jupytext.read(script, fmt=PAIR_FORMAT)
        except Exception as err:
            raise ValueError(f"{script}: not a readable percent-format script ({type(err).__name__}: {err})") from None
        nb = combine_inputs_with_outputs(cells, _read_notebook(notebook), fmt=PAIR_FORMAT)
        with atomic_path(notebook) as tmp:
            nbformat.write(nb, tmp)
        _write_script(notebook, nb)  # jupytext's own spelling of what was read (an edit may not be)
        return f"{notebook.name}: cells taken from {script.name} (modified last)"
    _write_script(notebook, _read_notebook(notebook))
    return f"{script.name}: written from {notebook.name} (modified last)"


def _write_script(notebook: pathlib.Path, nb) -> None:
    with atomic_path(pair_path(notebook)) as tmp:
        tmp.write_text(pair_text(nb), encoding="utf-8")


def strip_run_metadata(nb) -> None:
    """Drop what only says when and where a run happened, so that re-executing an unchanged
    notebook rewrites only the outputs that really change: each cell's ``metadata.execution``
    (nbclient's timestamps) and the kernel's version details in ``metadata.language_info``;
    consecutive pieces of one stream merged; widget ids renumbered (``_renumber_widgets``)."""
    for cell in nb.cells:
        cell.metadata.pop("execution", None)
        if cell.get("outputs"):
            cell.outputs = _merged_streams(cell.outputs)
    if "language_info" in nb.metadata:
        nb.metadata["language_info"] = {"name": nb.metadata["language_info"].get("name", "python")}
    _renumber_widgets(nb)


def _merged_streams(outputs: list) -> list:
    """Consecutive stdout (or stderr) outputs as one: where a print's text is cut in two depends
    on when the kernel flushed, not on what was printed (nbval compares them merged, too)."""
    merged = []
    for out in outputs:
        last = merged[-1] if merged else None
        if out.get("output_type") == "stream" and last is not None and last.get("output_type") == "stream" \
                and last.get("name") == out.get("name"):
            last["text"] = "".join(last["text"]) + "".join(out["text"])
        else:
            merged.append(out)
    return merged


def _renumber_widgets(nb) -> None:
    """Widget model ids are random uuids, new at every run: rename each saved widget model to a
    stable id (numbered breadth first from the references in the outputs), everywhere it is
    referenced, and save the state in that order, so that an unchanged widget rewrites nothing."""

    import nbformat

    state = nb.metadata.get("widgets", {}).get("application/vnd.jupyter.widget-state+json", {}).get("state")
    if not state:
        return
    uuid = re.compile(r"[0-9a-f]{32}")
    # breadth first from the outputs' references, each widget's own in its sorted keys' order:
    # an order that depends on the widgets, not on the random ids nor the order they were saved in
    queue, order = uuid.findall(json.dumps([c.get("outputs", []) for c in nb.cells])), {}
    while queue:
        i = queue.pop(0)
        if i in state and i not in order:
            order[i] = None
            queue += uuid.findall(json.dumps(state[i], sort_keys=True))
    order = list(order) + sorted((i for i in state if i not in order),  # unreferenced: by content
                                 key=lambda i: uuid.sub("", json.dumps(state[i], sort_keys=True)))
    new = {old: hashlib.md5(f"widget {n}".encode()).hexdigest() for n, old in enumerate(order)}
    pattern = re.compile("|".join(map(re.escape, new)))
    renamed = json.loads(pattern.sub(lambda m: new[m[0]], nbformat.writes(nb)))
    saved = renamed["metadata"]["widgets"]["application/vnd.jupyter.widget-state+json"]
    saved["state"] = {new[old]: saved["state"][new[old]] for old in order}  # in the stable order, too
    nb.cells = nbformat.from_dict(renamed["cells"])
    nb.metadata = nbformat.from_dict(renamed["metadata"])


# a header's time line: a student's time, then the measured time to execute the notebook
TIME_LINE = re.compile(r"\*\*Time\.\*\* about (\d+) min on a 2-core laptop "
                       r"\(executing the notebook: (\d+) s, measured\)\.")


@dataclass(frozen=True)
class CourseEntry:
    """One notebook of the course as its header describes it."""

    name: str  # the file name, 03_elbo.ipynb
    title: str  # its title without the number, "The sequence ELBO (...)"
    minutes: int  # a student's time, the header's estimate
    execute_s: int  # executing it top to bottom, measured
    prerequisites: str  # the header's prerequisites line


def course_map(notebooks_dir: str | pathlib.Path = NOTEBOOKS_DIR) -> list[CourseEntry]:
    """Every notebook in course order (file-name order) with its title, time and prerequisites,
    read from its header (the markdown cell tagged ``header``: tests/meta keeps every notebook's)."""
    entries = []
    for path in sorted(pathlib.Path(notebooks_dir).glob("*.ipynb")):
        cells = _read_notebook(path).cells
        title = cells[0].source.splitlines()[0].lstrip("# ").split(" · ", 1)[-1]
        head = cells[1].source
        if not (m := TIME_LINE.search(head)):
            raise ValueError(f"{path.name}: the header has no measured time line")
        pre = next((ln.split("**Prerequisites.**", 1)[1].strip() for ln in head.splitlines()
                    if ln.startswith("**Prerequisites.**")), "")
        entries.append(CourseEntry(path.name, title, int(m.group(1)), int(m.group(2)), pre))
    return entries


def course_map_markdown(notebooks_dir: str | pathlib.Path = NOTEBOOKS_DIR) -> str:
    """The course map as a Markdown table, with the totals (notebook 00 shows it)."""
    entries = course_map(notebooks_dir)
    rows = ["| notebook | what | prerequisites | your time | executing it |", "| --- | --- | --- | --- | --- |"]
    rows += [f"| `{e.name}` | {e.title} | {e.prerequisites} | ~{e.minutes} min | {e.execute_s} s |"
             for e in entries]
    minutes, seconds = sum(e.minutes for e in entries), sum(e.execute_s for e in entries)
    rows.append(f"| **all {len(entries)}** | | | **~{minutes / 60:.1f} h** | **{seconds / 60:.0f} min** |")
    return "\n".join(rows)


POLL_SLICE_S = 1.0


def poll_in_slices(channel, slice_s: float = POLL_SLICE_S) -> None:
    """Make ``channel.get_msg(timeout=T)`` wait in polls of at most ``slice_s`` seconds until T.

    nbclient waits for a cell's reply with one poll of the cell's whole time limit. That poll can
    miss the reply's wake-up (seen with notebook 08: the kernel idle with its reply sent, nbclient
    asleep until the limit was up, then reading the reply at once). A fresh poll sees a message
    that is already there, so polling in slices costs at most ``slice_s`` per missed wake-up;
    Empty still comes at T.
    """
    get = channel.get_msg

    async def get_msg(timeout: float | None = None, **kw):
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            left = None if deadline is None else deadline - time.monotonic()
            step = slice_s if left is None else max(0.0, min(slice_s, left))
            try:
                return await get(timeout=step, **kw)
            except queue.Empty:
                if left is not None and left <= slice_s:
                    raise

    channel.get_msg = get_msg


def execute(path: pathlib.Path, timeout: int = 900) -> float:
    """Execute one notebook in place in the current environment (its run metadata stripped,
    ``strip_run_metadata``); returns seconds taken."""
    import nbformat
    from nbclient import NotebookClient

    class Client(NotebookClient):
        async def async_start_new_kernel_client(self):
            kc = await super().async_start_new_kernel_client()
            poll_in_slices(kc.shell_channel)
            return kc

    nb = _read_notebook(path)
    start = time.perf_counter()
    Client(nb, timeout=timeout, kernel_name="python3", resources={"metadata": {"path": str(path.parent)}}).execute()
    strip_run_metadata(nb)
    with atomic_path(path) as tmp:  # an interrupted run keeps the committed notebook intact
        nbformat.write(nb, tmp)
    return time.perf_counter() - start


def nearest_heading(cells, position: int) -> str | None:
    """The last markdown heading (``#`` line) at or above cell ``position``, or None."""
    for cell in reversed(cells[: position + 1]):
        if cell.get("cell_type") == "markdown":
            heads = [ln.strip() for ln in cell.get("source", "").splitlines() if ln.lstrip().startswith("#")]
            if heads:
                return heads[-1]
    return None


def describe_cell(path: str | pathlib.Path, cells, cell) -> str:
    """Where a (failing) cell is, for a person: its position in the file counting markdown cells
    (0-based, as the issues count), the nearest heading above it, and
    the command that re-executes the notebook so its stored outputs are fresh."""
    path = pathlib.Path(path)
    pos = next((i for i, c in enumerate(cells) if c is cell), None)
    if pos is None:  # a copy: match by source
        pos = next((i for i, c in enumerate(cells) if c.get("source") == cell.get("source")), -1)
    heading = nearest_heading(cells, pos) if pos >= 0 else None
    lines = [f"{path.name}: cell [{pos}] of {len(cells)} (0-based, markdown cells counted)"
             + (f", under the heading {heading!r}" if heading else "")]
    first = next((ln for ln in cell.get("source", "").splitlines() if ln.strip()), "")
    if first:
        lines.append(f"the cell starts: {first[:100]}")
    lines.append("if the change in lab/ is intended, refresh the stored outputs with:")
    lines.append(f"    python -m lab.notebooks {path.name}")
    lines.append(f"(it syncs {pair_path(path).name}, the notebook's script, first: either file may be edited)")
    return "\n".join(lines)


def _notebook_path(name: str) -> pathlib.Path:
    """A notebook named on the command line: a bare name (``03_elbo``, ``03_elbo.ipynb`` or its
    script ``03_elbo.py``) is in ``notebooks/``; a name with a folder is taken as it is."""
    path = pathlib.Path(name).with_suffix(".ipynb")
    return NOTEBOOKS_DIR / path if path.parent == pathlib.Path(".") else path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("names", nargs="*", help="notebooks: names in notebooks/ or paths (default: all in notebooks/)")
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--sync", action="store_true", help="only sync each notebook with its script")
    mode.add_argument("--check", action="store_true", help="change nothing; exit 1 where a pair disagrees")
    args = parser.parse_args(argv)
    paths = [_notebook_path(n) for n in args.names] or sorted(NOTEBOOKS_DIR.glob("*.ipynb"))
    missing = [p for p in paths if not p.exists()]
    if missing:
        print(f"{missing[0]}: no such notebook", file=sys.stderr)
        return 2
    try:
        if args.check:
            differ = [(p, d) for p in paths if (d := pair_difference(p)) is not None]
            for p, d in differ:
                print(f"{p.name} and {pair_path(p).name} disagree:\n{d}\n", file=sys.stderr)
            print(f"{len(paths) - len(differ)} of {len(paths)} pairs agree")
            return 1 if differ else 0
        for p in paths:
            print(sync_pair(p), flush=True)
        if args.sync:
            return 0
        for p in paths:
            print(f"executing {p.name} ...", flush=True)
            print(f"  done in {execute(p):.0f} s", flush=True)
            _write_script(p, _read_notebook(p))
    except ValueError as err:  # an unreadable notebook or script: its name and the problem
        print(err, file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
