"""Coulomb stick/slip of the pad contact model (ContactConfig.pad_friction = 'coulomb')."""

from __future__ import annotations

import numpy as np
import pytest

from softact.hands import QuasiStaticSpineHand
from softact.hands.spine import SpineHandConfig
from softact.retarget.stage2 import force_feedforward
from softact.study.contact import ContactConfig, coulomb_pad, fingertip_contacts, pad_hand
from softact.synth.objects import make_object

from .helpers import carried_scene

IDENTITY = np.array([0, 0, 0, 1.0, 0, 0, 0])


def _linear_finger(c0: np.ndarray, s: float):
    """A finger whose centre moves c0 + s f under force f (isotropic compliance s, m/N)."""
    return lambda f: (c0 + s * f, np.broadcast_to(s * np.eye(3), (len(f), 3, 3)).copy())


@pytest.mark.parametrize("theta_deg", [10.0, 25.0, 30.0, 35.0, 50.0])
def test_pad_on_an_inclined_plane_sticks_below_tan_theta_mu(theta_deg: float) -> None:
    """Pressed straight down by δ onto a plane tilted by θ, a pad sticks iff tan θ ≤ μ; sliding, ‖f_t‖ = μ f_n."""
    mu, k_pad, s, delta = 0.6, 500.0, 0.02, 0.003  # tan 30.96° = 0.6
    th = np.radians(theta_deg)
    n = np.array([[np.sin(th), 0.0, np.cos(th)]])
    anchor = np.zeros((1, 3))
    c0 = anchor - np.array([[0.0, 0.0, delta]])
    sol = coulomb_pad(_linear_finger(c0, s), anchor, n, friction=mu, pad_stiffness=k_pad)
    fn_expected = delta * np.cos(th) / (s + 1 / k_pad)  # the same in stick and in slip (nᵀd = 1)
    fn = sol["normal_force"][0]
    ft = sol["force"][0] - fn * n[0]
    assert sol["on"][0] and fn == pytest.approx(fn_expected, rel=1e-6)
    assert np.linalg.norm(ft) <= mu * fn * (1 + 1e-9)  # never outside the cone
    if np.tan(th) <= mu:
        assert sol["stick"][0]
        assert np.linalg.norm(ft) == pytest.approx(fn * np.tan(th), rel=1e-6)  # the full push, f ∥ e_z
        np.testing.assert_allclose(sol["anchor"], anchor, atol=1e-15)
    else:
        assert not sol["stick"][0]
        assert np.linalg.norm(ft) == pytest.approx(mu * fn, rel=1e-6)  # kinetic: on the cone
        moved = sol["anchor"][0] - anchor[0]
        assert abs(moved @ n[0]) < 1e-12  # the stick point slides along the plane …
        downhill = np.array([np.cos(th), 0.0, -np.sin(th)])  # … downhill (the plane z = −x tan θ descends along +x)
        assert moved @ downhill > 0
        # The pad rests on the plane, compressed by f_n / k_pad.
        assert (sol["centre"][0] - anchor[0]) @ n[0] == pytest.approx(-fn / k_pad, rel=1e-6)


def test_pad_pulled_away_is_released() -> None:
    """A free centre above the stick plane gives no contact force."""
    sol = coulomb_pad(_linear_finger(np.array([[0.0, 0.0, 0.002]]), 0.02), np.zeros((1, 3)), np.array([[0.0, 0.0, 1.0]]),
                      friction=0.6, pad_stiffness=500.0)
    assert not sol["on"][0] and np.all(sol["force"] == 0)


