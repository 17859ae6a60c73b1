"""Tests of the Newton (SolverMuJoCo, MuJoCo C backend) writing simulator: kinematics, friction grip, tip on the paper."""

from __future__ import annotations

import numpy as np
import pytest

from softact.rigid.writing.env import WritingEnvConfig, WritingVecEnv
from softact.rigid.writing.hand import HandConfig, cross, finger_axes
from softact.rigid.writing.newton_sim import NewtonWritingSim
from softact.rigid.writing.sim import GRAVITY, RandomisationConfig, SimConfig, initial_configuration
from softact.rigid.writing.tactile import TactileConfig

IN_AIR = dict(grasp_vertical=(0.010, 0.015))  # tip starts 10-15 mm above the paper


def _sim(n: int, seed: int, **dr: tuple[float, float]) -> NewtonWritingSim:
    sim = NewtonWritingSim(n, HandConfig(), TactileConfig(), SimConfig(), RandomisationConfig(**dr))
    sim.reset(np.random.default_rng(seed))
    return sim


def test_newton_holds_pen_by_friction_and_pads_match_kinematics() -> None:
    """Held in the air, the pen stays put, the pads carry its weight, and Newton's pad bodies sit where hand.forward_kinematics puts them."""
    sim = _sim(2, 3, **IN_AIR)
    np.testing.assert_allclose(sim.pad_world_centres(), sim.pose().pad_centre, atol=2e-6)
    z0 = sim.state.pen_c[:, 2].copy()
    sim.advance(0.5)
    g = sim.ground_truth()
    assert np.all(np.abs(sim.state.pen_c[:, 2] - z0) < 1e-4), "pen slipped through the grasp"
    assert np.all(g.tip[:, 2] > 0.008) and np.all(g.tip_force == 0.0)
    assert np.all(g.finger_normal > 0.5)
    # Static balance: the pads' vertical forces (friction) carry the pen's weight.
    np.testing.assert_allclose(g.finger_force[..., 2].sum(-1), sim.params.mass * GRAVITY, rtol=0.02)
    # The taxels report the simulator's pad force (minus the tangential part of off-normal taxels).
    total = sim.readings.sum(-1)
    np.testing.assert_allclose(total, g.finger_normal, rtol=0.15)
    assert np.all((sim.readings > 0.01).sum(-1) >= 4)
    np.testing.assert_allclose(np.linalg.norm(g.pen_axis, axis=-1), 1.0, atol=1e-6)
    assert np.all(g.pen_axis[:, 2] < -0.999)


def test_newton_frictionless_pads_drop_the_pen() -> None:
    """With fingertip friction 0.01 the same grasp cannot carry the pen: it falls onto the paper during the settle."""
    sim = _sim(1, 3, finger_static_friction=(0.01, 0.01), finger_sliding_friction=(0.01, 0.01), **IN_AIR)
    g = sim.ground_truth()
    assert g.tip[0, 2] < sim.cfg.plane_height + 5e-4
    assert g.tip_force[0] > 0.5 * sim.params.mass[0] * GRAVITY


def test_newton_tip_contacts_the_plane_and_balances() -> None:
    """Lowering the wrist puts the pen tip on the paper: tip sunk by force / paper stiffness, tip force + pad forces = weight, pen held."""
    sim = _sim(1, 4, **IN_AIR)
    v = np.array([[0.0, 0.0, -0.01]])
    sim.set_wrist_velocity(v)
    touched_at = None
    for k in range(40):
        sim.advance(0.05)
        if touched_at is None and sim.ground_truth().tip_force[0] > 0:
            touched_at = k
    assert touched_at is not None, "the tip never reached the paper"
    sim.set_wrist_velocity(np.zeros((1, 3)))
    sim.advance(0.3)
    g = sim.ground_truth()
    assert g.tip_force[0] > 0.2
    # The paper is a soft contact of about 3.1 kN/m (tip_solref 20 ms): the tip sinks by force / stiffness.
    depth = sim.cfg.plane_height - g.tip[0, 2]
    assert depth > 0
    np.testing.assert_allclose(depth, g.tip_force[0] / 3100.0, rtol=0.25)
    assert np.all(g.finger_normal[0] > 0.3)
    np.testing.assert_allclose(g.finger_force[0, :, 2].sum() + g.tip_force[0], sim.params.mass[0] * GRAVITY, rtol=0.03)


