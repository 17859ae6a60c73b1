"""HandSim runtime: kinematic EE pose, reset, observations, input validation."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("newton")

from softact.errors import InputError  # noqa: E402
from softact.sim.builder import quat_xyzw_to_matrix  # noqa: E402
from softact.sim.config import FingerConfig, HandSimConfig  # noqa: E402
from softact.sim.simulator import HandSimBuilder, relative_d6_angles  # noqa: E402


@pytest.fixture(scope="module")
def sim():
    """One coarse finger, no ground, two worlds, on the CPU."""
    cfg = HandSimConfig(num_fingers=1, ground=False, finger=FingerConfig(cell=0.008))
    return HandSimBuilder(cfg, num_worlds=2).finalize(device="cpu")


def test_ee_pose_moves_base_rigidly_and_finger_follows(sim) -> None:
    """A new EE pose places fixed nodes and base capsules rigidly; the finger follows; reset restores."""
    sim.reset()
    tip0 = sim.fingertip_positions()
    q_rot = np.array([0.0, 0.0, np.sin(0.1), np.cos(0.1)])  # 0.2 rad about z
    p_new = np.array([[0.0, 0.0, 0.2], [0.002, -0.001, 0.203]])
    sim.set_ee_pose(p_new, np.stack([[0.0, 0.0, 0.0, 1.0], q_rot]))
    sim.step(80)
    pq = sim.state_0.particle_q.numpy()
    lay = sim.layout
    rot = quat_xyzw_to_matrix(q_rot)
    expected = p_new[1] + lay.fixed_local @ rot.T
    np.testing.assert_allclose(pq[sim._fixed[1]], expected, atol=1e-6)
    np.testing.assert_allclose(pq[sim._fixed[0]], p_new[0] + lay.fixed_local, atol=1e-6)
    # World 1's finger is carried along: its tip is close to the rigidly moved rest tip.
    moved = p_new[1] + rot @ (tip0[1, 0] - np.array([0.0, 0.0, 0.2]))
    assert np.linalg.norm(sim.fingertip_positions()[1, 0] - moved) < 1e-3
    assert np.linalg.norm(sim.fingertip_positions_ee()[1, 0] - sim.fingertip_positions_ee()[0, 0]) < 1e-3
    sim.reset()
    np.testing.assert_allclose(sim.fingertip_positions(), tip0, atol=1e-9)
    assert sim.time == 0.0


def test_fingertip_velocity_matches_finite_difference(sim) -> None:
    """Observed fingertip velocity matches the finite difference of fingertip positions while bending."""
    sim.reset()
    tau = np.zeros((1, 14))
    tau[0, 0::2] = 0.01
    sim.set_actuation(tau)
    sim.step(30)
    a = sim.fingertip_positions()
    sim.step(1)
    obs = sim.observe()
    sim.step(1)
    b = sim.fingertip_positions()
    fd = (b - a) / (2 * sim.config.solver.dt)
    assert np.linalg.norm(fd) > 1e-3  # moving
    np.testing.assert_allclose(obs.fingertip_vel, fd, atol=0.05 * np.abs(fd).max())
    assert obs.joint_angles.shape == (2, 1, 7, 3) and obs.object_pose.shape == (2, 0, 7)


def test_bad_actuation_shape_and_values(sim) -> None:
    """Wrong actuation shapes or NaN are input errors naming the expected shape; torques are clipped."""
    with pytest.raises(InputError, match=r"\(1, 14\)"):
        sim.set_actuation(np.zeros((2, 14)))
    with pytest.raises(InputError, match="NaN"):
        sim.set_actuation(np.full((1, 14), np.nan))
    sim.set_actuation(np.full((1, 14), 1.0))
    assert np.all(sim.actuation == sim.config.finger.torque_limit)


def _hand_in_ee_frame(sim, world: int) -> tuple[np.ndarray, np.ndarray]:
    """FEM node positions and velocities of one world in its EE frame, ``(P, 3)`` each."""
    p, rot = sim.ee_pose[world, :3], quat_xyzw_to_matrix(sim.ee_pose[world, 3:])
    idx = sim._finger_particles[world].reshape(-1)
    return (sim.state_0.particle_q.numpy()[idx] - p) @ rot, sim.state_0.particle_qd.numpy()[idx] @ rot


def test_teleport_carries_the_whole_hand(sim) -> None:
    """``teleport=True`` keeps every node's pose and velocity in the EE frame; moving only the base strains the hand."""
    tau = np.zeros((1, 14))
    tau[0, 0::2] = 0.02
    q_new = np.array([np.sin(np.pi / 4), 0.0, 0.0, np.cos(np.pi / 4)])  # 90° about x
    p_new = np.array([0.05, -0.03, 0.25])
    energy = {}
    for teleport in (False, True):
        sim.reset()
        sim.set_actuation(tau)
        sim.step(30)  # bending: the nodes move
        before = _hand_in_ee_frame(sim, 1)
        tips = sim.fingertip_positions_ee()
        sim.set_ee_pose(p_new, q_new, teleport=teleport)
        if teleport:
            after = _hand_in_ee_frame(sim, 1)
            np.testing.assert_allclose(after[0], before[0], atol=1e-6)
            np.testing.assert_allclose(after[1], before[1], atol=1e-5 * np.abs(before[1]).max())
            np.testing.assert_allclose(sim.fingertip_positions_ee(), tips, atol=1e-6)
        sim.step(1)
        energy[teleport] = sim.kinetic_energy()
    assert np.all(energy[True] < 1e-3 * energy[False])
    assert np.all(np.isfinite(sim.fingertip_positions()))


def test_relative_d6_angles_inverts_the_spine_composition(rng) -> None:
    """relative_d6_angles recovers (a, b, c) from R_parent^T R_child = Rx(a) Rz(c) Ry(b), bends past ±90° included."""
    def rx(t: float) -> np.ndarray:
        return np.array([[1, 0, 0], [0, np.cos(t), -np.sin(t)], [0, np.sin(t), np.cos(t)]])

    def ry(t: float) -> np.ndarray:
        return np.array([[np.cos(t), 0, np.sin(t)], [0, 1, 0], [-np.sin(t), 0, np.cos(t)]])

    def rz(t: float) -> np.ndarray:
        return np.array([[np.cos(t), -np.sin(t), 0], [np.sin(t), np.cos(t), 0], [0, 0, 1]])

    angles = np.column_stack([rng.uniform(-3.0, 3.0, 50), rng.uniform(-3.0, 3.0, 50), rng.uniform(-1.5, 1.5, 50)])
    parent = quat_xyzw_to_matrix(rng.normal(size=(50, 4)))
    child = np.stack([p @ rx(a) @ rz(c) @ ry(b) for p, (a, b, c) in zip(parent, angles)])
    np.testing.assert_allclose(relative_d6_angles(parent, child), angles, atol=1e-9)
