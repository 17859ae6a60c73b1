"""Plane fitting and similarity (Procrustes / Umeyama) alignment of point sets."""

from __future__ import annotations

import numpy as np

from softact.errors import InputError


def fit_plane(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares plane through points.

    Args:
        points: ``(N, 3)``, N ≥ 3.

    Returns:
        ``(centroid (3,), unit normal (3,))``; the normal's sign is arbitrary.

    Raises:
        InputError: Fewer than 3 points, or a non-finite coordinate.
    """
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    if p.shape[0] < 3:
        raise InputError(f"fit_plane: need at least 3 points, got {p.shape[0]}")
    if not np.all(np.isfinite(p)):
        raise InputError("fit_plane: points contain a non-finite (NaN or inf) coordinate")
    c = p.mean(axis=0)
    _, _, vt = np.linalg.svd(p - c, full_matrices=False)
    return c, vt[-1] / np.linalg.norm(vt[-1])


def rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation taking direction ``a`` onto direction ``b``, ``(3, 3)``."""
    a = np.asarray(a, dtype=float) / np.linalg.norm(a)
    b = np.asarray(b, dtype=float) / np.linalg.norm(b)
    v = np.cross(a, b)
    c = float(np.dot(a, b))
    if c < -1.0 + 1e-12:
        # Opposite directions: rotate by π about any axis orthogonal to a.
        axis = np.cross(a, [1.0, 0.0, 0.0])
        if np.linalg.norm(axis) < 1e-6:
            axis = np.cross(a, [0.0, 1.0, 0.0])
        axis /= np.linalg.norm(axis)
        return 2.0 * np.outer(axis, axis) - np.eye(3)
    vx = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    return np.eye(3) + vx + vx @ vx / (1.0 + c)


def procrustes(
    source: np.ndarray, target: np.ndarray, *, scale: bool = True, weights: np.ndarray | None = None
) -> tuple[float, np.ndarray, np.ndarray]:
    """Similarity transform minimising ``Σ w ‖s R x + t − y‖²`` (Umeyama 1991).

    Args:
        source: ``(N, D)`` points x.
        target: ``(N, D)`` corresponding points y.
        scale: Estimate the scale ``s`` (else ``s = 1``).
        weights: Optional ``(N,)`` non-negative weights.

    Returns:
        ``(s, R (D, D) proper rotation, t (D,))``.

    Raises:
        InputError: Source and target of different shapes, or bad weights.
    """
    x = np.asarray(source, dtype=float)
    y = np.asarray(target, dtype=float)
    if x.shape != y.shape or x.ndim != 2:
        raise InputError(f"procrustes: source {x.shape} and target {y.shape} must be equal (N, D)")
    w = np.ones(x.shape[0]) if weights is None else np.asarray(weights, dtype=float)
    if w.shape != (x.shape[0],) or not np.all(np.isfinite(w)) or np.any(w < 0) or not w.sum() > 0:
        raise InputError(f"procrustes: weights must be ({x.shape[0]},) finite, non-negative and not all zero, "
                         f"got shape {w.shape}")
    w = w / w.sum()
    mx = w @ x
    my = w @ y
    xc, yc = x - mx, y - my
    cov = (yc * w[:, None]).T @ xc
    u, sig, vt = np.linalg.svd(cov)
    d = np.ones(x.shape[1])
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        d[-1] = -1.0
    rot = u @ np.diag(d) @ vt
    var_x = float(w @ np.sum(xc**2, axis=1))
    s = float(np.sum(sig * d) / var_x) if scale and var_x > 0 else 1.0
    t = my - s * rot @ mx
    return s, rot, t
