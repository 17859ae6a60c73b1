"""Sensing, controller, metrics, kinematics and a short simulator run."""

from __future__ import annotations

import numpy as np
import pytest

from softact.errors import InputError
from softact.rigid.grasp.controller import BlendedController, ControllerGains, blend_factor, digit_motor_map
from softact.rigid.grasp.hand import DIGIT_OF_JOINT, ThreeDigitHand
from softact.rigid.grasp.metrics import contact_error, range_of_motion, shakiness, time_in_force_closure, within_model
from softact.rigid.grasp.sensing import contact_signature, taxel_normals


def test_contact_signature_definition(rng: np.random.Generator) -> None:
    """s_j is the taxel sum and φ_j the normalised pressure-weighted normal; zero pressure gives φ_j = 0."""
    r = taxel_normals(12)
    np.testing.assert_allclose(np.linalg.norm(r, axis=1), 1.0)
    p = rng.uniform(0, 2, size=(3, 12))
    p[2] = 0.0
    s, phi = contact_signature(p, r)
    np.testing.assert_allclose(s, p.sum(axis=1))
    rstar = p[0] @ r
    np.testing.assert_allclose(phi[:3], rstar / np.linalg.norm(rstar))
    np.testing.assert_array_equal(phi[6:], 0.0)
    # A single pressed taxel reports exactly its own normal.
    q = np.zeros((3, 12))
    q[1, 5] = 3.0
    _, phi1 = contact_signature(q, r)
    np.testing.assert_allclose(phi1[3:6], r[5])


def test_motor_map_and_blend() -> None:
    """M maps each sensor to its own digit's motors (thumb owns opposition); λ follows Eq. 8."""
    m = digit_motor_map(DIGIT_OF_JOINT, 3)
    np.testing.assert_array_equal(m.sum(axis=0), [3, 2, 2])
    np.testing.assert_array_equal(m.sum(axis=1), np.ones(7))
    from softact.rigid.grasp.hand import force_motor_map

    np.testing.assert_array_equal(force_motor_map(include_opposition=True), m)
    np.testing.assert_array_equal(force_motor_map()[0], 0.0)  # opposition gets no force command
    np.testing.assert_array_equal(force_motor_map()[1:], m[1:])
    cov = np.diag(np.full(7, 0.01))
    assert blend_factor(np.zeros(7), np.zeros(7), cov) == 1.0
    e = np.zeros(7)
    e[2] = 0.2  # two standard deviations
    assert blend_factor(e, np.zeros(7), cov) == pytest.approx(np.exp(-2.0))


def test_controller_limits() -> None:
    """λ = 0 gives the PID on degrees; λ = 1 gives M(κc ŝ + κp e_s) on the first step."""
    g = ControllerGains()
    ctl = BlendedController(g, digit_motor_map(DIGIT_OF_JOINT, 3), 0.01)
    th_hat = np.deg2rad(np.arange(7.0))
    u0 = ctl(th_hat, np.zeros(3), np.zeros(7), np.zeros(3), 0.0)
    np.testing.assert_allclose(u0, g.kp_theta * np.arange(7.0) + g.ki_theta * np.arange(7.0) * 0.01)
    ctl.reset()
    s_hat, s = np.array([10.0, 5.0, 2.0]), np.array([8.0, 5.0, 0.0])
    u1 = ctl(np.zeros(7), s_hat, np.zeros(7), s, 1.0)
    per_digit = g.kc_s * s_hat + g.kp_s * (s_hat - s)
    np.testing.assert_allclose(u1, per_digit[DIGIT_OF_JOINT])


