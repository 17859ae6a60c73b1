"""Shared pytest fixtures: seeded RNG, compute device, small generated meshes."""

from __future__ import annotations

import os

import numpy as np
import pytest

os.environ.setdefault("MPLBACKEND", "Agg")


def pytest_configure(config: pytest.Config) -> None:
    """Without CUDA, Triton kernels run in Triton's CPU interpreter (set before anything imports triton)."""
    import torch

    if not torch.cuda.is_available():
        os.environ.setdefault("TRITON_INTERPRET", "1")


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
