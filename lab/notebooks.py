"""Re-execute the course notebooks in place, top to bottom: ``python -m lab.notebooks [NAMES]``.

Instructors run this (``make notebooks``) after changing ``lab`` so the committed notebooks
carry fresh outputs; nbval then checks those outputs in CI.
"""

from __future__ import annotations

import argparse
import pathlib
import sys
import time

NOTEBOOKS_DIR = pathlib.Path(__file__).resolve().parents[1] / "notebooks"


def execute(path: pathlib.Path, timeout: int = 900) -> float:
    """Execute one notebook in place in the current environment; returns seconds taken."""
    import nbformat
    from nbclient import NotebookClient

    nb = nbformat.read(path, as_version=4)
    start = time.perf_counter()
    NotebookClient(nb, timeout=timeout, kernel_name="python3",
                   resources={"metadata": {"path": str(path.parent)}}).execute()
    from .utils import atomic_path

    with atomic_path(path) as tmp:  # an interrupted run keeps the committed notebook intact
        nbformat.write(nb, tmp)
    return time.perf_counter() - start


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
