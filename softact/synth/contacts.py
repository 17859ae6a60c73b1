"""Contacts of a posed hand on an object, and contact forces that balance the object.

Contact points are hand vertices that touch the object (signed distance below a threshold),
thinned to a few well-separated points per touching phalanx. Forces come from a non-negative
least-squares problem over a linearised friction pyramid (4 edges, inscribed in the Coulomb
cone), so every force is inside its friction cone by construction.
"""

from __future__ import annotations

import logging

import numpy as np
from scipy.optimize import nnls

log = logging.getLogger(__name__)

GRAVITY = np.array([0.0, 0.0, -9.81])
"""Gravitational acceleration in the world frame, m/s²."""


def select_contacts(
    hand_vertices: np.ndarray,
    vertex_segment: np.ndarray,
    object_distance: np.ndarray,
    *,
    threshold: float = 0.0008,
    per_segment: int = 3,
    min_separation: float = 0.005,
) -> np.ndarray:
    """Indices of hand vertices that act as contacts.

    Per segment (phalanx or palm), the touching vertices (object signed distance < ``threshold``)
    are thinned by farthest-point sampling from the deepest one, keeping at most ``per_segment``
    points at least ``min_separation`` apart.

    Args:
        hand_vertices: ``(V, 3)`` posed hand vertices, m.
        vertex_segment: ``(V,)`` segment id of each vertex.
        object_distance: ``(V,)`` signed distance of each vertex to the object, m.
        threshold: Contact distance, m.
        per_segment: Maximum contacts per segment.
        min_separation: Minimum spacing of the contacts of one segment, m.

    Returns:
        Sorted vertex indices ``(k,)``.
    """
    chosen: list[int] = []
    touching = np.flatnonzero(object_distance < threshold)
    for seg in np.unique(vertex_segment[touching]):
        idx = touching[vertex_segment[touching] == seg]
        picks = [int(idx[np.argmin(object_distance[idx])])]
        dmin = np.linalg.norm(hand_vertices[idx] - hand_vertices[picks[0]], axis=1)
        while len(picks) < per_segment:
            far = int(np.argmax(dmin))
            if dmin[far] < min_separation:
                break
            picks.append(int(idx[far]))
            dmin = np.minimum(dmin, np.linalg.norm(hand_vertices[idx] - hand_vertices[idx[far]], axis=1))
        chosen += picks
    return np.array(sorted(chosen), dtype=np.int64)


def tangent_basis(normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit tangents ``(k, 3)`` orthogonal to each unit normal and to each other."""
    n = np.asarray(normals, dtype=np.float64)
    helper = np.where(np.abs(n[:, :1]) < 0.9, np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 1.0, 0.0]]))
    t1 = np.cross(n, helper)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    return t1, np.cross(n, t1)


def solve_contact_forces(
    points: np.ndarray,
    normals: np.ndarray,
    center: np.ndarray,
    wrench: np.ndarray,
    *,
    friction: float = 0.8,
    min_normal_force: float = 0.0,
    torque_scale: float = 0.05,
    regularisation: float = 1e-2,
) -> tuple[np.ndarray, float]:
    """Forces applied *by the hand on the object* at each contact that produce a target wrench.

    Each force is ``f_i = Σ_k c_ik g_ik`` with generators ``g_ik = −n_i + μ t_ik`` for the four
    tangent directions ``±t1, ±t2`` (a pyramid inscribed in the friction cone, ``‖f_t‖ ≤ μ f_n``)
    and ``c_ik ≥ min_normal_force / 4``, so every normal force is at least the squeeze force.
    The coefficients minimise ``‖A c − w‖² + ρ² ‖c‖²`` (NNLS), torque rows divided by
    ``torque_scale`` so force and torque residuals weigh alike. A small ρ makes the wrench nearly
    exact (relative error ~ρ²) while the penalty picks the minimum-norm, i.e. evenly spread, load.

    Args:
        points: ``(k, 3)`` contact points, m.
        normals: ``(k, 3)`` outward unit normals of the object at the contacts.
        center: ``(3,)`` object centre of mass, m.
        wrench: ``(6,)`` required net force (N) and torque about ``center`` (N·m) from the hand.
        friction: Coulomb coefficient μ of the pyramid.
        min_normal_force: Minimum normal (squeeze) force per contact, N.
        torque_scale: Length (m) that converts torques to force units in the objective.
        regularisation: ρ, keeps forces small and the solution unique.

    Returns:
        ``forces (k, 3)`` on the object (N) and the wrench residual ``‖A f − w‖`` in scaled
        units (N; torque rows divided by ``torque_scale``).
    """
    p = np.asarray(points, dtype=np.float64)
    n = np.asarray(normals, dtype=np.float64)
    k = len(p)
    w = np.asarray(wrench, dtype=np.float64).copy()
    if k == 0:
        return np.zeros((0, 3)), float(np.linalg.norm(np.concatenate([w[:3], w[3:] / torque_scale])))
    t1, t2 = tangent_basis(n)
    gens = np.stack([-n + friction * t1, -n - friction * t1, -n + friction * t2, -n - friction * t2], axis=1)  # (k, 4, 3)
    g = gens.reshape(-1, 3)
    arm = np.repeat(p - center, 4, axis=0)
    a = np.concatenate([g.T, np.cross(arm, g).T / torque_scale], axis=0)  # (6, 4k)
    target = np.concatenate([w[:3], w[3:] / torque_scale])
    base = np.full(4 * k, min_normal_force / 4.0)
    rhs = target - a @ base
    # Penalise the coefficients above the squeeze floor (c − base ≥ 0): minimum-norm extra load.
    a_aug = np.concatenate([a, regularisation * np.eye(4 * k)], axis=0)
    rhs_aug = np.concatenate([rhs, np.zeros(4 * k)])
    c, _ = nnls(a_aug, rhs_aug, maxiter=50 * 4 * k)
    coef = c + base
    forces = np.einsum("km,kmj->kj", coef.reshape(k, 4), gens)
    residual = float(np.linalg.norm(a @ coef - target))
    return forces, residual