def test_spine_pad_is_dragged_by_a_sliding_face_until_the_cone_is_reached() -> None:
    """A box face pressed on a spine pad and then moved along itself drags the pad (stick), then slides past it with ‖f_t‖ = μ f_n."""
    hand = QuasiStaticSpineHand(SpineHandConfig(num_fingers=1, base_radius=0.0))
    base = ContactConfig(tip_radius=0.008, pad_stiffness=500.0)
    pad = pad_hand(hand, base.tip_radius)
    tau0 = np.full((1, 1, hand.actuation_dim), 0.004)
    c0 = pad.fingertip_positions(tau0)[0, 0]
    n = np.array([1.0, 0.0, 0.0])
    half = 0.02
    box = make_object("box", size=2 * half, mass=0.1)
    tau = tau0 + force_feedforward(pad, tau0, (-0.05 * n)[None, None], hand.config.joint_stiffness)  # presses ≈ 0.05 N on the face
    drag = np.concatenate([np.zeros(5), np.linspace(0.0, 0.01, 21)])  # pressed in 5 frames, then the face moves 10 mm along +y (across the finger, where the spine is soft)
    positions = c0[None] - (base.tip_radius + half) * n + np.stack([np.zeros_like(drag), drag, np.zeros_like(drag)], axis=1)
    t = len(drag)
    ramp = np.clip(np.arange(t) / 4.0, 0.0, 1.0)[:, None, None]
    acts = tau0 + ramp * (tau - tau0)
    ees = np.tile(IDENTITY, (t, 1))
    free = fingertip_contacts(hand, acts, ees, carried_scene(box, positions), base)
    stick = fingertip_contacts(hand, acts, ees, carried_scene(box, positions), ContactConfig(tip_radius=0.008, pad_friction="coulomb"))
    assert stick.active[1:].all() and free.active[1:].all()
    # Pressed straight on, the normal forces of both models nearly agree before the face moves (sticking
    # also stops the pad's small arc along the face, which the frictionless pad follows).
    assert stick.force[4, 0] == pytest.approx(free.force[4, 0], rel=0.15)
    ft = np.linalg.norm(stick.tangential[:, 0], axis=1)
    assert np.all(ft <= base.friction * stick.force[:, 0] * (1 + 1e-6) + 1e-12)  # never outside the cone
    y_free, y_stick = free.resolved_centre[:, 0, 1], stick.resolved_centre[:, 0, 1]
    # Frictionless: the pad stays where it was; with friction it first moves up with the face (sticks) ...
    assert np.abs(y_free[5:] - y_free[5]).max() < 2e-5
    assert stick.sticking[6, 0] and y_stick[6] - y_stick[5] == pytest.approx(drag[6] - drag[5], rel=0.1)
    assert np.all(np.diff(y_stick[5:]) >= -2e-5)  # dragged along, not pushed back (by more than the return map's µm)
    # ... until the finger's spring force reaches the cone: then it slides, kinetic, on the cone, pulled along +y.
    assert not stick.sticking[-1, 0] and stick.tangential[-1, 0, 1] > 0
    assert ft[-1] == pytest.approx(base.friction * stick.force[-1, 0], rel=1e-3)


def test_plant_carries_the_stick_points_frame_to_frame() -> None:
    """With Coulomb pads the contact-aware plant, stepping one frame at a time, matches the trajectory evaluation."""
    from pathlib import Path

    from softact.demo import load_demo
    from softact.retarget import RetargetConfig, retarget
    from softact.study.contact import task_scene
    from softact.study.pipeline import PlantOfHands

    demo = load_demo(Path(__file__).resolve().parents[2] / "demos" / "tripod_pinch_sphere.npz")
    scene = task_scene(demo)
    hand = QuasiStaticSpineHand()
    res = retarget(demo, hand, RetargetConfig())
    cfg = ContactConfig(tip_radius=0.008, pad_friction="coulomb")
    contacts = fingertip_contacts(hand, res.actuation, res.ee_pose, scene, cfg)
    assert contacts.sticking.any()
    ft = np.linalg.norm(contacts.tangential, axis=-1)
    assert np.all(ft <= cfg.friction * contacts.force * (1 + 1e-6) + 1e-12)
    plant = PlantOfHands([hand], pad_radius=0.008, scenes=[(scene, res.ee_pose)], contact=cfg)
    plant.reset(res.actuation[:1])
    tips = np.stack([plant.step(res.actuation[t][None])[0] for t in range(scene.num_frames)])
    np.testing.assert_allclose(tips, contacts.resolved_centre, atol=1e-9)
