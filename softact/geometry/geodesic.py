"""Geodesic distances on a triangle mesh by Dijkstra on its edge graph (paper Appendix B).

The surface is the undirected graph of unique mesh edges weighted by Euclidean length; a point
maps to its nearest vertex (KD-tree) and the distance between two points is the shortest edge
path between their vertices (``scipy.sparse.csgraph.dijkstra``). Graph distances are not exact
surface geodesics: on a subdivided icosphere they lie within −0.1 %…+17 % of the great-circle
arcs. The small under-estimate (chords cutting the curved surface) shrinks as O(h²) with
refinement; the over-estimate is the metrication error of paths restricted to mesh edges and does
not vanish with refinement (``tests/geometry/test_geodesic.py``, ``docs/retargeting.md``).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree


def mesh_edges(faces: np.ndarray) -> np.ndarray:
    """Unique undirected edges of a triangle mesh.

    Args:
        faces: ``(F, 3)`` vertex indices.

    Returns:
        ``(E, 2)`` int array with ``i < j`` per row, sorted, no duplicates.
    """
    f = np.asarray(faces, dtype=np.int64)
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]], axis=0)
    e.sort(axis=1)
    e = e[e[:, 0] != e[:, 1]]
    # One int64 key per edge: a 1-D unique is ~10x faster than np.unique(axis=0).
    n = int(e.max()) + 1 if e.size else 1
    key = np.unique(e[:, 0] * n + e[:, 1])
    return np.stack([key // n, key % n], axis=1)


def surface_graph(vertices: np.ndarray, faces: np.ndarray) -> sp.csr_matrix:
    """Symmetric sparse adjacency of the mesh with Euclidean edge lengths (m) as weights.

    Args:
        vertices: ``(V, 3)`` positions, m.
        faces: ``(F, 3)`` vertex indices.
    """
    v = np.asarray(vertices, dtype=float)
    e = mesh_edges(faces)
    w = np.linalg.norm(v[e[:, 0]] - v[e[:, 1]], axis=1)
    # Coincident vertices would give zero weights, which csgraph treats as "no edge".
    w = np.maximum(w, 1e-12)
    n = v.shape[0]
    rows = np.concatenate([e[:, 0], e[:, 1]])
    cols = np.concatenate([e[:, 1], e[:, 0]])
    return sp.csr_matrix((np.concatenate([w, w]), (rows, cols)), shape=(n, n))


class SurfaceGeodesics:
    """Nearest-vertex projection and Dijkstra geodesics on one mesh.

    Args:
        vertices: ``(V, 3)`` positions, m.
        faces: ``(F, 3)`` vertex indices.
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray) -> None:
        self.vertices = np.asarray(vertices, dtype=float)
        self.graph = surface_graph(self.vertices, faces)
        self._tree: cKDTree | None = None  # built on the first query with many points

    @property
    def num_vertices(self) -> int:
        """Number of mesh vertices ``V``."""
        return int(self.vertices.shape[0])

    def nearest_vertex(self, points: np.ndarray) -> np.ndarray:
        """Index of the nearest vertex for each point, ``(..., 3)`` → ``(...)`` int."""
        p = np.asarray(points, dtype=float)
        flat = p.reshape(-1, 3)
        if flat.shape[0] <= 16:  # a handful of points (fingertips): brute force beats building a tree
            d2 = np.sum((flat[:, None, :] - self.vertices[None, :, :]) ** 2, axis=-1)
            return np.argmin(d2, axis=1).astype(np.int64).reshape(p.shape[:-1])
        if self._tree is None:
            self._tree = cKDTree(self.vertices)
        _, idx = self._tree.query(flat)
        return np.asarray(idx, dtype=np.int64).reshape(p.shape[:-1])

    def distances(self, sources: np.ndarray, *, limit: float = np.inf) -> np.ndarray:
        """Geodesic distance from each source vertex to every vertex.

        Args:
            sources: ``(S,)`` vertex indices.
            limit: Stop the search beyond this distance (m); farther vertices get ``inf``.

        Returns:
            ``(S, V)`` distances, m (``inf`` where unreachable or beyond ``limit``).
        """
        src = np.atleast_1d(np.asarray(sources, dtype=np.int64))
        if src.size == 0:
            return np.zeros((0, self.num_vertices))
        # The graph is stored symmetric, so the directed search gives the undirected distances
        # without csgraph symmetrising it on every call.
        return dijkstra(self.graph, directed=True, indices=src, limit=limit)