def test_newton_pd_torque_model_needs_the_position_delay() -> None:
    """While the fingers move, the joint torque implied by MuJoCo's implicitfast PD (position term from the
    start of the step) matches the contact torques; the implicit-in-position formula misses Kp·dt·q̇."""
    sim = _sim(1, 5, **IN_AIR)
    _, w = finger_axes()
    rng = np.random.default_rng(1)
    res = {0.0: [], sim.cfg.dt: []}
    for _ in range(8):
        sim.set_targets(sim.state.q_target + rng.choice([-0.5, 0.5], (1, 3, 2)) * 0.25 * 0.05)
        sim.advance(0.05)
        s, g, pose = sim.state, sim.ground_truth(), sim.pose()
        tau_c = np.stack([(cross(g.finger_point - j, g.finger_force) * w).sum(-1) for j in (pose.mpp, pose.dip)], -1)
        for delay in res:
            tau_pd = sim.kp * (s.q_target - (s.q - delay * s.qd)) - sim.kd * s.qd - sim.hand.joint_inertia * s.qdd
            res[delay].append(np.abs(tau_pd - tau_c).max())
    good, naive = np.median(res[sim.cfg.dt]), np.median(res[0.0])
    assert good < 1e-3, good
    assert naive > 10 * good, (naive, good)


def test_newton_env_runs_and_resets_scenes_independently() -> None:
    """The environment on the Newton backend steps, and resetting one scene leaves the other's state untouched."""
    env = WritingVecEnv(WritingEnvConfig(num_envs=2, backend="newton"))
    obs, _ = env.reset(seed=0)
    for _ in range(5):
        obs, r, te, tr, _ = env.step(np.zeros((2, 6)))
    assert obs.shape == (2, 29) and np.isfinite(obs).all() and np.isfinite(r).all()
    sim = env.sim
    before = (sim.state.q[1].copy(), sim.state.pen_c[1].copy(), sim.state.wrist[1].copy())
    sim.reset(np.random.default_rng(9), np.array([True, False]))
    np.testing.assert_allclose(sim.state.q[1], before[0], atol=1e-6)
    np.testing.assert_allclose(sim.state.pen_c[1], before[1], atol=1e-6)
    np.testing.assert_allclose(sim.state.wrist[1], before[2], atol=1e-6)
    _, _, wrist0, _ = initial_configuration(sim.hand, sim.tac, sim.cfg, sim.params)
    assert abs(sim.state.wrist[0, 2] - wrist0[0, 2]) < 1e-3


def test_newton_estimator_levers_sit_at_newton_contact_points() -> None:
    """The estimator applies each pad force where Newton's contact acts (the pen surface, one taxel radius inside the taxel centres), within 0.2 mm."""
    env = WritingVecEnv(WritingEnvConfig(num_envs=2, backend="newton", episode_steps=20), shape="circle")
    env.reset(seed=2)
    assert env.est.cfg.lever_depth == env.cfg.tactile.taxel_radius
    dist = []
    for _ in range(6):
        _, _, _, _, info = env.step(np.zeros((2, 6)))
        truth = env.sim.ground_truth()
        lever = env.est.lever_points(info["record"].frame)
        on = info["record"].frame.in_contact & (truth.finger_normal > 0)
        dist.append(np.linalg.norm(lever - truth.finger_point, axis=-1)[on])
    assert np.median(np.concatenate(dist)) < 2e-4


def test_newton_tip_stays_on_the_paper_after_touchdown() -> None:
    """After the first touch the tip does not bounce: at most two losses of contact per trial (the 12 mm/s approach after every lost step bounced it every other step)."""
    from softact.rigid.writing.training import rollout

    r = rollout(WritingEnvConfig(backend="newton", episode_steps=60), None, shape="circle", trials=5, seed=0)
    on = r.tip_force[:-1] > 0.05
    for e in range(on.shape[1]):
        first = int(np.argmax(on[:, e]))
        assert on[:, e].any()
        losses = np.sum(on[first:-1, e] & ~on[first + 1:, e])
        assert losses <= 2, f"trial {e}: {losses} losses of contact after touchdown"


