"""Capsule-spine dynamics under SolverVBD: first-order step response and quasi-static equilibrium."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("newton")

from softact.hands.spine import QuasiStaticSpineHand, SpineHandConfig  # noqa: E402
from softact.sim.config import FingerConfig, HandSimConfig  # noqa: E402
from softact.sim.simulator import HandSimBuilder  # noqa: E402


@pytest.fixture(scope="module")
def spine_sim():
    """Two bare spines (no soft body), no gravity, on the CPU."""
    cfg = HandSimConfig(num_fingers=2, ground=False, gravity=(0.0, 0.0, 0.0), finger=FingerConfig(soft_body=False))
    return HandSimBuilder(cfg, num_worlds=1).finalize(device="cpu")


def test_step_response_is_first_order(spine_sim) -> None:
    """A torque step gives θ(t) = τ/k (1 − exp(−t k / c)) on every joint (time constant c/k = 0.1 s)."""
    sim = spine_sim
    sim.reset()
    tau = np.zeros((2, 14))
    tau[0, 0::2] = 0.01
    tau[1, 1::2] = -0.006
    sim.set_actuation(tau)
    k, c = 0.2, 0.02
    for _ in range(3):
        sim.step(50)
        theta = sim.observe().joint_angles[0]
        expected = 1.0 - np.exp(-sim.time * k / c)
        np.testing.assert_allclose(theta[0, :, 0], 0.01 / k * expected, rtol=0.02)
        np.testing.assert_allclose(theta[1, :, 1], -0.006 / k * expected, rtol=0.02)
        assert np.abs(theta[0, :, 1:]).max() < 1e-4 and np.abs(theta[1, :, [0, 2]]).max() < 1e-4


def test_equilibrium_matches_quasi_static_model(spine_sim, rng) -> None:
    """At equilibrium a bare spine's fingertips match QuasiStaticSpineHand (same frames, ordering, Rx·Ry)."""
    sim = spine_sim
    sim.reset()
    tau = rng.uniform(-0.02, 0.02, size=(2, 14))
    sim.set_actuation(tau)
    sim.step(700)  # 7 time constants
    qs = QuasiStaticSpineHand(SpineHandConfig(num_fingers=2))
    np.testing.assert_allclose(sim.fingertip_positions_ee()[0], qs.fingertip_positions(tau), atol=5e-5)


def test_large_diagonal_bend_matches_quasi_static_model() -> None:
    """Bends of 1.5 and 2.0 rad per joint on both axes (past a y bend of 90°) stay finite and match the quasi-static model."""
    cfg = HandSimConfig(num_fingers=2, ground=False, gravity=(0.0, 0.0, 0.0),
                        finger=FingerConfig(soft_body=False, torque_limit=0.55))
    sim = HandSimBuilder(cfg, num_worlds=1).finalize(device="cpu")
    tau = np.zeros((2, 14))
    tau[:, 0::2], tau[:, 1::2] = 0.3, 0.4
    tau[1] *= -1
    sim.set_actuation(tau)
    sim.step(1000)  # 10 time constants
    assert sim.is_finite()
    theta = sim.observe().joint_angles[0]
    np.testing.assert_allclose(theta[0], np.tile([1.5, 2.0, 0.0], (7, 1)), atol=1e-3)
    np.testing.assert_allclose(theta[1], np.tile([-1.5, -2.0, 0.0], (7, 1)), atol=1e-3)
    qs = QuasiStaticSpineHand(SpineHandConfig(num_fingers=2, torque_limit=0.55))
    np.testing.assert_allclose(sim.fingertip_positions_ee()[0], qs.fingertip_positions(tau), atol=5e-5)


def test_soft_finger_stays_finite_under_diagonal_commands() -> None:
    """A soft finger driven at 0.4 N·m on both bending axes of every joint stays finite (it diverged at a y bend of 90°)."""
    cfg = HandSimConfig(num_fingers=1, ground=False, finger=FingerConfig(cell=0.008, torque_limit=0.55))
    sim = HandSimBuilder(cfg, num_worlds=2).finalize(device="cpu")
    tau = np.zeros((2, 1, 14))
    tau[:, :, 0::2] = 0.4
    tau[0, :, 1::2], tau[1, :, 1::2] = 0.4, -0.4
    sim.set_actuation(tau)
    sim.step(400)
    assert sim.is_finite()
    theta = sim.observe().joint_angles
    assert theta[0, ..., 1].mean() > 1.0 and theta[1, ..., 1].mean() < -1.0  # both bend well past small angles
