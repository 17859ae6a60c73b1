"""Policy-test setup: one torch thread (the CI machine's 2 cores are shared; more threads thrash)."""

from __future__ import annotations

from collections.abc import Iterator

import pytest


@pytest.fixture(autouse=True)
def _single_torch_thread() -> Iterator[None]:
    """Run each test with ``torch.set_num_threads(1)`` and restore the previous count after."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
