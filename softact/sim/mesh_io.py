"""Finger bodies from mesh files: reading, tetrahedralising a closed finger surface, and the shipped finger.

A finger mesh lives in the finger frame (metres): the base plane at ``z = 0``, the finger axis
along ``+z``, x the flexion axis and y radial (as in :mod:`softact.sim.builder`). Two kinds of
file are accepted (:func:`load_finger_mesh`):

- a tetrahedral mesh: ``.npz`` with ``vertices (V, 3)`` and ``tets (T, 4)``, used as it is
  (tets re-oriented to positive volume);
- a closed triangle surface: Wavefront ``.obj`` (``v``/``f`` records) or ``.npz`` with
  ``vertices (V, 3)`` and ``faces (F, 3)``, tetrahedralised by :func:`tetrahedralize_finger_surface`.

The tetrahedraliser builds the same structured mesh as the built-in rounded cylinder
(:func:`softact.sim.mesh.mapped_finger_mesh`: a square grid per layer mapped onto the disk, five
tets per hex cell with the parity-alternating split, the split that locks least at ν = 0.48), but
scales each layer's disk radially to the surface: the cross-section radius in each node's
direction comes from casting a horizontal ray from the finger axis onto the surface. This needs
every cross-section to be star-shaped about the axis (one crossing per ray), which fingers are;
anything else is rejected. As for the built-in finger, cross-sections near the apex are kept at
least ``min_tip_scale`` of the widest one in the same direction so the tip's tets do not degenerate.
"""

from __future__ import annotations

import functools
import logging
import math
from pathlib import Path

import numpy as np

from softact.errors import InputError
from softact.sim.mesh import TetMesh, _orient, mapped_finger_mesh, tet_volumes

log = logging.getLogger(__name__)



