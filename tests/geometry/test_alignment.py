"""Plane fit, Procrustes and rotation helpers."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from softact.errors import InputError
from softact.geometry import (
    fit_plane,
    matrix_to_quat,
    procrustes,
    quat_to_matrix,
    rotation_between,
)


def test_procrustes_recovers_similarity(rng: np.random.Generator) -> None:
    """A known rotation, scale and translation is recovered exactly from noiseless points."""
    x = rng.normal(size=(20, 3))
    rot = Rotation.random(random_state=3).as_matrix()
    y = 0.37 * x @ rot.T + np.array([0.1, -0.2, 0.3])
    s, r, t = procrustes(x, y)
    assert abs(s - 0.37) < 1e-10
    np.testing.assert_allclose(r, rot, atol=1e-10)
    np.testing.assert_allclose(t, [0.1, -0.2, 0.3], atol=1e-10)


def test_weighted_procrustes_ignores_zero_weight_outliers(rng: np.random.Generator) -> None:
    """With zero weight on corrupted pairs the weighted fit recovers the inliers' exact similarity; unweighted it does not."""
    x = rng.normal(size=(30, 3))
    rot = Rotation.random(random_state=4).as_matrix()
    y = 0.7 * x @ rot.T + np.array([0.2, -0.1, 0.4])
    y[:5] += rng.normal(scale=0.5, size=(5, 3))  # outliers
    w = np.r_[np.zeros(5), np.ones(25)]
    s, r, t = procrustes(x, y, weights=w)
    assert s == pytest.approx(0.7, abs=1e-12)
    np.testing.assert_allclose(r, rot, atol=1e-12)
    np.testing.assert_allclose(t, [0.2, -0.1, 0.4], atol=1e-12)
    assert abs(procrustes(x, y)[0] - 0.7) > 1e-3
    for bad in (np.ones(29), -w, np.zeros(30), np.full(30, np.nan)):
        with pytest.raises(InputError, match="weights must be"):
            procrustes(x, y, weights=bad)


def test_procrustes_reflection_safe(rng: np.random.Generator) -> None:
    """For mirrored data the rotation is proper (det +1) and is the best rotation: no brute-force search beats its cost."""
    from scipy.optimize import minimize

    x = rng.normal(size=(10, 3))
    x -= x.mean(axis=0)
    y = x * np.array([1.0, 1.0, -1.0])
    _, r, t = procrustes(x, y, scale=False)
    assert abs(np.linalg.det(r) - 1.0) < 1e-10
    np.testing.assert_allclose(t, 0.0, atol=1e-12)  # both sets are centred

    def cost(rotvec: np.ndarray) -> float:
        return float(np.sum((x @ Rotation.from_rotvec(rotvec).as_matrix().T - y) ** 2))

    samples = Rotation.random(5000, random_state=7).as_rotvec()
    costs = np.array([cost(v) for v in samples])
    refined = min(minimize(cost, samples[i], method="BFGS").fun for i in np.argsort(costs)[:5])
    found = float(np.sum((x @ r.T - y) ** 2))
    assert found <= refined + 1e-9
    assert found == pytest.approx(refined, abs=1e-6)
    assert cost(np.zeros(3)) > found + 1e-2  # the identity is not the answer


def test_fit_plane_normal(rng: np.random.Generator) -> None:
    """Points on a tilted plane give its normal up to sign."""
    n = np.array([1.0, 2.0, 2.0]) / 3.0
    basis = np.linalg.svd(np.eye(3) - np.outer(n, n))[0][:, :2]
    pts = rng.normal(size=(50, 2)) @ basis.T + 0.5 * n
    c, normal = fit_plane(pts)
    assert abs(abs(normal @ n) - 1.0) < 1e-10
    assert abs(c @ n - 0.5) < 1e-10


def test_rotation_between_and_quaternions(rng: np.random.Generator) -> None:
    """rotation_between maps a onto b (also antiparallel); quaternion round trip agrees with scipy."""
    for a, b in [(rng.normal(size=3), rng.normal(size=3)), (np.array([0, 0, 1.0]), np.array([0, 0, -1.0]))]:
        r = rotation_between(a, b)
        np.testing.assert_allclose(r @ (a / np.linalg.norm(a)), b / np.linalg.norm(b), atol=1e-10)
        assert abs(np.linalg.det(r) - 1) < 1e-10
    q = Rotation.random(5, random_state=1).as_quat()[:, [3, 0, 1, 2]]
    m = quat_to_matrix(q)
    np.testing.assert_allclose(m, Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_matrix(), atol=1e-12)
    q2 = matrix_to_quat(m)
    np.testing.assert_allclose(np.abs(np.sum(q2 * q, axis=1)), 1.0, atol=1e-10)


def test_bad_point_sets_raise_input_error() -> None:
    """Too few or non-finite points, or mismatched Procrustes sets, raise InputError naming the function."""
    with pytest.raises(InputError, match="fit_plane: need at least 3 points, got 2"):
        fit_plane(np.zeros((2, 3)))
    with pytest.raises(InputError, match="fit_plane: .*non-finite"):
        fit_plane(np.array([[0.0, 0, 0], [1, 0, 0], [0, np.nan, 0]]))
    with pytest.raises(InputError, match="procrustes"):
        procrustes(np.zeros((4, 3)), np.zeros((5, 3)))
