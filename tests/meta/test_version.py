"""One version, stated three times: pyproject.toml, lab.__version__ and the top CHANGELOG entry."""

import re
import tomllib
from pathlib import Path

import lab

ROOT = Path(__file__).resolve().parents[2]


def test_version_is_the_same_everywhere():
    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    top = re.search(r"^## (\d+\.\d+\.\d+)\b", (ROOT / "CHANGELOG.md").read_text(), re.M)
    assert top, "CHANGELOG.md has no '## X.Y.Z' entry"
    assert pyproject == lab.__version__ == top.group(1)


def test_make_offers_the_cpu_torch_build_and_keeps_the_default():
    import subprocess

    def commands(*args):
        r = subprocess.run(["make", "-n", "-B", "venv", *args], cwd=ROOT, capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
        return r.stdout

    cpu = commands("TORCH=cpu")
    assert "--index-url https://download.pytorch.org/whl/cpu torch" in cpu and "--no-deps" in cpu
    assert cpu.index("whl/cpu") < cpu.index('-e ".[lab,dev,site]"')  # torch first, then the rest with the pins
    assert "index-url" not in commands()