def read_obj(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Vertices ``(V, 3)`` and triangles ``(F, 3)`` of a Wavefront OBJ (polygons fan-triangulated).

    Raises:
        InputError: Unreadable file, no faces, or a face index out of range.
    """
    path = Path(path)
    verts: list[list[float]] = []
    faces: list[list[int]] = []
    try:
        lines = path.read_text().splitlines()
    except OSError as exc:
        raise InputError(f"{path}: cannot read OBJ file ({exc})") from exc
    for n, line in enumerate(lines, 1):
        parts = line.split()
        if not parts:
            continue
        try:
            if parts[0] == "v":
                verts.append([float(x) for x in parts[1:4]])
            elif parts[0] == "f":
                idx = [int(p.split("/")[0]) for p in parts[1:]]
                idx = [i - 1 if i > 0 else len(verts) + i for i in idx]
                faces.extend([idx[0], idx[k], idx[k + 1]] for k in range(1, len(idx) - 1))
        except ValueError as exc:
            raise InputError(f"{path}:{n}: malformed OBJ record {line!r}") from exc
    v = np.asarray(verts, dtype=float).reshape(-1, 3)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if len(f) == 0:
        raise InputError(f"{path}: no faces")
    if f.min() < 0 or f.max() >= len(v):
        raise InputError(f"{path}: face index out of range (have {len(v)} vertices)")
    return v, f


def write_obj(path: str | Path, vertices: np.ndarray, faces: np.ndarray, header: str = "") -> None:
    """Write a triangle surface as OBJ (vertices in metres, 1-based faces), atomically."""
    from softact.fileio import write_text_atomic

    lines = [f"# {h}" for h in header.splitlines()] if header else []
    lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in vertices]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces]
    write_text_atomic(Path(path), "\n".join(lines) + "\n")


def check_closed_surface(faces: np.ndarray, source: str = "surface") -> None:
    """Raise :class:`InputError` unless every edge is shared by exactly two faces, with opposite directions."""
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    key = np.sort(e, axis=1)
    _, inv, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    if np.any(counts != 2):
        raise InputError(f"{source}: not a closed surface ({int(np.sum(counts != 2))} edges not shared by exactly two faces)")
    forward = (e[:, 0] < e[:, 1]).astype(int)
    if np.any(np.bincount(inv.ravel(), weights=forward) != 1):
        raise InputError(f"{source}: faces are not consistently oriented")


def ray_hits(origins: np.ndarray, directions: np.ndarray, vertices: np.ndarray, faces: np.ndarray,
             eps: float = 1e-9) -> tuple[np.ndarray, np.ndarray]:
    """Distances along rays to a triangle surface (Möller–Trumbore).

    Args:
        origins, directions: ``(R, 3)`` ray origins (m) and unit directions.
        vertices, faces: The triangle surface.
        eps: Tolerance of the barycentric tests (so rays through edges and vertices hit).

    Returns:
        ``(t, hit)``: ``(R, F)`` distances (m) and the mask of forward hits.
    """
    tri = vertices[faces]
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    pvec = np.cross(directions[:, None, :], e2[None])  # (R, F, 3)
    det = np.einsum("fi,rfi->rf", e1, pvec)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / det
        tvec = origins[:, None, :] - tri[None, :, 0]
        u = np.einsum("rfi,rfi->rf", tvec, pvec) * inv
        qvec = np.cross(tvec, e1[None])
        v = np.einsum("ri,rfi->rf", directions, qvec) * inv
        t = np.einsum("fi,rfi->rf", e2, qvec) * inv
        hit = (np.abs(det) > 1e-18) & (u >= -eps) & (v >= -eps) & (u + v <= 1 + eps) & (t > 0)
    return t, hit


def section_radii(theta: np.ndarray, z: np.ndarray, vertices: np.ndarray, faces: np.ndarray, *,
                  source: str = "surface", chunk: int = 256) -> np.ndarray:
    """Distance from the axis point ``(0, 0, z)`` to the surface along direction ``theta``, ``(N,)``, m.

    Raises:
        InputError: A ray that misses the surface (the axis is outside) or crosses it more than
            once (the cross-section is not star-shaped about the axis).
    """
    origins = np.stack([np.zeros_like(theta), np.zeros_like(theta), z], axis=-1)
    dirs = np.stack([np.cos(theta), np.sin(theta), np.zeros_like(theta)], axis=-1)
    scale = float(np.ptp(vertices, axis=0).max())
    out = np.empty(len(theta))
    for s in range(0, len(theta), chunk):
        t, hit = ray_hits(origins[s:s + chunk], dirs[s:s + chunk], vertices, faces)
        for k in range(len(t)):
            d = np.sort(t[k][hit[k]])
            if len(d) == 0:
                raise InputError(f"{source}: the finger axis at z = {z[s + k]:.4g} m is not inside the surface")
            # A ray through a shared edge or vertex hits several faces at one distance: count crossings.
            crossings = 1 + int(np.sum(np.diff(d) > 1e-7 * scale))
            if crossings != 1:
                raise InputError(f"{source}: the cross-section at z = {z[s + k]:.4g} m is not star-shaped about "
                                 f"the finger axis (a ray crosses the surface {crossings} times)")
            out[s + k] = d[-1]
    return out


def tetrahedralize_finger_surface(vertices: np.ndarray, faces: np.ndarray, cell: float, *,
                                  min_tip_scale: float = 0.35, source: str = "surface") -> TetMesh:
    """Tet mesh filling a closed finger surface (see the module docstring).

    Args:
        vertices: ``(V, 3)`` surface vertices, m, finger frame (base plane z = 0, axis +z).
        faces: ``(F, 3)`` triangles, consistently oriented.
        cell: Target grid edge, m: ``round(2 R / cell)`` cells across (R the largest distance of a
            vertex from the axis; at least 2) and ``round(L / cell)`` along (at least 2).
        min_tip_scale: Smallest cross-section near the apex, as a fraction of the widest one in
            the same direction.
        source: Name for error messages.

    Raises:
        InputError: Open or inconsistently oriented surface, a base not on z = 0, a non-positive
            cell, a cross-section that is not star-shaped about the axis, or one so far from round
            that the radial scaling inverts tets (sharp corners).
    """
    if not (cell > 0 and math.isfinite(cell)):
        raise InputError(f"{source}: cell must be a positive length in metres, got {cell}")
    vertices = np.asarray(vertices, dtype=float)
    faces = np.asarray(faces, dtype=np.int64)
    check_closed_surface(faces, source)
    zmin, length = float(vertices[:, 2].min()), float(vertices[:, 2].max())
    if abs(zmin) > 1e-6 or length <= 0:
        raise InputError(f"{source}: the finger's base must lie on z = 0 with the finger along +z (m); "
                         f"z spans [{zmin:.6g}, {length:.6g}]")
    r_max = float(np.hypot(vertices[:, 0], vertices[:, 1]).max())
    n_xy = max(2, round(2 * r_max / cell))
    n_z = max(2, round(length / cell))
    pad = 1e-4 * length  # cast just inside the base and apex planes, not along the caps

    def section_radius(theta: np.ndarray, z: np.ndarray) -> np.ndarray:
        key = np.round(np.stack([theta, z], axis=-1), 12)
        uniq, inv = np.unique(key, axis=0, return_inverse=True)
        radius = section_radii(uniq[:, 0], np.clip(uniq[:, 1], pad, length - pad), vertices, faces, source=source)
        radius = radius[inv.ravel()]
        # Near the apex keep at least min_tip_scale of the widest section in that direction.
        directions, d_inv = np.unique(key[:, 0], return_inverse=True)
        widest = np.zeros(len(directions))
        np.maximum.at(widest, d_inv.ravel(), radius)
        return np.maximum(radius, min_tip_scale * widest[d_inv.ravel()])

    try:
        mesh = mapped_finger_mesh(n_xy, n_z, length, section_radius)
    except ValueError as exc:
        raise InputError(f"{source}: {exc}") from exc
    vol = mesh.tet_volumes()
    log.info("%s: %d nodes, %d tets (%d x %d x %d cells), volume %.4g m^3", source, len(mesh.vertices),
             len(mesh.tets), n_xy, n_xy, n_z, float(vol.sum()))
    return mesh


def surface_volume(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Enclosed volume of a closed, outward-oriented triangle surface (divergence theorem), m³."""
    a, b, c = (vertices[faces[:, i]] for i in range(3))
    return float(np.einsum("ij,ij->", a, np.cross(b, c)) / 6.0)


def _read_npz(path: Path) -> dict[str, np.ndarray]:
    try:
        with np.load(path, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    except (OSError, ValueError) as exc:
        raise InputError(f"{path}: cannot read NPZ mesh ({exc})") from exc


def _require_shape(arr: np.ndarray, cols: int, key: str, path: Path) -> np.ndarray:
    if arr.ndim != 2 or arr.shape[1] != cols:
        raise InputError(f"{path}: key '{key}' must have shape (N, {cols}), got {arr.shape}")
    return arr


MAX_FINGER_EXTENT = 0.5
"""Largest plausible finger mesh extent (length along z, or distance of a vertex from the axis), m:
a larger one was almost surely written in mm (the simulator's ``MAX_SIM_LENGTH``)."""


def check_finger_extent(vertices: np.ndarray, source: str) -> None:
    """Raise InputError unless ``vertices (V, 3)`` span a hand-scale finger (at most ``MAX_FINGER_EXTENT`` m).

    Checked before tetrahedralising: a finger in mm meshed at a cell in m would take hours.
    """
    if not np.all(np.isfinite(vertices)):
        raise InputError(f"{source}: key 'vertices' holds non-finite coordinates (m expected)")
    length = float(np.ptp(vertices[:, 2])) if len(vertices) else 0.0
    r_max = float(np.hypot(vertices[:, 0], vertices[:, 1]).max()) if len(vertices) else 0.0
    if max(length, r_max) > MAX_FINGER_EXTENT:
        raise InputError(f"{source}: the finger spans {length:.4g} m along z and {r_max:.4g} m from its axis; "
                         f"must be <= {MAX_FINGER_EXTENT} m (a hand-scale finger in metres; mm given?)")


@functools.lru_cache(maxsize=16)
def _load_cached(path: str, mtime: float, cell: float) -> TetMesh:
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix == ".obj":
        verts, faces = read_obj(p)
        check_finger_extent(verts, str(p))
        return tetrahedralize_finger_surface(verts, faces, cell, source=str(p))
    if suffix != ".npz":
        raise InputError(f"{p}: unsupported finger mesh format '{suffix}' (expected .obj or .npz)")
    data = _read_npz(p)
    if "vertices" not in data:
        raise InputError(f"{p}: missing key 'vertices' (N, 3), m")
    verts = _require_shape(np.asarray(data["vertices"], dtype=float), 3, "vertices", p)
    check_finger_extent(verts, str(p))
    if "tets" in data:
        tets = _require_shape(np.asarray(data["tets"], dtype=np.int64), 4, "tets", p)
        if tets.min() < 0 or tets.max() >= len(verts):
            raise InputError(f"{p}: 'tets' index out of range (have {len(verts)} vertices)")
        tets = _orient(verts, tets)
        if np.any(tet_volumes(verts, tets) <= 0):
            raise InputError(f"{p}: degenerate (zero-volume) tets")
        return TetMesh(verts, tets)
    if "faces" in data:
        faces = _require_shape(np.asarray(data["faces"], dtype=np.int64), 3, "faces", p)
        return tetrahedralize_finger_surface(verts, faces, cell, source=str(p))
    raise InputError(f"{p}: expected key 'tets' (T, 4) or 'faces' (F, 3) beside 'vertices'")


def load_finger_mesh(path: str | Path, cell: float) -> TetMesh:
    """Tet mesh of a finger from a file in the finger frame (see the module docstring).

    Relative paths are tried from the working directory, then from the repository root (so
    ``meshes/finger_tapered.obj`` works from anywhere inside a checkout). Results are cached
    per (file, modification time, cell).

    Raises:
        InputError: Missing or unreadable file, wrong keys or shapes, an open surface, a mesh
            whose base is not on the plane ``z = 0``, or one larger than ``MAX_FINGER_EXTENT`` (mm?).
    """
    p = Path(path)
    if not p.is_absolute() and not p.exists():
        p = Path(__file__).resolve().parents[2] / p
    if not p.exists():
        raise InputError(f"finger.mesh: file not found: {path}")
    mesh = _load_cached(str(p.resolve()), p.stat().st_mtime, float(cell))
    zmin = float(mesh.vertices[:, 2].min())
    if abs(zmin) > 1e-6:
        raise InputError(f"{p}: the finger's base must lie on z = 0 (finger frame, m); lowest vertex at z = {zmin:.6g}")
    return mesh


def tapered_finger_surface(*, base_radius: float = 0.009, tip_radius: float = 0.007, length: float = 0.088,
                           aspect: float = 0.85, rings: int = 24, segments: int = 24,
                           dome_rings: int = 6) -> tuple[np.ndarray, np.ndarray]:
    """Closed surface of a tapered finger with an elliptical cross-section and a domed tip (finger frame).

    The half-width along x (the flexion axis) tapers linearly from ``base_radius`` at ``z = 0`` to
    ``tip_radius`` where the dome starts; the half-thickness along y is ``aspect`` times the
    half-width; the dome is a half-ellipsoid of height ``tip_radius`` ending at ``z = length``.

    Returns:
        ``(vertices (V, 3), faces (F, 3))`` in metres, outward-oriented, with a flat base cap.
    """
    if not (0 < tip_radius <= base_radius and length > tip_radius and 0 < aspect <= 1):
        raise InputError("tapered_finger_surface: need 0 < tip_radius <= base_radius, length > tip_radius, 0 < aspect <= 1")
    z_dome = length - tip_radius
    theta = 2 * np.pi * np.arange(segments) / segments
    zs = list(np.linspace(0.0, z_dome, rings + 1))
    scales = [1.0] * len(zs)
    for k in range(1, dome_rings):
        phi = 0.5 * np.pi * k / dome_rings
        zs.append(z_dome + tip_radius * np.sin(phi))
        scales.append(np.cos(phi))
    verts = []
    for z, s in zip(zs, scales):
        r = base_radius + (tip_radius - base_radius) * min(z, z_dome) / z_dome
        verts.extend([s * r * np.cos(t), s * aspect * r * np.sin(t), z] for t in theta)
    n_ring = len(zs)
    base_centre, apex = len(verts), len(verts) + 1
    verts.append([0.0, 0.0, 0.0])
    verts.append([0.0, 0.0, length])
    faces = []
    for i in range(n_ring - 1):
        for j in range(segments):
            a, b = i * segments + j, i * segments + (j + 1) % segments
            c, d = a + segments, b + segments
            faces += [[a, b, d], [a, d, c]]
    for j in range(segments):
        faces.append([base_centre, (j + 1) % segments, j])
        top = (n_ring - 1) * segments
        faces.append([top + j, top + (j + 1) % segments, apex])
    return np.asarray(verts, dtype=float), np.asarray(faces, dtype=np.int64)
