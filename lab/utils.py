"""Small helpers shared by the library and the notebooks."""

from __future__ import annotations

import os
import random

import numpy as np
import torch


def seed_everything(seed: int = 0) -> torch.Generator:
    """Seed Python, NumPy and torch so notebook outputs are reproducible.

    Returns a fresh ``torch.Generator`` seeded with ``seed`` for code that prefers an
    explicit generator over the global one.
    """
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)
    os.environ.setdefault("PYTHONHASHSEED", str(seed))
    return torch.Generator().manual_seed(seed)
