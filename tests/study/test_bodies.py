"""Finger-body contacts: spine capsules against the object (softact.study.bodies)."""

from __future__ import annotations

import numpy as np
import pytest

from softact.hands import QuasiStaticSpineHand
from softact.hands.spine import SpineHandConfig
from softact.study.bodies import body_contacts, closest_on_segments, joint_points
from softact.study.contact import LOAD_CARRIED, ContactConfig, TaskScene, fingertip_contacts
from softact.study.hold import evaluate_grasp
from softact.synth.objects import make_object

IDENTITY = np.array([0, 0, 0, 1.0, 0, 0, 0])


def _segment_point_distance(a: np.ndarray, b: np.ndarray, p: np.ndarray) -> tuple[float, float]:
    """Analytic closest parameter and distance of point p to segment a→b."""
    ab = b - a
    s = float(np.clip((p - a) @ ab / (ab @ ab), 0.0, 1.0))
    return s, float(np.linalg.norm(a + s * ab - p))


def test_closest_point_on_segments_matches_the_analytic_capsule_sphere_distance() -> None:
    """Least sphere SDF on random segments = analytic segment–centre distance − R, at the analytic parameter."""
    rng = np.random.default_rng(0)
    sphere = make_object("sphere", radius=0.02, mass=0.05)
    a = rng.uniform(-0.06, 0.06, size=(200, 3))
    b = rng.uniform(-0.06, 0.06, size=(200, 3))
    s, d = closest_on_segments(sphere, a, b)
    for i in range(len(a)):
        s_ref, dist = _segment_point_distance(a[i], b[i], np.zeros(3))
        assert d[i] == pytest.approx(dist - 0.02, abs=1e-6)  # 1 µm
        # Where the segment passes through the centre's neighbourhood the parameter is defined up to the tolerance.
        assert np.linalg.norm(a[i] + s[i] * (b[i] - a[i]) - (a[i] + s_ref * (b[i] - a[i]))) < 1e-4


def test_joint_points_of_a_straight_finger_are_one_capsule_apart() -> None:
    """At zero torque the joint points of a finger lie on its axis, one capsule apart, P_1 fixed (zero Jacobian)."""
    hand = QuasiStaticSpineHand(SpineHandConfig(num_fingers=1, base_radius=0.0))
    pts, jac = joint_points(hand, np.zeros((1, 1, hand.actuation_dim)))
    np.testing.assert_allclose(pts[0, 0, :, :2], 0.0, atol=1e-12)
    np.testing.assert_allclose(pts[0, 0, :, 2], 0.01 * np.arange(1, 9), atol=1e-12)
    assert np.all(jac[0, 0, 0] == 0)
    # Finite-difference check of one joint point's Jacobian in a curled pose.
    tau = np.full((1, 1, hand.actuation_dim), 0.01)
    p0, j0 = joint_points(hand, tau)
    e = np.zeros_like(tau)
    e[..., 2] = 1e-6
    p1, _ = joint_points(hand, tau + e)
    np.testing.assert_allclose((p1 - p0)[0, 0, 5] / 1e-6, j0[0, 0, 5, :, 2], atol=1e-5)


def test_a_sphere_beside_a_straight_finger_presses_its_body() -> None:
    """A sphere whose surface is 3 mm inside a straight finger's capsule: depth 3 mm at the analytic point, force d / (nᵀCn + 1/k_pad)."""
    hand = QuasiStaticSpineHand(SpineHandConfig(num_fingers=1, base_radius=0.0))
    radius, body = 0.015, 0.008
    centre = np.array([radius + body - 0.003, 0.0, 0.035])  # beside capsule 3 (z from 0.03 to 0.04), 3 mm overlap
    pose = np.concatenate([centre, [1.0, 0, 0, 0]])[None]
    sphere = make_object("sphere", radius=radius, mass=0.05)
    c = body_contacts(hand, np.zeros((1, 1, hand.actuation_dim)), IDENTITY[None], sphere, pose, body_radius=body, pad_stiffness=500.0)
    k = int(np.argmax(c.depth[0, 0]))
    assert c.depth[0, 0, k] == pytest.approx(0.003, abs=1e-7)
    np.testing.assert_allclose(c.point[0, 0, k], [body - 0.003, 0.0, 0.035], atol=1e-6)
    np.testing.assert_allclose(c.normal[0, 0, k], [-1.0, 0.0, 0.0], atol=1e-6)
    # Compliance across a straight finger at height z: Σ over the joints below z of (z − z_j)² / k.
    z = 0.035
    zj = 0.01 * np.arange(1, 9)
    cn = np.sum(np.clip(z - zj, 0.0, None) ** 2) / hand.config.joint_stiffness
    assert c.force[0, 0, k] == pytest.approx(0.003 / (cn + 1 / 500.0), rel=1e-3)
    # The analytic capsule–sphere distance decides which capsules touch.
    pts, _ = joint_points(hand, np.zeros((1, 1, hand.actuation_dim)))
    for kk in range(c.depth.shape[2]):
        _, dist = _segment_point_distance(pts[0, 0, kk], pts[0, 0, kk + 1], centre)
        assert c.depth[0, 0, kk] == pytest.approx(max(body + radius - dist, 0.0), abs=1e-7)
    assert not c.through.any()
    # A sphere over the finger's axis: capsules whose axis is inside are pass-throughs, not contacts.
    inside = np.concatenate([[0.0, 0.0, 0.035], [1.0, 0, 0, 0]])[None]
    c2 = body_contacts(hand, np.zeros((1, 1, hand.actuation_dim)), IDENTITY[None], sphere, inside, body_radius=body, pad_stiffness=500.0)
    for kk in range(c2.depth.shape[2]):
        _, dist = _segment_point_distance(pts[0, 0, kk], pts[0, 0, kk + 1], inside[0, :3])
        assert c2.through[0, 0, kk] == (dist < radius)
        assert c2.depth[0, 0, kk] == pytest.approx(0.0 if dist < radius else max(body + radius - dist, 0.0), abs=1e-7)
    assert c2.through.any()


def test_body_contacts_join_the_hold_test() -> None:
    """Two straight fingers squeezing a sphere between their bodies (tips clear) hold it only with finger_bodies on."""
    hand = QuasiStaticSpineHand(SpineHandConfig(num_fingers=2, base_radius=0.02))
    sphere = make_object("sphere", radius=0.0135, mass=0.02)  # 2 mm into each finger's 8 mm capsule at x = ±0.02
    pose = np.array([[0.0, 0.0, 0.035, 1.0, 0, 0, 0]])
    scene = TaskScene(task="test", obj=sphere, fps=60.0, object_pose=pose, load=np.full(1, LOAD_CARRIED),
                      wrench=np.array([[0.0, 0.0, 0.02 * 9.81, 0, 0, 0]]), axis=np.array([[0, 0, 1.0]]), end_frame=0)
    act = np.zeros((1, 2, hand.actuation_dim))
    off = fingertip_contacts(hand, act, IDENTITY[None], scene, ContactConfig(tip_radius=0.008))
    on = fingertip_contacts(hand, act, IDENTITY[None], scene, ContactConfig(tip_radius=0.008, finger_bodies=True))
    assert not off.active.any()
    assert evaluate_grasp(off, scene, ContactConfig(tip_radius=0.008))["hold_fraction"] == 0.0
    g = evaluate_grasp(on, scene, ContactConfig(tip_radius=0.008, finger_bodies=True))
    assert on.bodies.active.any() and g["body_contacts_mean"] >= 2
    assert g["hold_fraction"] == 1.0
