import pathlib

import pytest
import torch

ROOT = pathlib.Path(__file__).resolve().parents[1]


@pytest.fixture
def f64():
    """Run a test in float64 and restore the default afterwards."""
    old = torch.get_default_dtype()
    torch.set_default_dtype(torch.float64)
    yield
    torch.set_default_dtype(old)


@pytest.fixture
def artifacts_dir():
    d = ROOT / "artifacts"
    d.mkdir(exist_ok=True)
    return d
