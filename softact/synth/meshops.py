"""Triangle-mesh utilities for the hand generator: topology checks, smoothing, decimation.

All functions take ``vertices (V, 3)`` float and ``faces (F, 3)`` int arrays and never modify
their inputs.
"""

from __future__ import annotations

import heapq
import logging
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class MeshTopology:
    """Result of :func:`mesh_topology`."""

    num_vertices: int
    """Vertices referenced by at least one face."""
    num_edges: int
    """Unique undirected edges."""
    num_faces: int
    """Triangles."""
    edges_shared_by_two: bool
    """Every undirected edge is used by exactly two faces."""
    consistently_oriented: bool
    """Every directed edge appears exactly once (neighbouring faces wind oppositely along it)."""
    num_components: int
    """Connected components of the face graph (through shared vertices)."""
    euler_characteristic: int
    """V − E + F (2 for a closed genus-0 surface)."""
    unreferenced_vertices: int
    """Vertices used by no face."""
    signed_volume: float
    """Enclosed volume from the divergence theorem, m³ (positive for outward normals)."""

    @property
    def is_watertight_sphere(self) -> bool:
        """Closed, manifold, oriented, single component, genus 0, no stray vertices."""
        return (
            self.edges_shared_by_two and self.consistently_oriented and self.num_components == 1
            and self.euler_characteristic == 2 and self.unreferenced_vertices == 0 and self.signed_volume > 0
        )


def mesh_topology(vertices: np.ndarray, faces: np.ndarray) -> MeshTopology:
    """Count edges, components and the Euler characteristic and check closedness/orientation."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    directed = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]], axis=0)
    und = np.sort(directed, axis=1)
    n = max(len(v), 1)
    und_keys, und_counts = np.unique(und[:, 0] * n + und[:, 1], return_counts=True)
    dir_keys, dir_counts = np.unique(directed[:, 0] * n + directed[:, 1], return_counts=True)
    used = np.unique(f)
    adj = sp.coo_matrix(
        (np.ones(len(directed)), (directed[:, 0], directed[:, 1])), shape=(len(v), len(v))
    ).tocsr()
    ncomp, labels = connected_components(adj, directed=False)
    ncomp_used = len(np.unique(labels[used])) if used.size else 0
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    vol = float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)
    return MeshTopology(
        num_vertices=int(used.size),
        num_edges=int(und_keys.size),
        num_faces=int(len(f)),
        edges_shared_by_two=bool(np.all(und_counts == 2)),
        consistently_oriented=bool(np.all(dir_counts == 1)),
        num_components=int(ncomp_used),
        euler_characteristic=int(used.size - und_keys.size + len(f)),
        unreferenced_vertices=int(len(v) - used.size),
        signed_volume=vol,
    )


def largest_component(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Keep only the connected component with the most faces; re-index vertices."""
    f = np.asarray(faces, dtype=np.int64)
    nv = len(vertices)
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]]], axis=0)
    adj = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(nv, nv))
    _, labels = connected_components(adj, directed=False)
    face_label = labels[f[:, 0]]
    counts = np.bincount(face_label)
    keep = face_label == int(np.argmax(counts))
    return compact(vertices, f[keep])


