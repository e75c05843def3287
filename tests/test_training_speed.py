"""benchmarks/training_speed.py runs end to end: the lab before issue 16 (unpacked from git),
today's reference and fast paths, interleaved, and the loss-curve comparison (issue 16, item 1).
The speed figures themselves are not asserted (a shared machine moves them); the script's
output is checked for every variant and section."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "benchmarks" / "training_speed.py"


@pytest.mark.full
def test_training_speed_benchmark_prints_every_variant_and_the_loss_curve():
    sys.path.insert(0, str(SCRIPT.parent))
    try:
        from training_speed import BASELINE
    finally:
        sys.path.remove(str(SCRIPT.parent))
    known = subprocess.run(["git", "-C", str(ROOT), "cat-file", "-e", f"{BASELINE}^{{commit}}"], capture_output=True)
    if known.returncode:
        pytest.skip(f"this checkout does not hold the baseline commit {BASELINE} (a shallow clone?)")
    out = subprocess.run([sys.executable, str(SCRIPT), "--rounds", "1", "--chunk", "2", "--curve-steps", "4"],
                         capture_output=True, text=True, cwd=ROOT, timeout=900)
    assert out.returncode == 0, out.stderr[-3000:]
    text = out.stdout
    for name in ("old", "reference", "fast"):
        row = re.search(rf"^{name}\s+([\d.]+)\s+[\d.]+-[\d.]+\s+([\d.]+)\s+([\d.]+)x$", text, re.M)
        assert row, f"no {name} row in:\n{text}"
        ms, steps_per_s = float(row[1]), float(row[2])
        assert ms > 0 and steps_per_s == pytest.approx(1e3 / ms, rel=0.02)
    assert re.search(r"^old\s.*\s1\.00x$", text, re.M)
    assert "fast vs old, round by round" in text
    # the same seed: old and fast start on the same loss, to float32 rounding
    first = re.search(r"first 10 steps ([\d.e+-]+)", text)
    assert first and float(first[1]) < 1e-4, text
