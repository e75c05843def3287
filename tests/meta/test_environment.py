"""environment.yml (for conda users) must agree with the tested pins in constraints.txt."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]



def _pins():
    pins = {}
    for line in (ROOT / "constraints.txt").read_text().splitlines():
        line = line.split("#")[0].strip()
        if "==" in line:
            name, version = line.split("==")
            pins[name.lower().replace("_", "-")] = version
    return pins


def _env_specs():
    specs = {}
    for line in (ROOT / "environment.yml").read_text().splitlines():
        m = re.match(r"^\s*-\s*([A-Za-z0-9_.\-]+)\s*(==|=)\s*([^\s#]+)", line)
        if m:
            specs[m.group(1).lower().replace("_", "-")] = m.group(3)
    return specs


def test_constraints_pin_the_cpu_torch_and_numpy_2_4():
    pins = _pins()
    assert pins["torch"] == "2.13.0"
    assert pins["numpy"].startswith("2.4.")


def test_environment_yml_matches_constraints():
    pins, specs = _pins(), _env_specs()
    specs.pop("python")
    assert {"torch", "numpy", "jupyterlab", "ipywidgets", "pythreejs", "matplotlib", "nbval"} <= set(specs)
    mismatched = {k: (v, pins.get(k)) for k, v in specs.items() if pins.get(k) != v}
    assert not mismatched, f"environment.yml disagrees with constraints.txt: {mismatched}"


def test_every_direct_dependency_is_pinned():
    text = (ROOT / "pyproject.toml").read_text()
    deps = re.findall(r'"([A-Za-z0-9_\-]+)\s*[><=]', text)
    pins = _pins()
    missing = [d for d in deps if d.lower() not in pins and d.lower() != "setuptools"]
    assert not missing, f"dependencies without a pin in constraints.txt: {missing}"
