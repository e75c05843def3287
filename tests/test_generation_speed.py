"""benchmarks/generation_speed.py runs end to end: every generation loop, the
matmuls-alone ceiling row, the loops alone, each batch's ratios to the reference, the time outside
the loop with the bound it sets, and the 10-minute floor. The
speed figures themselves are not asserted (a shared machine moves them); the rows' arithmetic is."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "benchmarks" / "generation_speed.py"

pytestmark = [pytest.mark.slow, pytest.mark.full]


def test_generation_speed_benchmark_prints_every_loop_the_ceiling_and_the_floor():
    out = subprocess.run([sys.executable, str(SCRIPT), "--batches", "1,32", "--threads", "1", "--repeats", "1"],
                         capture_output=True, text=True, cwd=ROOT, timeout=900)
    assert out.returncode == 0, out.stderr[-3000:]
    text = out.stdout
    useful, executed = map(float, re.search(r"useful ([\d.]+) M .* executed ([\d.]+) M", text).groups())
    assert 0 < useful < executed
    rows = {}
    for loop in ("reference", "compiled", "matmuls alone (torch)"):
        row = re.search(rf"^\| 1 \| ([\d.]+) \| {re.escape(loop)} \| 32 \| (\d+) \| "
                        r"(\d+)-(\d+) \| ([\d.]+)% \| (\d+) \|$", text, re.M)
        assert row, f"no {loop!r} row in:\n{text}"
        peak, med, lo, hi, frac, alone = (float(v) for v in row.groups())
        assert lo <= med <= hi
        if loop == "matmuls alone (torch)":
            assert alone == med  # nothing outside its loop
        else:
            assert alone > med  # the loop alone is part of the rollout
        assert frac == pytest.approx(100 * med * executed * 1e6 / (peak * 1e9), rel=0.02, abs=0.01)
        rows[loop] = med
    ratio = re.search(r"1 thread\(s\), batch 32: matmuls alone ([\d.]+)x the reference; "
                      r"the fastest loop \((.+)\) ([\d.]+)x; "
                      r"outside the loop ([\d.]+) us a frame, .* would run ([\d.]+)x the reference", text)
    assert ratio, text
    assert float(ratio[1]) == pytest.approx(rows["matmuls alone (torch)"] / rows["reference"], rel=0.02)
    fastest = max((v, k) for k, v in rows.items() if k != "matmuls alone (torch)")
    assert ratio[2] == fastest[1] and float(ratio[3]) == pytest.approx(fastest[0] / rows["reference"], rel=0.02)
    outside = float(ratio[4]) * 1e-6
    assert 0 < outside < 1 / rows["reference"]
    bound = 1 / (outside + 1 / rows["matmuls alone (torch)"])
    assert float(ratio[5]) == pytest.approx(bound / rows["reference"], rel=0.03)
    assert float(ratio[5]) < float(ratio[1])  # the time outside the loop only lowers the ceiling
    floor = re.search(r"^10 min at batch 1 \(18000 frames\): time floor ([\d.]+) s .* fastest measured: the (.+) loop",
                      text, re.M)
    assert floor, text
    assert float(floor[1]) == pytest.approx(18000 * executed * 1e6 / (peak * 1e9), rel=0.02, abs=1e-3)
    assert floor[2] != "matmuls alone (torch)"  # the fastest *loop*: the ceiling row is not one
