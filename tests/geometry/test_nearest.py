"""Grid nearest-vertex search against brute force."""

from __future__ import annotations

import numpy as np
import pytest

from softact.geometry.nearest import nearest_vertex_per_frame


def _brute(verts: np.ndarray, frames: np.ndarray, points: np.ndarray) -> np.ndarray:
    return np.linalg.norm(verts[frames] - points[:, None, :], axis=-1)


@pytest.mark.parametrize("cell", [None, 1e-4, 0.02, 1.0])
def test_matches_brute_force(rng: np.random.Generator, cell: float | None) -> None:
    """Random clouds over several frames, queries near, inside and far outside: exact nearest distance."""
    verts = rng.normal(scale=0.05, size=(6, 500, 3)) + rng.normal(scale=0.1, size=(6, 1, 3))
    frames = rng.integers(0, 6, size=300)
    points = verts[frames, rng.integers(0, 500, size=300)] + rng.normal(scale=0.01, size=(300, 3))
    points[:20] += rng.normal(scale=1.0, size=(20, 3))  # far off the cloud
    idx = nearest_vertex_per_frame(verts, frames, points, cell=cell)
    d = _brute(verts, frames, points)
    np.testing.assert_allclose(d[np.arange(idx.size), idx], d.min(axis=1), rtol=0, atol=1e-15)


def test_flat_cloud_ties_and_empty(rng: np.random.Generator) -> None:
    """A planar grid (zero extent in z) with exact ties returns the lowest index, as argmin does."""
    g = np.stack(np.meshgrid(np.arange(5.0), np.arange(4.0), indexing="ij"), -1).reshape(-1, 2) * 0.01
    verts = np.concatenate([g, np.zeros((20, 1))], axis=1)[None]
    points = np.array([[0.005, 0.005, 0.0], [0.02, 0.015, 0.003], [0.1, -0.2, 0.5]])
    idx = nearest_vertex_per_frame(verts, np.zeros(3, dtype=int), points)
    np.testing.assert_array_equal(idx, np.argmin(_brute(verts, np.zeros(3, dtype=int), points), axis=1))
    assert nearest_vertex_per_frame(verts, np.zeros(0, dtype=int), np.zeros((0, 3))).shape == (0,)
