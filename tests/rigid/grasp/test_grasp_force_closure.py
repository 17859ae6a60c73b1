"""Force-closure tests (LP and Ferrari–Canny) on grasps with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from softact.errors import InputError
from softact.rigid.grasp.force_closure import ferrari_canny, force_closure_lp


def _ring(n: int, radius: float = 0.03, tilt: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    ang = 2 * np.pi * np.arange(n) / n
    pts = radius * np.stack([np.cos(ang), np.sin(ang), np.zeros(n)], 1)
    inward = -pts / radius
    inward[:, 2] = tilt
    return pts, inward


def test_planar_antipodal_inside_cone_is_closed() -> None:
    """A planar antipodal pinch with the contact line inside both friction cones is in force closure."""
    pts = np.array([[-0.02, 0.0], [0.02, 0.0]])
    nrm = np.array([[1.0, 0.0], [-1.0, 0.0]])
    closed, t = force_closure_lp(pts, nrm, 0.3)
    assert closed and t > 0
    assert ferrari_canny(pts, nrm, 0.3) > 0


def test_planar_pinch_outside_cone_is_open() -> None:
    """Normals tilted by more than atan(μ) from the contact line: not force closure."""
    tilt = np.deg2rad(30.0)  # atan(0.3) ≈ 16.7°
    pts = np.array([[-0.02, 0.0], [0.02, 0.0]])
    nrm = np.array([[np.cos(tilt), np.sin(tilt)], [-np.cos(tilt), np.sin(tilt)]])
    assert not force_closure_lp(pts, nrm, 0.3)[0]
    assert ferrari_canny(pts, nrm, 0.3) <= 0
    # With enough friction the same pinch closes.
    assert force_closure_lp(pts, nrm, 0.8)[0]


def test_3d_two_point_contacts_cannot_resist_torsion() -> None:
    """Two point contacts with friction are never force closure in 3-D (torsion about their line)."""
    pts = np.array([[-0.02, 0.0, 0.0], [0.02, 0.0, 0.0]])
    nrm = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])
    assert not force_closure_lp(pts, nrm, 1.0)[0]
    assert ferrari_canny(pts, nrm, 1.0) == float("-inf")


def test_3d_three_finger_ring_closed_with_friction_open_without() -> None:
    """Three contacts at 120° on a circle: closed with μ = 0.5, open with μ = 0 (frictionless needs 7)."""
    pts, nrm = _ring(3)
    assert force_closure_lp(pts, nrm, 0.5)[0]
    assert ferrari_canny(pts, nrm, 0.5) > 0
    assert not force_closure_lp(pts, nrm, 0.0)[0]


def test_3d_three_fingers_on_one_side_open() -> None:
    """Three contacts all pushing with a common +x component cannot balance a −x force: open."""
    pts = np.array([[-0.03, 0.0, 0.0], [-0.02, 0.02, 0.0], [-0.02, -0.02, 0.0]])
    nrm = np.array([[1.0, 0.0, 0.0], [1.0, -0.3, 0.0], [1.0, 0.3, 0.0]])
    assert not force_closure_lp(pts, nrm, 0.3)[0]
    assert ferrari_canny(pts, nrm, 0.3) <= 0


def test_lp_and_ferrari_canny_agree_on_random_grasps(rng: np.random.Generator) -> None:
    """On random three-contact grasps the LP verdict matches the sign of the ε-quality."""
    agree = 0
    for _ in range(30):
        pts, nrm = _ring(3)
        nrm = nrm + 0.6 * rng.normal(size=nrm.shape)
        mu = float(rng.uniform(0.2, 1.0))
        closed = force_closure_lp(pts, nrm, mu)[0]
        eps = ferrari_canny(pts, nrm, mu)
        agree += closed == (eps > 1e-9)
    assert agree == 30


def test_bad_input_raises() -> None:
    """Mismatched shapes and negative friction are rejected with InputError."""
    with pytest.raises(InputError):
        force_closure_lp(np.zeros((3, 3)), np.ones((2, 3)), 0.5)
    with pytest.raises(InputError):
        force_closure_lp(np.zeros((3, 3)), np.ones((3, 3)), -0.1)