def test_controller_second_step_antiwindup_and_blend() -> None:
    """Second-step filtered derivatives, the integral clip (and its immediate unwinding) and a 0 < λ < 1 blend match hand values."""
    g = ControllerGains()
    dt = 0.01
    a = dt / (dt + g.derivative_filter)  # first-order low-pass weight, 1/6 here
    j = np.arange(7.0)
    ctl = BlendedController(g, digit_motor_map(DIGIT_OF_JOINT, 3), dt)
    ctl(np.deg2rad(j), np.zeros(3), np.zeros(7), np.zeros(3), 0.0)  # e_θ = j degrees
    u = ctl(np.deg2rad(3 * j), np.zeros(3), np.deg2rad(j), np.zeros(3), 0.0)  # e_θ = 2j degrees
    np.testing.assert_allclose(u, g.kp_theta * 2 * j + g.kd_theta * a * (j / dt) + g.ki_theta * (j + 2 * j) * dt)
    # Anti-windup: a constant 100° error winds the integral up to integral_limit and no further.
    ctl.reset()
    big = np.full(7, np.deg2rad(100.0))
    for _ in range(int(2 * g.integral_limit / (100.0 * dt))):
        u = ctl(big, np.zeros(3), np.zeros(7), np.zeros(3), 0.0)
    np.testing.assert_allclose(u, g.kp_theta * 100.0 + g.ki_theta * g.integral_limit)
    u = ctl(-big, np.zeros(3), np.zeros(7), np.zeros(3), 0.0)  # reversed error unwinds from the bound at once
    np.testing.assert_allclose(u, g.kp_theta * -100.0 + g.kd_theta * a * (-200.0 / dt) + g.ki_theta * (g.integral_limit - 100.0 * dt))
    # Blend at λ = 0.3 on a second step with both pose and pressure errors changing.
    ctl.reset()
    s_hat = np.array([10.0, 5.0, 2.0])
    ctl(np.deg2rad(j), s_hat, np.zeros(7), np.array([8.0, 5.0, 0.0]), 0.3)  # e_s = (2, 0, 2)
    u = ctl(np.deg2rad(j), s_hat, np.zeros(7), np.array([9.0, 4.0, 0.0]), 0.3)  # e_s = (1, 1, 2)
    pid = g.kp_theta * j + g.ki_theta * 2 * j * dt  # e_θ unchanged: no derivative
    force = g.kc_s * s_hat + g.kp_s * np.array([1.0, 1.0, 2.0]) + g.kd_s * a * np.array([-1.0, 1.0, 0.0]) / dt
    np.testing.assert_allclose(u, 0.7 * pid + 0.3 * force[DIGIT_OF_JOINT])


def test_metrics_on_synthetic_signals() -> None:
    """Range, force-closure time, contact error and shakiness on signals with known values."""
    t = np.arange(0, 2, 0.02)
    th = np.zeros((t.size, 7))
    th[:, 0] = np.deg2rad(10 * np.sin(2 * np.pi * t))  # ±10° → range 20°
    th[:, 1] = np.deg2rad(np.linspace(0, 5, t.size))
    th[:, 2] = np.deg2rad(np.linspace(0, 3, t.size))
    rom = range_of_motion(th)
    assert rom[0] == pytest.approx(20.0, abs=0.1)
    assert rom[1] == pytest.approx(8.0)
    assert rom[2] == rom[3] == 0.0
    contact = np.ones((4, 3), bool)
    contact[1, 2] = False
    assert time_in_force_closure(contact, np.array([True, True, False, True])) == 50.0
    assert contact_error(np.array([[1.0, 2, 3]]), np.array([[2.0, 2, 1]])) == 3.0
    # Smooth ramps have zero shakiness; alternating jitter has |v| minus ~0.
    assert shakiness(th[:, 1:3], 0.02) == pytest.approx(0.0, abs=1e-9)
    jitter = np.deg2rad(np.tile([0.0, 0.1], 50))[:, None]
    assert shakiness(jitter, 0.02) == pytest.approx(5.0, rel=0.06)
    np.testing.assert_array_equal(within_model(np.array([0.2, 0.1, 0.14])), [True, False, True])


def test_hand_ik_roundtrip_and_jacobian() -> None:
    """Grasp IK reproduces the fingertip targets and the Jacobian matches finite differences."""
    hand = ThreeDigitHand()
    th = np.array([0.2, 0.3, 0.8, 0.1, 0.9, 0.2, 0.7])
    pos, frames, jac = hand.fingertips(th)
    np.testing.assert_allclose(hand.grasp_ik(pos), th, atol=1e-10)
    fd = np.stack([(hand.fingertips(th + 1e-6 * e)[0] - hand.fingertips(th - 1e-6 * e)[0]) / 2e-6 for e in np.eye(7)], -1)
    np.testing.assert_allclose(jac, fd, atol=1e-8)
    np.testing.assert_allclose(np.einsum("jab,jac->jbc", frames, frames), np.broadcast_to(np.eye(3), (3, 3, 3)), atol=1e-12)


def test_simulator_holds_box_under_position_grasp() -> None:
    """Closing on the box by position control gives contact on all three pads and keeps the box."""
    from softact.rigid.grasp.objects import get_object
    from softact.rigid.grasp.scene import nominal_pose, object_start
    from softact.rigid.grasp.sensing import contact_signature
    from softact.rigid.grasp.sim import PenaltyGraspSim

    hand = ThreeDigitHand()
    obj = get_object("box")
    sim = PenaltyGraspSim(hand=hand)
    squeeze, touch = nominal_pose(hand, obj, 0.01)
    obs = sim.reset(obj, touch, object_start(obj), np.random.default_rng(0))
    ctl = BlendedController(ControllerGains(), digit_motor_map(DIGIT_OF_JOINT, 3), sim.control_dt)
    for _ in range(100):
        obs = sim.step(ctl(squeeze, np.zeros(3), obs.theta, np.zeros(3), 0.0))
    s, _ = contact_signature(obs.taxels, sim.normals)
    assert np.all(s > 3.0) and not obs.dropped
    # Thumb force balances the two fingers along x (quasi-static).
    assert sim.fn[0] == pytest.approx(sim.fn[1] + sim.fn[2], rel=0.15)


