"""Shared pytest fixtures: seeded RNG, compute device, small generated meshes."""

from __future__ import annotations

import os

import numpy as np
import pytest

os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture
def rng() -> np.random.Generator:
    """A seeded NumPy generator (seed 0)."""
    return np.random.default_rng(0)


@pytest.fixture
def device() -> str:
    """'cuda' where a CUDA device is present, else 'cpu' (torch imported lazily)."""
    import torch

    torch.manual_seed(0)
    return "cuda" if torch.cuda.is_available() else "cpu"
