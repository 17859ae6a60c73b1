"""HandSim runtime: kinematic EE pose, reset, observations, input validation."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("newton")

from softact.errors import InputError  # noqa: E402
from softact.sim.builder import quat_to_matrix  # noqa: E402
from softact.sim.config import FingerConfig, HandSimConfig  # noqa: E402
from softact.sim.simulator import HandSimBuilder  # noqa: E402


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
    rot = quat_to_matrix(q_rot)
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
