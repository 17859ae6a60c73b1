"""Min-max allocation and multiplicity-aware matching against brute force."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from softact.errors import InputError
from softact.retarget.allocation import allocate_fingers, max_share
from softact.retarget.stage1 import assign_fingers


def _compositions(total: int, parts: int):
    for cut in itertools.combinations(range(total + parts - 1), parts - 1):
        bounds = (-1, *cut, total + parts - 1)
        yield np.array([bounds[i + 1] - bounds[i] - 1 for i in range(parts)])


@pytest.mark.parametrize("seed", range(8))
def test_allocation_optimal_vs_brute_force(seed: int) -> None:
    """Greedy allocation attains the brute-force min-max value (zero loads included)."""
    rng = np.random.default_rng(seed)
    loads = rng.exponential(1.0, size=5) * (rng.random(5) > 0.3)
    loads[0] = max(loads[0], 0.1)
    loaded = int(np.count_nonzero(loads))
    for nf in range(max(1, loaded), 9):
        alloc = allocate_fingers(loads, nf)
        assert alloc.sum() == nf and np.all(alloc >= 0)
        best = min(max_share(loads, n) for n in _compositions(nf, 5))
        assert max_share(loads, alloc) == pytest.approx(best, rel=1e-12)


def test_allocation_rules() -> None:
    """Fewer robot fingers than loaded fingers serve the most loaded; no load counts as uniform."""
    np.testing.assert_array_equal(allocate_fingers(np.array([1.0, 5.0, 3.0, 0.0, 2.0]), 2), [0, 1, 1, 0, 0])
    np.testing.assert_array_equal(allocate_fingers(np.zeros(5), 3), [1, 1, 1, 0, 0])
    np.testing.assert_array_equal(allocate_fingers(np.array([4.0, 1.0, 1.0, 0.0, 0.0]), 5), [3, 1, 1, 0, 0])
    with pytest.raises(InputError, match="loads"):
        allocate_fingers(np.array([1.0, -1.0, 0, 0, 0]), 3)
    with pytest.raises(InputError, match="num_fingers.*got 0"):
        allocate_fingers(np.ones(5), 0)


@pytest.mark.parametrize("seed", range(6))
def test_matching_optimal_with_multiplicities(seed: int) -> None:
    """Hungarian on expanded slots equals the best of all assignments honouring n_r."""
    rng = np.random.default_rng(seed)
    nf = int(rng.integers(2, 6))
    alloc = allocate_fingers(rng.exponential(size=5), nf)
    slots = np.repeat(np.arange(5), alloc)
    cost = rng.random((nf, 5))
    mapping, total = assign_fingers(cost, slots)
    np.testing.assert_array_equal(np.bincount(mapping, minlength=5), alloc)
    best = min(sum(cost[i, slots[p[i]]] for i in range(nf)) for p in itertools.permutations(range(nf)))
    assert total == pytest.approx(best, rel=1e-12)
    assert sum(cost[i, mapping[i]] for i in range(nf)) == pytest.approx(best, rel=1e-12)
