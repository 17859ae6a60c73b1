"""Force closure of point contacts with Coulomb friction (linearised friction cones).

Each contact ``i`` at ``p_i`` with inward unit normal ``n_i`` (pointing into the object) and
friction coefficient ``μ`` contributes ``m`` primitive forces on the edges of a friction pyramid,
``f_il = n_i + μ t_il``, and primitive wrenches ``w_il = (f_il, (p_i − c) × f_il / ρ)`` (torque
scaled by a characteristic length ``ρ`` so that both parts share units). The grasp is in force
closure iff the origin of wrench space lies strictly inside the convex hull of the ``w_il``
(Ferrari & Canny 1992; Murray, Li & Sastry 1994, §5.4). Two tests:

* :func:`force_closure_lp` — an LP (scipy ``linprog``): maximise ``t`` subject to
  ``W λ = 0, Σλ = 1, λ ≥ t``. The origin is interior iff ``rank W`` is full and ``t* > 0``.
* :func:`ferrari_canny` — the radius of the largest origin-centred ball inside the hull (the
  ε-quality), from ``scipy.spatial.ConvexHull``; negative when the origin is outside.

Works in 3-D (wrenches in R⁶) and in the plane (contacts ``(n, 2)``, wrenches ``(f_x, f_y, τ_z)``).
"""

from __future__ import annotations

import numpy as np

from softact.errors import InputError


def _tangent_basis(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    a = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    t1 = np.cross(n, a)
    t1 /= np.linalg.norm(t1)
    return t1, np.cross(n, t1)


def primitive_wrenches(
    points: np.ndarray, normals: np.ndarray, mu: float, *, num_edges: int = 8,
    center: np.ndarray | None = None, torque_scale: float | None = None,
) -> np.ndarray:
    """Primitive contact wrenches of linearised friction cones.

    Args:
        points: ``(n, d)`` contact points, m (``d`` = 2 or 3).
        normals: ``(n, d)`` inward contact normals (need not be unit; normalised here).
        mu: Coulomb friction coefficient (>= 0).
        num_edges: Pyramid edges per 3-D cone (the planar cone always has 2).
        center: Torque reference point, m; defaults to the centroid of ``points``.
        torque_scale: ``ρ`` in m; defaults to the largest distance from ``center`` to a contact.

    Returns:
        ``(n * edges, 6)`` in 3-D or ``(n * 2, 3)`` in the plane (``n`` rows for ``μ = 0``).
    """
    p = np.asarray(points, dtype=float)
    nrm = np.asarray(normals, dtype=float)
    if p.ndim != 2 or p.shape != nrm.shape or p.shape[1] not in (2, 3):
        raise InputError(f"force closure: points and normals must both be (n, 2) or (n, 3), got {p.shape} and {nrm.shape}")
    if mu < 0:
        raise InputError(f"force closure: friction coefficient mu must be >= 0, got {mu}")
    lens = np.linalg.norm(nrm, axis=1)
    if np.any(lens < 1e-12):
        raise InputError("force closure: a contact normal has zero length")
    nrm = nrm / lens[:, None]
    c = p.mean(axis=0) if center is None else np.asarray(center, dtype=float)
    arm = p - c
    rho = float(torque_scale) if torque_scale is not None else max(float(np.linalg.norm(arm, axis=1).max()), 1e-9)
    rows = []
    for i in range(p.shape[0]):
        if p.shape[1] == 3:
            if mu == 0:
                forces = [nrm[i]]
            else:
                t1, t2 = _tangent_basis(nrm[i])
                ang = 2 * np.pi * np.arange(num_edges) / num_edges
                forces = [nrm[i] + mu * (np.cos(a) * t1 + np.sin(a) * t2) for a in ang]
            for f in forces:
                rows.append(np.concatenate([f, np.cross(arm[i], f) / rho]))
        else:
            t = np.array([-nrm[i, 1], nrm[i, 0]])
            forces = [nrm[i]] if mu == 0 else [nrm[i] + mu * t, nrm[i] - mu * t]
            for f in forces:
                rows.append(np.array([f[0], f[1], (arm[i, 0] * f[1] - arm[i, 1] * f[0]) / rho]))
    return np.array(rows)


def force_closure_lp(points: np.ndarray, normals: np.ndarray, mu: float, *, num_edges: int = 8, tol: float = 1e-9) -> tuple[bool, float]:
    """LP test of force closure.

    Args:
        points: ``(n, d)`` contact points, m.
        normals: ``(n, d)`` inward contact normals.
        mu: Friction coefficient.
        num_edges: Pyramid edges per 3-D cone.
        tol: Margin below which ``t*`` counts as zero.

    Returns:
        ``(closed, t*)``: whether the grasp is in force closure and the LP margin (the smallest
        convex weight of a strictly positive combination summing to zero; 0 when none exists).
    """
    from scipy.optimize import linprog

    W = primitive_wrenches(points, normals, mu, num_edges=num_edges).T  # (dim, m)
    dim, m = W.shape
    if np.linalg.matrix_rank(W, tol=1e-9) < dim:
        return False, 0.0
    # Variables [λ (m), t]; maximise t.
    c = np.zeros(m + 1)
    c[-1] = -1.0
    a_eq = np.zeros((dim + 1, m + 1))
    a_eq[:dim, :m] = W
    a_eq[dim, :m] = 1.0
    b_eq = np.zeros(dim + 1)
    b_eq[dim] = 1.0
    a_ub = np.hstack([-np.eye(m), np.ones((m, 1))])  # t - λ_i <= 0
    res = linprog(c, A_ub=a_ub, b_ub=np.zeros(m), A_eq=a_eq, b_eq=b_eq, bounds=[(0, None)] * m + [(None, None)], method="highs")
    if res.status != 0:
        return False, 0.0
    t = float(res.x[-1])
    return t > tol, max(t, 0.0)


def ferrari_canny(points: np.ndarray, normals: np.ndarray, mu: float, *, num_edges: int = 8) -> float:
    """Ferrari–Canny ε-quality: signed distance from the origin to the hull boundary of the wrenches.

    Positive (the radius of the largest origin-centred ball inside the hull) iff in force closure;
    ``-inf`` when the wrenches do not span wrench space (degenerate hull).

    Args:
        points: ``(n, d)`` contact points, m.
        normals: ``(n, d)`` inward contact normals.
        mu: Friction coefficient.
        num_edges: Pyramid edges per 3-D cone.
    """
    from scipy.spatial import ConvexHull, QhullError

    W = primitive_wrenches(points, normals, mu, num_edges=num_edges)
    if W.shape[0] <= W.shape[1] or np.linalg.matrix_rank(W, tol=1e-9) < W.shape[1]:
        return float("-inf")
    try:
        hull = ConvexHull(W)
    except QhullError:
        return float("-inf")
    # Facet equations: a·x + b <= 0 inside, |a| = 1; the origin's signed distance is -b.
    return float(np.min(-hull.equations[:, -1]))
