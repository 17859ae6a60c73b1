"""Tests of the writing simulator against analytic cases: free fall, static equilibrium, grasp holding."""

from __future__ import annotations

import numpy as np

from softact.rigid.writing.env import WritingEnv, WritingEnvConfig
from softact.rigid.writing.hand import HandConfig, forward_kinematics, grasp_angles, grasp_drop
from softact.rigid.writing.joints import pd_joint_step
from softact.rigid.writing.sim import GRAVITY, RandomisationConfig, SimConfig, WritingSim
from softact.rigid.writing.tactile import TactileConfig


def _sim(n: int, dr: RandomisationConfig | None = None, settle: float = 0.1) -> WritingSim:
    return WritingSim(n, HandConfig(), TactileConfig(), SimConfig(settle_time=settle), dr or RandomisationConfig())


def test_free_fall_matches_semi_implicit_euler() -> None:
    """With the hand moved away and no paper below, the pen falls as z_n = z_0 − g·dt²·n(n+1)/2."""
    sim = _sim(1, settle=0.002)
    sim.reset(np.random.default_rng(0))
    sim.state.wrist[:, 0] += 1.0  # hand 1 m away: no contacts
    sim.state.pen_c[:, 2] += 1.0  # paper far below
    sim.state.pen_v[:] = 0.0
    sim.state.pen_w[:] = 0.0
    z0 = sim.state.pen_c[0, 2]
    n = 50
    sim.advance(n * sim.cfg.dt)
    dt = sim.cfg.dt
    np.testing.assert_allclose(sim.state.pen_c[0, 2], z0 - GRAVITY * dt * dt * n * (n + 1) / 2, rtol=0, atol=1e-12)
    np.testing.assert_allclose(sim.state.pen_c[0, :2], 0.0, atol=1e-12)


def test_grasp_geometry_places_the_pad_on_the_pen() -> None:
    """The closed-form grasp puts the pad point with horizontal normal at the requested reach and drop."""
    hand, tac = HandConfig(), TactileConfig()
    q = grasp_angles(hand, 0.02, 0.1, tac.pad_radius)
    pose = forward_kinematics(hand, np.zeros((1, 3)), np.tile(q, (1, 3, 1)), tac.pad_radius)
    u0 = np.array([1.0, 0.0, 0.0])
    point = pose.pad_centre[0, 0] - tac.pad_radius * u0
    np.testing.assert_allclose(hand.base_radius - point[0], 0.02, atol=1e-12)
    np.testing.assert_allclose(-point[2], grasp_drop(hand, q, tac.pad_radius), atol=1e-12)


def test_static_grasp_is_in_force_balance_and_holds_the_heaviest_pen() -> None:
    """At rest the pad, tip and gravity forces on the pen cancel, and the heaviest, most slippery pen is not dropped."""
    dr = RandomisationConfig(pen_mass=(0.032, 0.032), finger_static_friction=(0.5, 0.5), finger_sliding_friction=(0.3, 0.3), grasp_vertical=(0.0, 0.0))
    sim = _sim(2, dr)
    sim.reset(np.random.default_rng(1))
    z0 = sim.state.pen_c[:, 2].copy()
    sim.advance(0.3)
    g = sim.ground_truth()
    net = g.finger_force.sum(1) + np.array([0.0, 0.0, 1.0]) * g.tip_force[:, None] - np.array([0.0, 0.0, GRAVITY]) * sim.params.mass[:, None]
    assert np.abs(net[:, 2]).max() < 0.01 * GRAVITY * 0.032 + 1e-3
    assert np.all(np.linalg.norm(sim.state.pen_v, axis=-1) < 5e-3)  # slow creep only (F0's softer MPP gain)
    assert np.all(np.abs(sim.state.pen_c[:, 2] - z0) < 0.002)
    assert np.all(g.finger_normal > 0.5)


def test_pd_joint_settles_on_target() -> None:
    """The implicit PD joint converges to its target without overshooting past it for Table C2 gains."""
    q, qd = np.zeros(1), np.zeros(1)
    traj = []
    for _ in range(2000):
        q, qd = pd_joint_step(q, qd, np.array([0.3]), 26.27, 2.37, 0.01, 0.001)
        traj.append(q[0])
    assert abs(traj[-1] - 0.3) < 1e-6 and max(traj) < 0.3 + 1e-9  # ζ = 2.37/(2√(26.27·0.01)) > 1: no overshoot


def test_gymnasium_wrapper_contract() -> None:
    """WritingEnv is a gymnasium.Env with the documented spaces and reward terms in info."""
    import gymnasium as gym

    env = WritingEnv(WritingEnvConfig(episode_steps=2, sim=SimConfig(settle_time=0.02)))
    assert isinstance(env, gym.Env) and env.observation_space.shape == (29,) and env.action_space.shape == (6,)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    _, r, term, trunc, info = env.step(env.action_space.sample())
    assert isinstance(r, float) and set(info["terms"]) == {"pos", "height", "time", "smooth", "con", "ext"}
    _, _, term, trunc, _ = env.step(np.zeros(6, np.float32))
    assert trunc or term
