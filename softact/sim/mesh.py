"""Structured tetrahedral meshes for the soft finger and the cantilever validation beam.

Both meshes are hexahedral grids split into five tetrahedra per hexahedron, the split alternating
with cell parity so that the mesh is conforming. The finger maps the square cross-section onto a disk (Fong's elliptical grid
mapping) and shrinks the last ``radius`` of its length into a dome, giving a rounded cylinder whose
elements all keep positive volume.

Node masses are lumped from tet volumes: each tet gives a quarter of its mass to each corner.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Five-tet split of the unit cube (corner index = x + 2 y + 4 z): a central tet and four corner
# tets. Alternating the split with the parity of i + j + k makes neighbouring cells agree on
# every shared face diagonal. (The six-tet Kuhn split locks far more at ν = 0.48: a 60×10×10 mm
# cantilever at 5 mm cells came out ~4.5× too stiff with it, against ~1.8× with this split.)
_FIVE_TETS_EVEN = np.array([[1, 2, 4, 7], [0, 1, 2, 4], [3, 1, 2, 7], [5, 1, 4, 7], [6, 2, 4, 7]], dtype=np.int64)
_FIVE_TETS_ODD = np.array([[0, 3, 5, 6], [1, 0, 3, 5], [2, 0, 3, 6], [4, 0, 5, 6], [7, 3, 5, 6]], dtype=np.int64)


@dataclass(frozen=True)
class TetMesh:
    """A tetrahedral mesh.

    Attributes:
        vertices: Node positions, ``(V, 3)``, m.
        tets: Node indices of each tet, ``(T, 4)``, positively oriented.
    """

    vertices: np.ndarray
    tets: np.ndarray

    def tet_volumes(self) -> np.ndarray:
        """Signed volume of each tet, ``(T,)``, m³ (positive for a valid mesh)."""
        return tet_volumes(self.vertices, self.tets)

    def node_masses(self, density: float) -> np.ndarray:
        """Lumped node masses from tet volumes, ``(V,)``, kg (density in kg/m³)."""
        return lumped_masses(self.vertices, self.tets, density)

    def surface_triangles(self) -> np.ndarray:
        """Boundary faces (those belonging to exactly one tet), ``(F, 3)``, outward-oriented."""
        return boundary_faces(self.tets, self.vertices)


def tet_volumes(vertices: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """Signed tet volumes ``det([b-a, c-a, d-a]) / 6``, ``(T,)``, m³."""
    a, b, c, d = (vertices[tets[:, i]] for i in range(4))
    return np.einsum("ij,ij->i", np.cross(b - a, c - a), d - a) / 6.0


def lumped_masses(vertices: np.ndarray, tets: np.ndarray, density: float) -> np.ndarray:
    """Node masses: a quarter of each adjacent tet's mass, ``(V,)``, kg."""
    vol = np.abs(tet_volumes(vertices, tets))
    mass = np.zeros(len(vertices))
    for i in range(4):
        np.add.at(mass, tets[:, i], 0.25 * density * vol)
    return mass