def compact(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Drop vertices no face uses and re-index the faces."""
    used, inv = np.unique(np.asarray(faces, dtype=np.int64), return_inverse=True)
    return np.asarray(vertices)[used].copy(), inv.reshape(-1, 3)


def vertex_neighbours(num_vertices: int, faces: np.ndarray) -> sp.csr_matrix:
    """Symmetric 0/1 vertex adjacency matrix of the mesh edges."""
    f = np.asarray(faces, dtype=np.int64)
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]], axis=0)
    m = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(num_vertices, num_vertices)).tocsr()
    m = ((m + m.T) > 0).astype(np.float64)
    return m.tocsr()


def taubin_smooth(
    vertices: np.ndarray, faces: np.ndarray, iterations: int = 10, lam: float = 0.5, mu: float = -0.53
) -> np.ndarray:
    """Taubin λ|μ smoothing with the uniform Laplacian (low-pass, little shrinkage).

    Args:
        vertices: ``(V, 3)`` positions, m.
        faces: ``(F, 3)`` triangles.
        iterations: Number of λ/μ pass pairs.
        lam: Positive shrink factor.
        mu: Negative inflate factor, ``|mu| > lam``.

    Returns:
        Smoothed ``(V, 3)`` positions (topology unchanged).
    """
    adj = vertex_neighbours(len(vertices), faces)
    deg = np.asarray(adj.sum(axis=1)).ravel()
    deg[deg == 0] = 1.0
    w = sp.diags(1.0 / deg) @ adj
    x = np.asarray(vertices, dtype=np.float64).copy()
    for _ in range(iterations):
        x = x + lam * (w @ x - x)
        x = x + mu * (w @ x - x)
    return x


def decimate(
    vertices: np.ndarray,
    faces: np.ndarray,
    target_vertices: int,
    project: Callable[[np.ndarray], np.ndarray] | None = None,
    locked: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Shortest-edge collapse down to ``target_vertices``, keeping a closed manifold's topology.

    An edge (a, b) is collapsed to its midpoint (optionally projected onto a reference surface)
    only if the link condition holds (a and b share exactly the two opposite vertices of their two
    faces), every vertex keeps valence ≥ 3, and no surviving face flips its normal or gets worse
    than a quality floor. This preserves manifoldness, orientation and genus. Pure-Python inner
    loop (small meshes: ~10k collapses per second).

    Args:
        vertices: ``(V, 3)`` positions of a closed, oriented manifold, m.
        faces: ``(F, 3)`` triangles.
        target_vertices: Stop when this many vertices remain (or no valid collapse is left).
        project: Maps ``(n, 3)`` points onto the reference surface (e.g. an implicit surface).
        locked: Optional vertex indices that are never removed or moved (e.g. fingertip apexes).

    Returns:
        New ``vertices`` and ``faces`` (compacted); locked vertices keep their relative order.
    """
    is_locked = np.zeros(len(vertices), dtype=bool)
    if locked is not None:
        is_locked[np.asarray(locked, dtype=np.int64)] = True
    pos = [tuple(map(float, p)) for p in np.asarray(vertices, dtype=np.float64)]
    tri = [list(map(int, t)) for t in np.asarray(faces, dtype=np.int64)]
    alive_face = [True] * len(tri)
    vfaces: list[set[int]] = [set() for _ in range(len(pos))]
    for fi, t in enumerate(tri):
        for v in t:
            vfaces[v].add(fi)
    alive_v = [bool(s) for s in vfaces]
    n_alive = sum(alive_v)
    version = [0] * len(pos)

    def dist(a: int, b: int) -> float:
        pa, pb = pos[a], pos[b]
        return ((pa[0] - pb[0]) ** 2 + (pa[1] - pb[1]) ** 2 + (pa[2] - pb[2]) ** 2) ** 0.5

    def neighbours(v: int) -> set[int]:
        out: set[int] = set()
        for fi in vfaces[v]:
            out.update(tri[fi])
        out.discard(v)
        return out

    def fresh_heap() -> list[tuple[float, int, int, int, int]]:
        h = []
        for fi, t in enumerate(tri):
            if alive_face[fi]:
                for a, b in ((t[0], t[1]), (t[1], t[2]), (t[2], t[0])):
                    if a < b:
                        h.append((dist(a, b), a, b, version[a], version[b]))
        heapq.heapify(h)
        return h

    heap = fresh_heap()
    passes, last_pass_count = 0, n_alive
    while n_alive > target_vertices:
        if not heap:
            # Rejected edges are dropped; retry them once the neighbourhoods have changed.
            passes += 1
            if n_alive == last_pass_count or passes > 20:
                break
            last_pass_count = n_alive
            heap = fresh_heap()
        _, a, b, va, vb = heapq.heappop(heap)
        if not (alive_v[a] and alive_v[b]) or version[a] != va or version[b] != vb:
            continue  # stale entry
        if is_locked[a] and is_locked[b]:
            continue
        if is_locked[b]:
            a, b = b, a  # collapse the free vertex into the locked one
        shared = vfaces[a] & vfaces[b]
        if len(shared) != 2:
            continue
        na, nb = neighbours(a), neighbours(b)
        opposite = {v for fi in shared for v in tri[fi]} - {a, b}
        if (na & nb) != opposite or len(na) + len(nb) - 4 < 3 or any(len(neighbours(c)) < 4 for c in opposite):
            continue
        pa, pb = pos[a], pos[b]
        candidates = [((pa[0] + pb[0]) / 2, (pa[1] + pb[1]) / 2, (pa[2] + pb[2]) / 2), pa, pb]
        if is_locked[a]:
            candidates = [pa]
        elif project is not None:
            candidates = [tuple(map(float, p)) for p in project(np.array(candidates))]
        ring = (vfaces[a] | vfaces[b]) - shared
        new = next((c for c in candidates if _collapse_ok(pos, tri, ring, a, b, c)), None)
        if new is None:
            continue
        for fi in shared:
            alive_face[fi] = False
            for v in tri[fi]:
                vfaces[v].discard(fi)
        for fi in list(vfaces[b]):
            tri[fi] = [a if v == b else v for v in tri[fi]]
            vfaces[a].add(fi)
        vfaces[b].clear()
        alive_v[b] = False
        pos[a] = new
        version[a] += 1
        n_alive -= 1
        for v in neighbours(a):
            lo, hi = (a, v) if a < v else (v, a)
            heapq.heappush(heap, (dist(a, v), lo, hi, version[lo], version[hi]))
    out_faces = np.array([tri[i] for i in range(len(tri)) if alive_face[i]], dtype=np.int64)
    log.debug("decimated to %d vertices, %d faces", n_alive, len(out_faces))
    return compact(np.array(pos), out_faces)


def _tri_normal_quality(p0: tuple, p1: tuple, p2: tuple) -> tuple[tuple[float, float, float], float]:
    """Unnormalised normal and quality 2·area / longest-edge² (0.866 for equilateral)."""
    ux, uy, uz = p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]
    vx, vy, vz = p2[0] - p0[0], p2[1] - p0[1], p2[2] - p0[2]
    n = (uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx)
    wx, wy, wz = p2[0] - p1[0], p2[1] - p1[1], p2[2] - p1[2]
    longest = max(ux * ux + uy * uy + uz * uz, vx * vx + vy * vy + vz * vz, wx * wx + wy * wy + wz * wz)
    area2 = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]) ** 0.5
    return n, (area2 / longest if longest > 0 else 0.0)


def _collapse_ok(pos: list, tri: list[list[int]], faces: set[int], a: int, b: int, new: tuple) -> bool:
    """True if moving a and b to ``new`` flips no face and leaves no face worse than a floor."""
    for fi in faces:
        t = tri[fi]
        p = [pos[v] for v in t]
        q = [new if v in (a, b) else pos[v] for v in t]
        n0, q0 = _tri_normal_quality(*p)
        n1, q1 = _tri_normal_quality(*q)
        l0 = (n0[0] ** 2 + n0[1] ** 2 + n0[2] ** 2) ** 0.5
        l1 = (n1[0] ** 2 + n1[1] ** 2 + n1[2] ** 2) ** 0.5
        if l1 < 1e-16:
            return False
        if l0 > 1e-16 and (n0[0] * n1[0] + n0[1] * n1[1] + n0[2] * n1[2]) / (l0 * l1) < 0.2:
            return False
        if q1 < 0.05 and q1 < q0:
            return False
    return True


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals ``(V, 3)`` (outward for an outward-oriented mesh)."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    out = np.zeros_like(v)
    for k in range(3):
        np.add.at(out, f[:, k], n)
    norm = np.linalg.norm(out, axis=1, keepdims=True)
    return out / np.maximum(norm, 1e-300)
