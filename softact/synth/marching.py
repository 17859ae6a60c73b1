"""Marching tetrahedra: a watertight triangle mesh of the zero level set of a sampled field.

The grid cubes are split into six tetrahedra around the main diagonal (the Kuhn/Freudenthal
triangulation). Every cube is split the same way, so neighbouring cubes share faces with the same
diagonal and the extracted surface is closed by construction: each surface vertex sits on one
grid edge (shared by all tetrahedra around that edge), and the piecewise-linear level set of a
field with no exact zeros at grid nodes is a closed 2-manifold.
"""

from __future__ import annotations

import numpy as np

# Cube corner c = (i, j, k) offsets, corner index = i + 2 j + 4 k.
_CORNERS = np.array([[i, j, k] for k in (0, 1) for j in (0, 1) for i in (0, 1)], dtype=np.int64)
# Six tetrahedra sharing the diagonal 0 → 7: one per permutation of the axes.
_TETS = np.array(
    [
        [0, 1, 3, 7],
        [0, 1, 5, 7],
        [0, 2, 3, 7],
        [0, 2, 6, 7],
        [0, 4, 5, 7],
        [0, 4, 6, 7],
    ],
    dtype=np.int64,
)


def marching_tetrahedra(
    values: np.ndarray, origin: np.ndarray, spacing: float
) -> tuple[np.ndarray, np.ndarray]:
    """Extract the surface ``values == 0`` (negative inside) as an outward-oriented mesh.

    Args:
        values: ``(nx, ny, nz)`` field samples on a regular grid; negative inside. Nodes whose value
            is exactly 0 are treated as outside. The grid border must be outside (positive) for a
            closed surface.
        origin: ``(3,)`` position of node ``(0, 0, 0)``, m.
        spacing: Grid spacing, m.

    Returns:
        ``vertices (V, 3)`` float64 and ``faces (F, 3)`` int64 with counter-clockwise winding seen
        from outside (normals point toward positive values).
    """
    f = np.asarray(values, dtype=np.float64)
    if f.ndim != 3 or min(f.shape) < 2:
        raise ValueError(f"values must be a 3-d grid with at least 2 nodes per axis, got shape {f.shape}")
    nx, ny, nz = f.shape
    inside = f < 0
    # Base node of every cube, flattened node index n = i*ny*nz + j*nz + k.
    ci, cj, ck = np.meshgrid(np.arange(nx - 1), np.arange(ny - 1), np.arange(nz - 1), indexing="ij")
    base = np.stack([ci.ravel(), cj.ravel(), ck.ravel()], axis=1)
    corner_inside = np.stack(
        [inside[base[:, 0] + o[0], base[:, 1] + o[1], base[:, 2] + o[2]] for o in _CORNERS], axis=1
    )
    any_in = corner_inside.any(axis=1)
    all_in = corner_inside.all(axis=1)
    base = base[any_in & ~all_in]
    strides = np.array([ny * nz, nz, 1], dtype=np.int64)
    tris_a: list[np.ndarray] = []
    tris_b: list[np.ndarray] = []
    flat_f = f.ravel()
    for tet in _TETS:
        nodes = np.stack([(base + _CORNERS[c]) @ strides for c in tet], axis=1)  # (M, 4)
        vals = flat_f[nodes]
        ins = vals < 0
        count = ins.sum(axis=1)
        for n_in in (1, 2, 3):
            sel = count == n_in
            if not np.any(sel):
                continue
            nd = nodes[sel]
            order = np.argsort(~ins[sel], axis=1, kind="stable")  # inside nodes first
            nd = np.take_along_axis(nd, order, axis=1)
            if n_in in (1, 3):
                if n_in == 1:
                    lone, others = nd[:, :1], nd[:, 1:]
                else:
                    lone, others = nd[:, 3:], nd[:, :3]
                e = [np.stack([lone[:, 0], others[:, m]], axis=1) for m in range(3)]
                tris_a.append(np.stack(e, axis=1))  # (M, 3 vertices, 2 nodes)
                tris_b.append(_orient_ref(nd, n_in))
            else:
                a0, a1, b0, b1 = nd[:, 0], nd[:, 1], nd[:, 2], nd[:, 3]
                # Quad a0b0 - a0b1 - a1b1 - a1b0 (a cycle around the separating quadrilateral).
                q = [np.stack(p, axis=1) for p in ((a0, b0), (a0, b1), (a1, b1), (a1, b0))]
                tris_a.append(np.stack([q[0], q[1], q[2]], axis=1))
                tris_b.append(_orient_ref(nd, 2))
                tris_a.append(np.stack([q[0], q[2], q[3]], axis=1))
                tris_b.append(_orient_ref(nd, 2))
    if not tris_a:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)
    tri_edges = np.concatenate(tris_a, axis=0)  # (F, 3, 2) node pairs
    ref = np.concatenate(tris_b, axis=0)  # (F, 2) (inside node, outside node) for orientation
    pairs = np.sort(tri_edges.reshape(-1, 2), axis=1)
    keys = pairs[:, 0] * (nx * ny * nz) + pairs[:, 1]
    uniq, inv = np.unique(keys, return_inverse=True)
    e0, e1 = uniq // (nx * ny * nz), uniq % (nx * ny * nz)
    f0, f1 = flat_f[e0], flat_f[e1]
    t = np.clip(f0 / (f0 - f1), 1e-3, 1 - 1e-3)
    p0, p1 = _node_pos(e0, ny, nz), _node_pos(e1, ny, nz)
    verts = origin + spacing * (p0 + t[:, None] * (p1 - p0))
    faces = inv.reshape(-1, 3).astype(np.int64)
    # Orientation: the normal must point from the inside node to the outside node of the tet.
    a, b, c = verts[faces[:, 0]], verts[faces[:, 1]], verts[faces[:, 2]]
    normal = np.cross(b - a, c - a)
    direction = _node_pos(ref[:, 1], ny, nz) - _node_pos(ref[:, 0], ny, nz)
    flip = np.einsum("ij,ij->i", normal, direction) < 0
    faces[flip] = faces[flip][:, [0, 2, 1]]
    return verts, faces


def _orient_ref(nd: np.ndarray, n_in: int) -> np.ndarray:
    """(inside centroid proxy, outside proxy) node pair: first inside node and last outside node."""
    return np.stack([nd[:, 0], nd[:, 3]], axis=1) if n_in else nd[:, :2]


def _node_pos(n: np.ndarray, ny: int, nz: int) -> np.ndarray:
    i = n // (ny * nz)
    j = (n // nz) % ny
    k = n % nz
    return np.stack([i, j, k], axis=1).astype(np.float64)