def test_shakiness_of_a_filtered_trace_does_not_difference_across_gaps() -> None:
    """A smooth 0.25 Hz ±10° motion kept in alternate 0.5 s blocks is as shaky as the whole trace, not 7× more."""
    dt = 0.02
    t = np.arange(0, 8, dt)
    th = np.deg2rad(10 * np.sin(2 * np.pi * 0.25 * t))[:, None] * np.ones((1, 7))
    keep = (np.floor(t / 0.5) % 2) == 0
    whole = shakiness(th, dt)
    kept = shakiness(th, dt, keep=keep)
    gap_differenced = shakiness(th[keep], dt)  # what differencing the kept samples alone gives
    assert 0 < whole < 0.3  # a smooth motion: only the edges of the moving average differ
    assert gap_differenced > 5 * whole
    assert 0 <= kept <= whole  # the kept steps are as smooth as the trace (its ends, where the average is one-sided, partly dropped)
    # A jerk inside a dropped block does not count; one inside a kept block does.
    jerk = th.copy()
    jerk[np.flatnonzero(~keep)[10], :] += np.deg2rad(2.0)
    assert shakiness(jerk, dt, keep=keep) == pytest.approx(kept, abs=1e-9)
    jerk_kept = th.copy()
    jerk_kept[np.flatnonzero(keep)[10], :] += np.deg2rad(2.0)
    assert shakiness(jerk_kept, dt, keep=keep) > kept + 0.5
    assert np.isnan(shakiness(th, dt, keep=np.zeros(t.size, bool)))
    with pytest.raises(InputError, match="keep"):
        shakiness(th, dt, keep=keep[:-1])


def test_trace_metrics_shakiness_uses_the_contiguous_trace() -> None:
    """trace_metrics' shakiness of a smooth motion with λ dropping in alternate 0.5 s blocks stays smooth-sized."""
    from softact.rigid.grasp.episode import Trace
    from softact.rigid.grasp.learning import trace_metrics

    dt = 0.02
    t = np.arange(0, 8, dt)
    n = t.size
    th = np.deg2rad(10 * np.sin(2 * np.pi * 0.25 * t))[:, None] * np.ones((1, 7))
    lam = np.where((np.floor(t / 0.5) % 2) == 0, 1.0, 0.0)
    tr = Trace(th, np.ones((n, 3)), np.zeros((n, 9)), th, np.ones((n, 3)), lam, np.ones((n, 3), bool), np.ones(n, bool), np.zeros(n, bool), dt)
    m = trace_metrics(tr, 2.0)
    assert m["kept"] == pytest.approx(0.5)
    assert m["shakiness"] == pytest.approx(shakiness(th, dt, keep=lam > 0.5))
    assert m["shakiness"] < 0.3 < shakiness(th[lam > 0.5], dt)


def test_trial_with_no_sample_within_the_model_has_zero_range_and_no_error_value() -> None:
    """A trace whose λ never reaches η gives range of motion 0 per group (not NaN), contact error and shakiness NaN, kept 0."""
    from softact.rigid.grasp.episode import Trace
    from softact.rigid.grasp.learning import trace_metrics

    n = 50
    t = np.arange(n) * 0.02
    theta = np.zeros((n, 7))
    theta[:, 3] = np.deg2rad(5 * np.sin(2 * np.pi * t))  # the hand moves, but no sample is within the model
    tr = Trace(theta=theta, s=np.ones((n, 3)), phi=np.zeros((n, 9)), theta_hat=theta, s_hat=np.ones((n, 3)), lam=np.zeros(n),
               in_contact=np.ones((n, 3), bool), closed=np.ones(n, bool), dropped=np.zeros(n, bool), sample_dt=0.02)
    m = trace_metrics(tr, beta=2.0)
    assert [m[f"rom_{g}"] for g in ("thumb_opposition", "thumb", "index", "middle")] == [0.0, 0.0, 0.0, 0.0]
    assert np.isnan(m["contact_error"]) and np.isnan(m["shakiness"]) and m["kept"] == 0.0 and m["time_in_fc"] == 100.0
    assert range_of_motion(np.zeros((0, 7))).tolist() == [0.0] * 4
