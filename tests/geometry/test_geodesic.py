"""Geodesic distances on mesh graphs."""

from __future__ import annotations

import networkx as nx
import numpy as np
import pytest

from softact.geometry import SurfaceGeodesics, mesh_edges
from tests.meshes import icosphere, random_mesh


def _nx_graph(v: np.ndarray, f: np.ndarray) -> nx.Graph:
    g = nx.Graph()
    for i, j in mesh_edges(f):
        g.add_edge(int(i), int(j), weight=float(np.linalg.norm(v[i] - v[j])))
    return g


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_matches_networkx_dijkstra(seed: int) -> None:
    """Dijkstra distances equal networkx's on random jittered meshes."""
    rng = np.random.default_rng(seed)
    v, f = random_mesh(rng, 160)
    geo = SurfaceGeodesics(v, f)
    g = _nx_graph(v, f)
    sources = rng.choice(v.shape[0], size=4, replace=False)
    d = geo.distances(sources)
    for k, s in enumerate(sources):
        ref = nx.single_source_dijkstra_path_length(g, int(s))
        np.testing.assert_allclose(d[k], [ref[i] for i in range(v.shape[0])], rtol=1e-12, atol=1e-15)


def test_symmetric_and_above_euclidean(rng: np.random.Generator) -> None:
    """d(a, b) = d(b, a) and never below the straight-line distance."""
    v, f = random_mesh(rng, 160)
    geo = SurfaceGeodesics(v, f)
    d = geo.distances(np.arange(v.shape[0]))
    np.testing.assert_allclose(d, d.T, rtol=1e-12)
    euclid = np.linalg.norm(v[:, None] - v[None], axis=-1)
    assert np.all(d >= euclid - 1e-12)
    assert np.all(np.diag(d) == 0)


def test_limit_cuts_search(rng: np.random.Generator) -> None:
    """Vertices beyond the limit are reported as infinitely far, the rest exactly."""
    v, f = random_mesh(rng, 160)
    geo = SurfaceGeodesics(v, f)
    full = geo.distances([0])[0]
    cut = geo.distances([0], limit=0.03)[0]
    near = full <= 0.03
    np.testing.assert_allclose(cut[near], full[near])
    assert np.all(np.isinf(cut[~near]))


def test_great_circle_on_icosphere() -> None:
    """On icospheres, edge-path geodesics stay within the documented band around great circles.

    Edge paths are polylines of chords, so they can undercut the arc by the chord error
    (O(h²), shrinking with refinement), and they zig-zag, over-estimating by a metrication
    error that does not vanish with refinement: ≤ 17% worst case, ≤ 7% on average
    (docs/retargeting.md).
    """
    under = []
    for sub in (2, 3, 4):
        v, f = icosphere(sub)
        geo = SurfaceGeodesics(v, f)
        src = geo.nearest_vertex(np.array([0.0, 0.0, 1.0]))
        d = geo.distances([src])[0]
        arc = np.arccos(np.clip(v @ v[src], -1.0, 1.0))
        far = arc > 0.3
        rel = (d[far] - arc[far]) / arc[far]
        assert rel.max() < 0.17
        assert np.abs(rel).mean() < 0.07
        under.append(-rel.min())
    assert under[0] > under[1] > under[2] >= 0.0
    assert under[2] < 1e-3


def test_nearest_vertex_brute_force(rng: np.random.Generator) -> None:
    """Projection agrees with brute force, for few points (direct) and many (KD-tree), any batch shape."""
    v, f = random_mesh(rng, 160)
    geo = SurfaceGeodesics(v, f)
    pts = rng.normal(0, 0.05, size=(50, 3))
    brute = np.argmin(np.linalg.norm(pts[:, None] - v[None], axis=-1), axis=1)
    np.testing.assert_array_equal(geo.nearest_vertex(pts), brute)
    np.testing.assert_array_equal(geo.nearest_vertex(pts[:5]), brute[:5])
    assert geo.nearest_vertex(pts[:6].reshape(2, 3, 3)).shape == (2, 3)
    assert geo.nearest_vertex(pts[0]).shape == ()
