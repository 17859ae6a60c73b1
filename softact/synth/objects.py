"""Analytic rigid objects for the virtual demos: signed distance, normals, mesh, mass, inertia.

Every object is described in its own frame with the origin at its centre of mass and the
symmetry axis along +z. Distances in m, masses in kg, inertia in kg·m² about the centre of mass.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from softact.errors import InputError


@dataclass(frozen=True, eq=False)
class RigidObject:
    """A rigid object with an analytic signed distance function.

    Attributes:
        kind: ``"cylinder"``, ``"sphere"``, ``"bulb"`` or ``"box"``.
        params: Shape parameters in m (see :func:`make_object`).
        mass: kg.
        inertia: ``(3, 3)`` about the centre of mass in the object frame, kg·m².
        bottom: Height of the lowest point below the origin (m, positive): resting on a table
            at z = 0 the origin is at z = ``bottom``.
    """

    kind: str
    params: dict
    mass: float
    inertia: np.ndarray
    bottom: float

    def sdf(self, p: np.ndarray) -> np.ndarray:
        """Signed distance (negative inside), m, of object-frame points ``(n, 3)``."""
        p = np.asarray(p, dtype=np.float64)
        k = self.params
        if self.kind == "sphere":
            return np.linalg.norm(p, axis=1) - k["radius"]
        if self.kind == "cylinder":
            return _cylinder(p, k["radius"], k["height"] / 2, 0.0)
        if self.kind == "box":
            return _box(p, np.asarray(k["half_extents"]), k["rounding"])
        if self.kind == "bulb":
            zc = k["globe_center_z"]
            globe = np.linalg.norm(p - np.array([0.0, 0.0, zc]), axis=1) - k["globe_radius"]
            base = _cylinder(p - np.array([0.0, 0.0, k["base_center_z"]]), k["base_radius"], k["base_height"] / 2, 0.0)
            return np.minimum(globe, base)
        raise ValueError(f"unknown object kind {self.kind!r}")

    def normal(self, p: np.ndarray, h: float = 1e-6) -> np.ndarray:
        """Unit outward normals ``(n, 3)`` (central-difference gradient of the SDF)."""
        p = np.asarray(p, dtype=np.float64)
        g = np.stack([(self.sdf(p + h * e) - self.sdf(p - h * e)) / (2 * h) for e in np.eye(3)], axis=1)
        return g / np.maximum(np.linalg.norm(g, axis=1, keepdims=True), 1e-12)

    def mesh(self, resolution: int = 32) -> tuple[np.ndarray, np.ndarray]:
        """A closed triangle mesh ``(vertices (Vo, 3), faces (Fo, 3))`` of the object surface."""
        k = self.params
        if self.kind == "sphere":
            return _uv_sphere(k["radius"], resolution, resolution // 2)
        if self.kind == "cylinder":
            return _closed_cylinder(k["radius"], k["height"], resolution)
        if self.kind == "box":
            return _box_mesh(np.asarray(k["half_extents"]))
        if self.kind == "bulb":
            gv, gf = _uv_sphere(k["globe_radius"], resolution, resolution // 2)
            gv = gv + np.array([0.0, 0.0, k["globe_center_z"]])
            cv, cf = _closed_cylinder(k["base_radius"], k["base_height"], resolution)
            cv = cv + np.array([0.0, 0.0, k["base_center_z"]])
            return np.concatenate([gv, cv]), np.concatenate([gf, cf + len(gv)])
        raise ValueError(f"unknown object kind {self.kind!r}")


def make_object(kind: str, **params: float) -> RigidObject:
    """Build an object from its shape parameters (m) and mass (kg).

    Args:
        kind: One of ``"cylinder"`` (radius, height, mass), ``"sphere"`` (radius, mass),
            ``"box"`` (size, mass; a sharp-edged cube), ``"bulb"`` (globe_radius,
            base_radius, base_height, mass; a sphere on a short coaxial cylinder, base down).

    Raises:
        InputError: Unknown kind or a non-positive parameter.
    """
    for name, value in params.items():
        if not (isinstance(value, (int, float)) and np.isfinite(value) and value > 0):
            raise InputError(f"object parameter '{name}' must be a positive number (SI units), got {value!r}")
    m = float(params["mass"])
    if kind == "sphere":
        r = params["radius"]
        return RigidObject(kind, {"radius": r}, m, np.eye(3) * 0.4 * m * r * r, r)
    if kind == "cylinder":
        r, h = params["radius"], params["height"]
        ixx = m * (3 * r * r + h * h) / 12
        return RigidObject(kind, {"radius": r, "height": h}, m, np.diag([ixx, ixx, 0.5 * m * r * r]), h / 2)
    if kind == "box":
        a = params["size"]
        half = np.full(3, a / 2)
        return RigidObject(kind, {"half_extents": half.tolist(), "rounding": 0.0}, m, np.eye(3) * m * a * a / 6, a / 2)
    if kind == "bulb":
        rg, rb, hb = params["globe_radius"], params["base_radius"], params["base_height"]
        # Uniform density; z of the globe centre and base centre chosen so the COM is the origin.
        vg, vb = 4 / 3 * np.pi * rg**3, np.pi * rb * rb * hb
        z_base_c = hb / 2
        z_globe_c = hb + np.sqrt(max(rg * rg - rb * rb, 0.0))
        z_com = (vg * z_globe_c + vb * z_base_c) / (vg + vb)
        mg, mb = m * vg / (vg + vb), m * vb / (vg + vb)
        izz = 0.4 * mg * rg * rg + 0.5 * mb * rb * rb
        ixx = (0.4 * mg * rg * rg + mg * (z_globe_c - z_com) ** 2
               + mb * (3 * rb * rb + hb * hb) / 12 + mb * (z_base_c - z_com) ** 2)
        prm = {
            "globe_radius": rg, "base_radius": rb, "base_height": hb,
            "globe_center_z": z_globe_c - z_com, "base_center_z": z_base_c - z_com,
        }
        return RigidObject(kind, prm, m, np.diag([ixx, ixx, izz]), z_com)
    raise InputError(f"unknown object kind {kind!r}: expected cylinder, sphere, box or bulb")


def _cylinder(p: np.ndarray, r: float, half_h: float, rounding: float) -> np.ndarray:
    d = np.stack([np.linalg.norm(p[:, :2], axis=1) - r, np.abs(p[:, 2]) - half_h], axis=1)
    return np.minimum(d.max(axis=1), 0.0) + np.linalg.norm(np.maximum(d, 0.0), axis=1) - rounding


def _box(p: np.ndarray, half: np.ndarray, r: float) -> np.ndarray:
    q = np.abs(p) - (half - r)
    return np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0) - r


def _uv_sphere(r: float, n_lon: int, n_lat: int) -> tuple[np.ndarray, np.ndarray]:
    verts = [[0.0, 0.0, r]]
    for i in range(1, n_lat):
        th = np.pi * i / n_lat
        for j in range(n_lon):
            ph = 2 * np.pi * j / n_lon
            verts.append([r * np.sin(th) * np.cos(ph), r * np.sin(th) * np.sin(ph), r * np.cos(th)])
    verts.append([0.0, 0.0, -r])
    faces = []
    ring = lambda i, j: 1 + (i - 1) * n_lon + (j % n_lon)  # noqa: E731
    for j in range(n_lon):
        faces.append([0, ring(1, j), ring(1, j + 1)])
    for i in range(1, n_lat - 1):
        for j in range(n_lon):
            a, b, c, d = ring(i, j), ring(i, j + 1), ring(i + 1, j), ring(i + 1, j + 1)
            faces += [[a, c, d], [a, d, b]]
    last = len(verts) - 1
    for j in range(n_lon):
        faces.append([last, ring(n_lat - 1, j + 1), ring(n_lat - 1, j)])
    return np.array(verts), np.array(faces, dtype=np.int64)


def _closed_cylinder(r: float, h: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    ang = 2 * np.pi * np.arange(n) / n
    ring = np.stack([r * np.cos(ang), r * np.sin(ang)], axis=1)
    verts = np.concatenate([
        np.column_stack([ring, np.full(n, -h / 2)]), np.column_stack([ring, np.full(n, h / 2)]),
        [[0.0, 0.0, -h / 2], [0.0, 0.0, h / 2]],
    ])
    faces = []
    for j in range(n):
        k = (j + 1) % n
        faces += [[j, k, n + k], [j, n + k, n + j], [2 * n, k, j], [2 * n + 1, n + j, n + k]]
    return verts, np.array(faces, dtype=np.int64)


def _box_mesh(half: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    corners = np.array([[x, y, z] for z in (-1, 1) for y in (-1, 1) for x in (-1, 1)], dtype=float) * half
    quads = [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)]
    faces = [f for a, b, c, d in quads for f in ((a, b, c), (a, c, d))]
    return corners, np.array(faces, dtype=np.int64)
