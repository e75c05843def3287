"""Re-execute the course notebooks in place, top to bottom: ``python -m lab.notebooks [NAMES]``.

Instructors run this (``make notebooks``) after changing ``lab`` so the committed notebooks
carry fresh outputs; nbval then checks those outputs in CI.
"""

from __future__ import annotations

import argparse
import pathlib
import queue
import sys
import time

NOTEBOOKS_DIR = pathlib.Path(__file__).resolve().parents[1] / "notebooks"


def strip_run_metadata(nb) -> None:
    """Drop what only says when and where a run happened, so that re-executing an unchanged
    notebook rewrites only the outputs that really change: each cell's ``metadata.execution``
    (nbclient's timestamps) and the kernel's version details in ``metadata.language_info``."""
    for cell in nb.cells:
        cell.metadata.pop("execution", None)
    if "language_info" in nb.metadata:
        nb.metadata["language_info"] = {"name": nb.metadata["language_info"].get("name", "python")}
    _renumber_widgets(nb)


def _renumber_widgets(nb) -> None:
    """Widget model ids are random uuids, new at every run: rename each saved widget model to a
    stable id (by the order its first reference appears in the outputs, then in the saved state),
    everywhere it is referenced, so that an unchanged widget rewrites nothing."""
    import hashlib
    import json
    import re

    import nbformat

    state = nb.metadata.get("widgets", {}).get("application/vnd.jupyter.widget-state+json", {}).get("state")
    if not state:
        return
    text = json.dumps([c.get("outputs", []) for c in nb.cells]) + json.dumps(state)
    order = list(dict.fromkeys(i for i in re.findall(r"[0-9a-f]{32}", text) if i in state))
    order += [i for i in state if i not in order]
    new = {old: hashlib.md5(f"widget {n}".encode()).hexdigest() for n, old in enumerate(order)}
    pattern = re.compile("|".join(map(re.escape, new)))
    renamed = json.loads(pattern.sub(lambda m: new[m[0]], nbformat.writes(nb)))
    nb.cells = nbformat.from_dict(renamed["cells"])
    nb.metadata = nbformat.from_dict(renamed["metadata"])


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

    nb = nbformat.read(path, as_version=4)
    start = time.perf_counter()
    Client(nb, timeout=timeout, kernel_name="python3", resources={"metadata": {"path": str(path.parent)}}).execute()
    strip_run_metadata(nb)
    from .utils import atomic_path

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
    (0-based, as the issues and the notebook generators count), the nearest heading above it, and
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
    lines.append("(or re-run its generator first if you changed the cells: scripts/make_nb_*.py)")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("names", nargs="*", help="notebook file names (default: all in notebooks/)")
    args = parser.parse_args(argv)
    paths = [NOTEBOOKS_DIR / n for n in args.names] or sorted(NOTEBOOKS_DIR.glob("*.ipynb"))
    for p in paths:
        if not p.exists():
            print(f"{p}: no such notebook", file=sys.stderr)
            return 2
        print(f"executing {p.name} ...", flush=True)
        print(f"  done in {execute(p):.0f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
