"""Grasped objects of the study (Sauser et al. §4.3) as signed-distance shapes.

Each object is a rigid body with a closest-point query in its own frame: cylinders (cans) have
their axis along local z, boxes are axis-aligned in the local frame. Masses are those of empty
cans, a cardboard box and a plastic ruler (30 g; the paper gives none).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from softact.errors import InputError


@dataclass(kw_only=True, frozen=True)
class GraspObject:
    """A rigid object held by the hand."""

    name: str
    """Identifier used on the command line (small_can, big_can, box, ruler)."""
    kind: str
    """``"cylinder"`` or ``"box"``."""
    size: tuple[float, float, float]
    """Cylinder: (radius, radius, height); box: full extents (x, y, z); m."""
    mass: float
    """Mass, kg."""
    perturbations: tuple[str, ...]
    """Perturbation modes of the teacher: ``"sweep"`` (side to side, along palm y) and/or ``"pitch"``."""
    pitch_axis: tuple[float, float, float] = (0.0, 1.0, 0.0)
    """Axis of the pitching torque in the palm frame (cans and box: forward/backward about y)."""
    pitch_scale: float = 1.0
    """Multiplier on the study's pitching torque amplitude for this object."""
    held_at_centre: bool = False
    """Grip the object at its centre of mass (the fingertip contact height) instead of standing it
    just above the palm. Used for the ruler: gripped near its lower end under gravity it is an
    inverted pendulum whose centre of mass sits 11 cm above the contacts. The palm has no collision
    shape, so the ruler's lower half passes through the palm plane."""

    def inertia(self) -> np.ndarray:
        """Principal moments of inertia in the local frame, kg·m² (solid shape)."""
        m = self.mass
        if self.kind == "cylinder":
            r, _, h = self.size
            ixx = m * (3 * r * r + h * h) / 12.0
            return np.array([ixx, ixx, 0.5 * m * r * r])
        x, y, z = self.size
        return m / 12.0 * np.array([y * y + z * z, x * x + z * z, x * x + y * y])

    def closest(self, p_local: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Signed distance and outward unit normal at points in the object frame.

        Args:
            p_local: ``(n, 3)`` points, m.

        Returns:
            ``(sdf (n,), normal (n, 3))``; ``sdf < 0`` inside.
        """
        p = np.asarray(p_local, dtype=float)
        if self.kind == "cylinder":
            r, _, h = self.size
            rad = np.hypot(p[:, 0], p[:, 1])
            radial = np.where(rad[:, None] > 1e-12, np.stack([p[:, 0], p[:, 1], np.zeros_like(rad)], 1) / np.maximum(rad, 1e-12)[:, None], np.array([1.0, 0.0, 0.0]))
            d_side = rad - r
            d_cap = np.abs(p[:, 2]) - h / 2
            zn = np.stack([np.zeros_like(rad), np.zeros_like(rad), np.sign(p[:, 2]) + (p[:, 2] == 0)], 1)
            outside = (d_side > 0) & (d_cap > 0)
            sdf = np.where(outside, np.hypot(np.maximum(d_side, 0), np.maximum(d_cap, 0)), np.maximum(d_side, d_cap))
            normal = np.where((d_side >= d_cap)[:, None], radial, zn)
            corner = np.hypot(np.maximum(d_side, 0), np.maximum(d_cap, 0))
            cn = (radial * np.maximum(d_side, 0)[:, None] + zn * np.maximum(d_cap, 0)[:, None]) / np.maximum(corner, 1e-12)[:, None]
            normal = np.where(outside[:, None], cn, normal)
            return sdf, normal
        half = np.asarray(self.size) / 2
        q = np.abs(p) - half
        outside_len = np.linalg.norm(np.maximum(q, 0), axis=1)
        inside = np.minimum(q.max(axis=1), 0)
        sdf = outside_len + inside
        sgn = np.where(p >= 0, 1.0, -1.0)
        face = np.zeros_like(p)
        face[np.arange(p.shape[0]), q.argmax(axis=1)] = 1.0
        out_n = np.maximum(q, 0) / np.maximum(outside_len, 1e-12)[:, None]
        normal = np.where((outside_len > 0)[:, None], out_n, face) * sgn
        return sdf, normal


OBJECTS: dict[str, GraspObject] = {
    "small_can": GraspObject(name="small_can", kind="cylinder", size=(0.0285, 0.0285, 0.146), mass=0.04, perturbations=("sweep", "pitch")),
    "big_can": GraspObject(name="big_can", kind="cylinder", size=(0.0325, 0.0325, 0.117), mass=0.045, perturbations=("sweep", "pitch")),
    "box": GraspObject(name="box", kind="box", size=(0.06, 0.03, 0.06), mass=0.03, perturbations=("sweep", "pitch")),
    "ruler": GraspObject(name="ruler", kind="box", size=(0.014, 0.03, 0.316), mass=0.03, perturbations=("pitch",), pitch_axis=(1.0, 0.0, 0.0), pitch_scale=0.4, held_at_centre=True),
}
"""The paper's four objects. The box stands on a 6 × 3 cm face and is held across a 6 cm side
(similar in size to the small can, as the paper's reuse pairs assume); the ruler (1.4 × 31.6 cm,
3 cm wide assumed) is held vertically at its middle across its 1.4 cm side and pitched to either side
(about the grip axis x, resisted by the index–middle pair), with a smaller torque than the cans."""


def get_object(name: str) -> GraspObject:
    """Look up an object by name.

    Raises:
        InputError: Unknown name (the message lists the known ones).
    """
    if name not in OBJECTS:
        raise InputError(f"unknown object {name!r}; expected one of {sorted(OBJECTS)}")
    return OBJECTS[name]