def boundary_faces(tets: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """Faces used by exactly one tet, oriented with the normal pointing out of their tet."""
    faces = np.concatenate([tets[:, [1, 2, 3]], tets[:, [0, 3, 2]], tets[:, [0, 1, 3]], tets[:, [0, 2, 1]]])
    opposite = np.concatenate([tets[:, 0], tets[:, 1], tets[:, 2], tets[:, 3]])
    key = np.sort(faces, axis=1)
    _, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    single = counts[inverse.ravel()] == 1
    faces, opposite = faces[single], opposite[single]
    a, b, c = (vertices[faces[:, i]] for i in range(3))
    normal = np.cross(b - a, c - a)
    inward = np.einsum("ij,ij->i", normal, vertices[opposite] - a) > 0
    faces[inward] = faces[inward][:, [0, 2, 1]]
    return faces


def _grid_tets(nx: int, ny: int, nz: int, cells: np.ndarray | None = None) -> np.ndarray:
    """Tets of an ``nx × ny × nz``-cell grid whose nodes are numbered ``i + (nx+1)(j + (ny+1) k)``.

    ``cells`` optionally selects cells: a boolean ``(nx · ny · nz,)`` mask in ``(i, j, k)``
    C order (k fastest); the split of each kept cell is unchanged, so the result stays conforming.
    """
    i, j, k = np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij")
    base = (i + (nx + 1) * (j + (ny + 1) * k)).ravel()
    parity = ((i + j + k) % 2).ravel()
    if cells is not None:
        base, parity = base[cells], parity[cells]
    corner = np.array([dx + (nx + 1) * (dy + (ny + 1) * dz) for dz in (0, 1) for dy in (0, 1) for dx in (0, 1)])
    cells = base[:, None] + corner[None, :]  # (C, 8) in x + 2y + 4z corner order
    even = cells[parity == 0][:, _FIVE_TETS_EVEN].reshape(-1, 4)
    odd = cells[parity == 1][:, _FIVE_TETS_ODD].reshape(-1, 4)
    return np.concatenate([even, odd])


def _orient(vertices: np.ndarray, tets: np.ndarray) -> np.ndarray:
    vol = tet_volumes(vertices, tets)
    tets = tets.copy()
    neg = vol < 0
    tets[neg] = tets[neg][:, [0, 2, 1, 3]]
    return tets


def box_mesh(size: tuple[float, float, float], cells: tuple[int, int, int]) -> TetMesh:
    """Tet mesh of the box ``[0, sx] × [-sy/2, sy/2] × [-sz/2, sz/2]``.

    Args:
        size: Box edge lengths ``(sx, sy, sz)``, m.
        cells: Cells along each edge ``(nx, ny, nz)``, each >= 1.
    """
    nx, ny, nz = (int(c) for c in cells)
    if min(nx, ny, nz) < 1 or min(size) <= 0:
        raise ValueError(f"box_mesh: need positive size (m) and >= 1 cell per axis, got size={size} cells={cells}")
    x = np.linspace(0.0, size[0], nx + 1)
    y = np.linspace(-size[1] / 2, size[1] / 2, ny + 1)
    z = np.linspace(-size[2] / 2, size[2] / 2, nz + 1)
    zz, yy, xx = np.meshgrid(z, y, x, indexing="ij")
    verts = np.stack([xx.ravel(), yy.ravel(), zz.ravel()], axis=-1)
    tets = _orient(verts, _grid_tets(nx, ny, nz))
    return TetMesh(verts, tets)


def rounded_cylinder_mesh(radius: float, length: float, cell: float, min_tip_scale: float = 0.35) -> TetMesh:
    """Tet mesh of a finger: a cylinder along +z from ``z = 0`` with a domed tip at ``z = length``.

    Args:
        radius: Cylinder radius, m.
        length: Total length including the dome, m (>= radius).
        cell: Target edge length of the grid, m; the cross-section gets ``round(2 r / cell)`` cells
            (at least 2) and the length ``round(length / cell)`` (at least 2).
        min_tip_scale: Smallest cross-section scale at the dome's apex (keeps tets non-degenerate).
    """
    if radius <= 0 or length < radius or cell <= 0:
        raise ValueError(f"rounded_cylinder_mesh: need radius > 0, length >= radius, cell > 0 (m); got {radius}, {length}, {cell}")
    n_xy = max(2, int(round(2 * radius / cell)))
    n_z = max(2, int(round(length / cell)))

    def section_radius(theta: np.ndarray, z: np.ndarray) -> np.ndarray:
        s = np.clip((z - (length - radius)) / radius, 0.0, 1.0)
        return radius * np.maximum(np.sqrt(1.0 - s**2), min_tip_scale) + 0.0 * theta

    return mapped_finger_mesh(n_xy, n_z, length, section_radius)


def mapped_finger_mesh(n_xy: int, n_z: int, length: float, section_radius) -> TetMesh:
    """Tet mesh of a finger whose cross-sections are star-shaped about the z axis.

    An ``n_xy × n_xy × n_z`` hex grid, five tets per cell: each layer's square grid is mapped onto
    the unit disk (Fong's elliptical grid mapping: a node at polar position (ρ, θ), ρ <= 1), then
    scaled radially to the cross-section, ``ρ · section_radius(θ, z)``, at layers ``z`` evenly
    spaced over ``[0, length]``.

    Args:
        n_xy: Cells across the cross-section (>= 2).
        n_z: Cells along the finger (>= 2).
        length: Height of the top layer, m.
        section_radius: ``(theta (N,), z (N,)) -> (N,)`` radius of the cross-section at height z
            in direction theta (angle from local x), m; must be > 0.
    """
    u = np.linspace(-1.0, 1.0, n_xy + 1)
    z = np.linspace(0.0, length, n_z + 1)
    zz, vv, uu = np.meshgrid(z, u, u, indexing="ij")
    dx = uu * np.sqrt(1.0 - vv**2 / 2.0)  # square -> disk
    dy = vv * np.sqrt(1.0 - uu**2 / 2.0)
    theta = np.arctan2(dy, dx).ravel()
    rho = np.hypot(dx, dy).ravel()
    r = np.asarray(section_radius(theta, zz.ravel()), dtype=float)
    if r.shape != theta.shape or not np.all(r > 0):
        raise ValueError("mapped_finger_mesh: section_radius must return positive radii (m), one per node")
    # rho * r * (cos, sin) equals r * (dx, dy) exactly where r does not depend on theta.
    verts = np.stack([r * rho * np.cos(theta), r * rho * np.sin(theta), zz.ravel()], axis=-1)
    verts[rho == 0.0, :2] = 0.0
    # Orient on the unit-disk grid (never inverted), then check the radial scaling kept every tet.
    reference = np.stack([dx.ravel(), dy.ravel(), zz.ravel()], axis=-1)
    tets = _orient(reference, _grid_tets(n_xy, n_xy, n_z))
    inverted = int(np.sum(tet_volumes(verts, tets) <= 0))
    if inverted:
        raise ValueError(f"mapped_finger_mesh: the radial scaling inverts {inverted} tets (cross-section too far "
                         "from round, e.g. sharp corners; use a smoother surface or another cell)")
    return TetMesh(verts, tets)