def test_newton_tilt_moves_the_tip_on_the_paper_only_with_a_firm_grip() -> None:
    """On the paper (tip friction 0.06) the scripted tilt moves the tip by under 30 % of the request at the settled ~2 N grip (the pads slip along the pen), by over 45 % at a ~4 N grip."""
    import dataclasses

    from softact.rigid.writing.newton_sim import NewtonSimConfig
    from softact.rigid.writing.scripted import ScriptedConfig, controller_for_task
    from softact.rigid.writing.wrist import WristConfig

    moved = {}
    for squeeze in (0.0002, 0.0005):
        dr = RandomisationConfig(tip_friction=(0.06, 0.06), finger_static_friction=(0.75, 0.75), finger_sliding_friction=(0.5, 0.5), grasp_vertical=(0.0, 0.002))
        cfg = WritingEnvConfig(num_envs=2, backend="newton", randomisation=dr, wrist=WristConfig(workspace_radius=1.0), newton=NewtonSimConfig(squeeze=squeeze))
        env = WritingVecEnv(cfg, shape="circle")
        env.reset(seed=0)
        for _ in range(20):
            env.step(np.zeros((2, 6)))
        assert np.all(env.sim.ground_truth().tip_force > 0.2)
        ctl = controller_for_task(ScriptedConfig(), cfg)
        tip0 = env.sim.ground_truth().tip.copy()
        for _ in range(10):
            dq = ctl.joint_increment(env.sim.state.q, np.tile([3e-4, 0.0], (2, 1))).reshape(2, 6)
            env.step(dq / (cfg.hand.v_max * cfg.control_dt))
        assert np.all(env.sim.ground_truth().tip_force > 0.05)
        moved[squeeze] = (env.sim.ground_truth().tip - tip0)[:, 0] / 3e-3
    assert np.all(moved[0.0002] < 0.3), moved
    assert np.all(moved[0.0005] > 0.45) and np.all(moved[0.0005] > 2 * moved[0.0002]), moved


@pytest.mark.slow
def test_newton_scripted_beats_still_fingers_on_the_small_shapes() -> None:
    """Newton, seed 0, 5 trials, heart and figure-eight: the shipped config (tilt bounds, wrist tied to the fingers' reach) beats still fingers and the same controller with the 6 mm wrist; with that wrist the bounds beat still fingers and the unbounded controller does not."""
    from pathlib import Path

    from softact.config import load_config
    from softact.rigid.writing.training import WritingRunConfig, rollout, scripted_controller

    path = Path(__file__).parents[3] / "configs" / "writing_newton_bc.yaml"
    cfg = load_config(WritingRunConfig, path, [])
    assert cfg.scripted.max_pad_offset > 0 and cfg.scripted.max_tip_offset > 0 and cfg.env.wrist.tip_tolerance > 0
    old_wrist = ["env.wrist.workspace_radius=0.006", "env.wrist.tip_tolerance=0", "env.wrist.xy_feedforward=0"]
    wide = load_config(WritingRunConfig, path, old_wrist)
    previous = load_config(WritingRunConfig, path, old_wrist + ["scripted.max_pad_offset=0", "scripted.max_tip_offset=0", "scripted.k_ff=0", "scripted.tilt_gain=0.056"])
    for shape in ("heart", "figure_eight"):
        err = {name: rollout(c.env, agent, shape=shape, trials=5, seed=0).metrics()["summary"]["rms_tracking_error_mm"]
               for name, c, agent in (("hold", cfg, None), ("shipped", cfg, scripted_controller(cfg)), ("hold_6mm", wide, None),
                                      ("limited_6mm", wide, scripted_controller(wide)), ("previous_6mm", previous, scripted_controller(previous)))}
        assert err["shipped"] < 0.95 * err["hold"] and err["shipped"] < 0.8 * err["limited_6mm"], (shape, err)
        assert err["limited_6mm"] < 0.95 * err["hold_6mm"] < err["previous_6mm"], (shape, err)
