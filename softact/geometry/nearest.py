"""Exact nearest-vertex queries on many frames of a deforming mesh (compiled, uniform grid).

A demo holds a few dozen contacts per frame on a mesh of thousands of vertices that moves every
frame, so neither a KD-tree per frame (its build dominates) nor a dense distance matrix per frame
pays. Here each frame's vertices are binned into a uniform grid (counting sort, O(V)), and each
query visits grid cells in growing shells around its own cell until no unvisited cell can hold a
closer vertex: a vertex in a cell ``r + 1`` shells away is at least ``r·h`` from the query, so the
search stops once the best distance is ``≤ r·h``. The answer is exact (ties go to the lower vertex
index, as with ``argmin``).
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True)
def _nearest_in_frame(
    verts: np.ndarray, queries: np.ndarray, cell: float, out: np.ndarray, cell_of: np.ndarray, order: np.ndarray
) -> None:
    """Nearest vertex of ``verts (V, 3)`` to each of ``queries (Q, 3)``, written into ``out (Q,)``.

    ``cell_of`` and ``order`` are ``(V,)`` int64 scratch arrays.
    """
    nv = verts.shape[0]
    lo0, lo1, lo2 = verts[0, 0], verts[0, 1], verts[0, 2]
    hi0, hi1, hi2 = lo0, lo1, lo2
    for v in range(1, nv):
        x, y, z = verts[v, 0], verts[v, 1], verts[v, 2]
        lo0, hi0 = min(lo0, x), max(hi0, x)
        lo1, hi1 = min(lo1, y), max(hi1, y)
        lo2, hi2 = min(lo2, z), max(hi2, z)
    # At most ~4 cells per vertex: a larger cell (the shell bound stays exact) when ``cell`` is tiny.
    cell = max(cell, max(hi0 - lo0, max(hi1 - lo1, hi2 - lo2)) / 255.0, 1e-12)
    max_cells = 4 * nv + 64
    while True:
        inv = 1.0 / cell
        nx, ny, nz = int((hi0 - lo0) * inv) + 1, int((hi1 - lo1) * inv) + 1, int((hi2 - lo2) * inv) + 1
        if nx * ny * nz <= max_cells:
            break
        cell *= 1.26
    counts = np.zeros(nx * ny * nz + 1, dtype=np.int64)
    for v in range(nv):
        ix = min(int((verts[v, 0] - lo0) * inv), nx - 1)
        iy = min(int((verts[v, 1] - lo1) * inv), ny - 1)
        iz = min(int((verts[v, 2] - lo2) * inv), nz - 1)
        c = (ix * ny + iy) * nz + iz
        cell_of[v] = c
        counts[c + 1] += 1
    for c in range(nx * ny * nz):
        counts[c + 1] += counts[c]
    fill = counts[:-1].copy()
    for v in range(nv):  # increasing v, so each cell lists its vertices in index order
        order[fill[cell_of[v]]] = v
        fill[cell_of[v]] += 1
    max_shell = max(nx, max(ny, nz))
    for q in range(queries.shape[0]):
        px, py, pz = queries[q, 0], queries[q, 1], queries[q, 2]
        cx = min(max(int(np.floor((px - lo0) * inv)), 0), nx - 1)
        cy = min(max(int(np.floor((py - lo1) * inv)), 0), ny - 1)
        cz = min(max(int(np.floor((pz - lo2) * inv)), 0), nz - 1)
        best, best_v = np.inf, -1
        for r in range(max_shell + 1):
            for ix in range(max(cx - r, 0), min(cx + r, nx - 1) + 1):
                for iy in range(max(cy - r, 0), min(cy + r, ny - 1) + 1):
                    for iz in range(max(cz - r, 0), min(cz + r, nz - 1) + 1):
                        if max(abs(ix - cx), max(abs(iy - cy), abs(iz - cz))) != r:
                            continue  # inside the shells already visited
                        c = (ix * ny + iy) * nz + iz
                        for k in range(counts[c], counts[c + 1]):
                            v = order[k]
                            dx, dy, dz = verts[v, 0] - px, verts[v, 1] - py, verts[v, 2] - pz
                            d2 = dx * dx + dy * dy + dz * dz
                            if d2 < best or (d2 == best and v < best_v):
                                best, best_v = d2, v
            if best_v >= 0 and best <= (r * cell) ** 2:
                break
        out[q] = best_v


@numba.njit(cache=True)
def _nearest_per_frame(
    frame_vertices: np.ndarray, frames: np.ndarray, points: np.ndarray, starts: np.ndarray, cell: float, out: np.ndarray
) -> None:
    nv = frame_vertices.shape[1]
    cell_of = np.empty(nv, dtype=np.int64)
    order = np.empty(nv, dtype=np.int64)
    for g in range(starts.shape[0] - 1):
        a, b = starts[g], starts[g + 1]
        _nearest_in_frame(frame_vertices[frames[a]], points[a:b], cell, out[a:b], cell_of, order)


def nearest_vertex_per_frame(
    frame_vertices: np.ndarray, frames: np.ndarray, points: np.ndarray, *, cell: float | None = None
) -> np.ndarray:
    """Index of the nearest vertex of frame ``frames[k]`` to ``points[k]``, for every k.

    Args:
        frame_vertices: ``(T, V, 3)`` vertex positions per frame, m.
        frames: ``(K,)`` frame index of each query, in ``[0, T)``.
        points: ``(K, 3)`` query positions, m.
        cell: Grid cell size, m; default: twice the cube root of the mean volume per vertex of
            the first frame's bounding box (about eight vertices per cell if they filled the box; a
            surface mesh leaves most cells empty, so the occupied ones hold a few).

    Returns:
        ``(K,)`` int64 vertex indices.
    """
    verts = np.ascontiguousarray(frame_vertices, dtype=float)
    pts = np.ascontiguousarray(points, dtype=float)
    frames = np.asarray(frames, dtype=np.int64)
    out = np.empty(frames.shape[0], dtype=np.int64)
    if frames.size == 0:
        return out
    if cell is None:
        ext = np.ptp(verts[0], axis=0)
        cell = float(np.cbrt(max(np.prod(np.maximum(ext, 1e-9)), 1e-18) / verts.shape[1]) * 2.0)
    order = np.argsort(frames, kind="stable")
    sorted_frames = frames[order]
    starts = np.concatenate([[0], np.flatnonzero(np.diff(sorted_frames)) + 1, [frames.size]]).astype(np.int64)
    res = np.empty_like(out)
    _nearest_per_frame(verts, sorted_frames, pts[order], starts, cell, res)
    out[order] = res
    return out
