"""Blocked fingers in the contact model: force feed-forward, pass-through objects, contact-resolved fingertips."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from softact.demo import load_demo
from softact.hands import QuasiStaticSpineHand
from softact.hands.spine import SpineHandConfig
from softact.retarget import RetargetConfig, retarget
from softact.retarget.pipeline import tracking_hand
from softact.retarget.stage2 import force_feedforward
from softact.study.contact import ContactConfig, fingertip_contacts, pad_hand, task_scene
from softact.study.pipeline import PlantOfHands
from softact.synth.objects import make_object

from .helpers import carried_scene

DEMOS = Path(__file__).resolve().parents[2] / "demos"
IDENTITY = np.array([0, 0, 0, 1.0, 0, 0, 0])


def test_feedforward_force_reaches_the_object_within_the_pad_compliance_factor() -> None:
    """A touching pad commanded τ + J_θᵀ F sideways presses with N = F·nᵀCn / (nᵀCn + 1/k_pad) (the spine and pad in series)."""
    hand = QuasiStaticSpineHand(SpineHandConfig(num_fingers=1, base_radius=0.0))
    cfg = ContactConfig(tip_radius=0.008, pad_stiffness=500.0)
    pad = pad_hand(hand, cfg.tip_radius)
    tau0 = np.full((1, 1, hand.actuation_dim), 0.004)  # a gently curled finger
    c0, jac = pad.fingertip_positions_and_jacobian(tau0)
    k = hand.config.joint_stiffness
    n = np.array([1.0, 0.0, 0.0])  # the box face's outward normal; the finger pushes along −n
    half = 0.01
    box = make_object("box", size=2 * half, mass=0.1)
    centre = c0[0, 0] - (cfg.tip_radius + half) * n  # face exactly a pad radius from the pad centre: touching, no force
    f = 0.02  # N
    tau = tau0 + force_feedforward(pad, tau0, (-f * n)[None, None], k)
    c = fingertip_contacts(hand, tau, IDENTITY[None], carried_scene(box, centre[None]), cfg)
    compliance = float(n @ (k * jac[0, 0]) @ (k * jac[0, 0]).T @ n / k)  # nᵀ J_θ K⁻¹ J_θᵀ n
    expected = f * compliance / (compliance + 1.0 / cfg.pad_stiffness)
    assert compliance > 0.02  # sideways the spine is soft (tens of mm per N)
    assert c.active[0, 0]
    np.testing.assert_allclose(c.normal[0, 0], n, atol=1e-6)
    assert c.force[0, 0] == pytest.approx(expected, rel=0.03)
    # The resting pad is pushed back to the face, compressed by N / k_pad, close to where it started.
    assert np.linalg.norm(c.resolved_centre[0, 0] - c0[0, 0]) < 1e-3
    assert (c.resolved_centre[0, 0] - c0[0, 0]) @ n == pytest.approx(-c.force[0, 0] / cfg.pad_stiffness, abs=2e-4)


def test_pad_driven_through_a_small_sphere_stays_on_the_near_side() -> None:
    """A pad whose free-space centre passes through a sphere keeps its first contact normal and a growing force."""
    hand = QuasiStaticSpineHand(SpineHandConfig(num_fingers=1, base_radius=0.0))
    cfg = ContactConfig(tip_radius=0.008)
    c0 = pad_hand(hand, cfg.tip_radius).fingertip_positions(np.zeros((1, 1, hand.actuation_dim)))[0, 0]
    sphere = make_object("sphere", radius=0.01, mass=0.02)
    # The sphere slides in +x past the fixed pad: relative to it the pad centre moves from −x to +x through it.
    rel = np.linspace(-0.03, 0.03, 25)
    positions = c0[None] - np.stack([rel, np.zeros_like(rel), np.zeros_like(rel)], axis=1)
    t = len(rel)
    c = fingertip_contacts(hand, np.zeros((t, 1, hand.actuation_dim)), np.tile(IDENTITY, (t, 1)), carried_scene(sphere, positions), cfg)
    first = int(np.argmax(c.active[:, 0]))
    assert rel[first] > -0.018 - 1e-9 and c.active[first:, 0].all()
    assert np.all(c.normal[first:, 0, 0] < -0.5)  # the side it came from (sliding round it frictionlessly), also past the middle
    rest = c.resolved_centre[first:, 0] - positions[first:]  # object frame (identity rotations)
    assert np.all(rest[:, 0] < 0)  # the resting pad stays on the near side, pressed onto the sphere (compressed by N / k_pad)
    np.testing.assert_allclose(np.linalg.norm(rest, axis=1), 0.01 + cfg.tip_radius - c.force[first:, 0] / cfg.pad_stiffness, atol=3e-4)
    middle = int(np.argmin(np.abs(rel)))
    assert np.all(np.diff(c.depth[first : middle + 1, 0]) > 0)  # pressed deeper until it reaches the middle
    # The surface-distance model alone loses the pad once its free centre is out on the far side.
    assert np.any(c.signed_distance[first:, 0] > cfg.tip_radius)


def test_plant_reports_the_trajectory_model_contact_resolved_fingertips() -> None:
    """Stepping the contact-aware plant frame by frame gives the trajectory evaluation's resting pad centres."""
    demo = load_demo(DEMOS / "tripod_pinch_sphere.npz")
    scene = task_scene(demo)
    hand = QuasiStaticSpineHand()
    res = retarget(demo, hand, RetargetConfig())
    cfg = ContactConfig(tip_radius=0.008)
    contacts = fingertip_contacts(hand, res.actuation, res.ee_pose, scene, cfg)
    assert contacts.active.any()
    plant = PlantOfHands([hand], pad_radius=0.008, scenes=[(scene, res.ee_pose)], contact=cfg)
    plant.reset(res.actuation[:1])
    tips = np.stack([plant.step(res.actuation[t][None])[0] for t in range(scene.num_frames)])
    np.testing.assert_allclose(tips, contacts.resolved_centre, atol=1e-9)
    # Without scenes it reports the free-space pad centres.
    free = PlantOfHands([hand], pad_radius=0.008).step(res.actuation[:1])
    np.testing.assert_allclose(free[0], tracking_hand(hand, 0.008).fingertip_positions(res.actuation[0]), atol=1e-12)
