"""Is this machine ready for the course? ``lab.setup_check.check_setup()`` (notebook 00).

Each check is one line a student can act on: the Python version, every package the lab needs at
the version ``constraints.txt`` pins (the tested set), the shipped model loading (its recorded
sha256), and one second of motion generated from a real clip. ``python -m lab.setup_check`` prints
the same and exits 1 when something fails.
"""

from __future__ import annotations

import importlib.metadata
import math
import pathlib
import re
import sys
from dataclasses import dataclass

import torch

from .data import load_sample
from .generate import rollout
from .models import load_pretrained

__all__ = ["Check", "SetupReport", "check_setup", "pinned_versions", "REQUIRED"]

CONSTRAINTS = pathlib.Path(__file__).resolve().parents[1] / "constraints.txt"
# the packages a student's notebooks import (the rest of constraints.txt is what they pull in)
REQUIRED = ("torch", "numpy", "scipy", "matplotlib", "numba", "ipywidgets", "pythreejs", "jupyterlab", "jupytext")
MIN_PYTHON = (3, 11)


@dataclass(frozen=True)
class Check:
    what: str
    ok: bool
    detail: str

    def __str__(self) -> str:
        return f"{'ok  ' if self.ok else 'FAIL'} {self.what}: {self.detail}"


@dataclass(frozen=True, repr=False)
class SetupReport:
    checks: tuple[Check, ...]

    def __repr__(self) -> str:
        return str(self)

    @property
    def ok(self) -> bool:
        return all(c.ok for c in self.checks)

    def __str__(self) -> str:
        verdict = "ready for the course" if self.ok else "NOT ready: fix the FAIL lines (README, Set-up)"
        return "\n".join([*map(str, self.checks), verdict])

    def _repr_markdown_(self) -> str:
        return "\n".join([f"- {'✅' if c.ok else '❌'} **{c.what}**: {c.detail}" for c in self.checks]
                         + ["", f"**{'Ready for the course.' if self.ok else 'Not ready: fix the ❌ lines.'}**"])


def pinned_versions(path: str | pathlib.Path = CONSTRAINTS) -> dict[str, str]:
    """``name -> version`` of every ``name==version`` line of a constraints file (names normalised)."""
    pins = {}
    for line in pathlib.Path(path).read_text(encoding="utf-8").splitlines():
        if m := re.fullmatch(r"([A-Za-z0-9_.-]+)==([^\s#;]+)", line.strip()):
            pins[_normal(m.group(1))] = m.group(2)
    return pins


def _normal(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def _version_check(name: str, pins: dict[str, str]) -> Check:
    try:
        have = importlib.metadata.version(name)
    except importlib.metadata.PackageNotFoundError:
        return Check(name, False, "not installed (make lab installs it)")
    want = pins.get(_normal(name))
    base = have.split("+")[0]  # torch's CPU build is 2.13.0+cpu
    if want is None:
        return Check(name, True, f"{base} (no pin)")
    if base != want:
        return Check(name, False, f"{have} installed, {want} tested (make clean && make lab)")
    return Check(name, True, base)


def check_setup(seconds: float = 1.0, constraints: str | pathlib.Path = CONSTRAINTS) -> SetupReport:
    """Run every check (a few seconds); see the module docstring."""
    new_enough = sys.version_info[:2] >= MIN_PYTHON
    checks = [Check("Python", new_enough, f"{sys.version_info.major}.{sys.version_info.minor}"
                    + ("" if new_enough else f" (the lab needs {MIN_PYTHON[0]}.{MIN_PYTHON[1]})"))]
    pins = pinned_versions(constraints) if pathlib.Path(constraints).is_file() else {}
    checks += [_version_check(name, pins) for name in REQUIRED]
    try:
        model = load_pretrained()
        n = sum(p.numel() for p in model.parameters())
        checks.append(Check("shipped model", True, f"loads ({n / 1000:.0f} k parameters)"))
    except Exception as err:  # a missing or damaged file: say which
        return SetupReport(tuple(checks) + (Check("shipped model", False, f"{type(err).__name__}: {err}"),))
    seed = load_sample("walk")[:1]
    frames = int(round(seconds * seed.fps))
    out = rollout(model, seed, frames, n_samples=1, seed=0)[0]
    finite = bool(torch.isfinite(out.trans).all() and torch.isfinite(out.rot).all())
    height = float(out.trans[:, 2].mean())
    sane = finite and len(out) >= frames and 0.3 < height < 1.5 and math.isfinite(height)
    checks.append(Check("a rollout", sane, f"{out.duration:.0f} s of motion from the walk sample's first frame"
                        + ("" if sane else f" looks wrong (finite: {finite}, mean pelvis height {height:.2f} m)")))
    return SetupReport(tuple(checks))


def main() -> int:
    report = check_setup()
    print(report)
    return 0 if report.ok else 1


if __name__ == "__main__":
    sys.exit(main())
