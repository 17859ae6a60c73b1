"""Tests of the writing task: reward terms, wrist control, estimator accuracy, environment contract."""

from __future__ import annotations

import numpy as np
import pytest

from softact.rigid.writing.env import OBS_DIM, WritingEnvConfig, WritingVecEnv
from softact.rigid.writing.rewards import reward_terms, total_reward
from softact.rigid.writing.sim import RandomisationConfig, SimConfig
from softact.rigid.writing.trajectories import SHAPES, target_sequence
from softact.rigid.writing.wrist import WristConfig, planar_velocity, vertical_velocity


def test_reward_terms_match_the_formulas() -> None:
    """Each reward term equals its closed form from the issue, including the three r_con branches."""
    x_ext = np.array([[0.003, 0.004, 0.002], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    x_tg = np.zeros((3, 2))
    a = np.ones((3, 6))
    a_prev = np.zeros((3, 6))
    f_int = np.array([[1.0, 2.0, 3.0], [1.0, 0.0, 1.0], [0.0, 0.0, 0.0]])
    contact = np.array([[True, True, True], [True, False, True], [False, False, False]])
    f_ext = np.array([0.5, 1.0, 0.0])
    t = reward_terms(x_ext, x_tg, 0.0, a, a_prev, f_int, contact, f_ext, f_th=0.5, length_unit=1e-3)
    assert t["pos"][0] == pytest.approx(-np.log10(5.0 + 3.0))  # 5 mm
    assert t["height"][0] == pytest.approx(-np.log10(2.0 + 3.0))
    assert t["pos"][1] == pytest.approx(-np.log10(3.0))
    np.testing.assert_allclose(t["time"], 0.5)
    np.testing.assert_allclose(t["smooth"], -0.01 * np.sqrt(6.0))
    np.testing.assert_allclose(t["con"], [0.006, -0.05, -0.5])
    np.testing.assert_allclose(t["ext"], [0.0, -0.04, -0.04])
    np.testing.assert_allclose(total_reward(t), sum(t[k] for k in t))
    literal = reward_terms(x_ext, x_tg, 0.0, a, a_prev, f_int, contact, f_ext, length_unit=1.0)
    assert literal["pos"][0] == pytest.approx(-np.log10(0.005 + 3.0))


def test_wrist_admittance_and_workspace() -> None:
    """The wrist descends without contact, rises on excess force, and moves only when the target leaves the workspace."""
    cfg = WristConfig()
    v = vertical_velocity(cfg, np.array([0.0, 0.5, 0.7, 100.0]))
    assert v[0] == -cfg.approach_speed and v[1] == 0.0
    assert v[2] == pytest.approx(cfg.admittance * 0.2) and v[3] == cfg.v_z_max
    # Once the tip has touched the paper, a lost contact is re-approached slowly.
    v = vertical_velocity(cfg, np.array([0.0, 0.0, 0.7]), touched=np.array([True, False, True]))
    assert v[0] == -cfg.reapproach_speed and v[1] == -cfg.approach_speed and v[2] == pytest.approx(cfg.admittance * 0.2)
    inside = planar_velocity(cfg, np.zeros((1, 2)), np.array([[cfg.workspace_radius * 0.9, 0.0]]))
    outside = planar_velocity(cfg, np.zeros((1, 2)), np.array([[0.0, cfg.workspace_radius + 0.001]]))
    np.testing.assert_allclose(inside, 0.0)
    assert outside[0, 1] == pytest.approx(cfg.xy_gain * 0.001) and outside[0, 0] == 0.0


def test_wrist_keeps_the_target_within_the_fingers_reach() -> None:
    """With the Newton config's wrist: no motion for a reachable target, motion towards it beyond the reach or a large tip error, feed-forward only then."""
    cfg = WristConfig(workspace_radius=0.0025, tip_tolerance=0.002, xy_feedforward=1.0)
    w = np.zeros((4, 2))
    target = np.array([[0.002, 0.0], [0.0, 0.003], [0.001, 0.0], [0.002, 0.0]])
    tip = np.array([[0.0015, 0.0], [0.0, 0.003], [0.001, -0.003], [0.0, 0.0]])
    vtg = np.full((4, 2), 0.001)
    v = planar_velocity(cfg, w, target, vtg, tip)
    # Target within 2.5 mm of the wrist axis and the tip within 2 mm of it: the fingers' job.
    np.testing.assert_allclose(v[0], 0.0)
    np.testing.assert_allclose(v[3], 0.0)
    # Target 3 mm off the axis: k·0.5 mm towards it, plus the target velocity.
    np.testing.assert_allclose(v[1], [0.001, cfg.xy_gain * 0.0005 + 0.001], atol=1e-12)
    # Target reachable but the estimated tip 3 mm away from it (the fingers did not get there): k·1 mm towards the target from the tip.
    np.testing.assert_allclose(v[2], [0.001, cfg.xy_gain * 0.001 + 0.001], atol=1e-12)
    # The wrist-axis reference alone (defaults: 6 mm, no tip term, no feed-forward) does not move for any of these.
    np.testing.assert_allclose(planar_velocity(WristConfig(), w, target, vtg, tip), 0.0)
    # The speed limit bounds the norm of the sum.
    fast = planar_velocity(cfg, np.zeros((1, 2)), np.array([[0.05, 0.05]]), np.array([[0.05, 0.0]]), np.zeros((1, 2)))
    assert np.linalg.norm(fast) == pytest.approx(cfg.v_xy_max)


def test_wrist_translation_uses_the_estimated_tip() -> None:
    """In the full method the wrist's tip term acts on the estimator's tip, not the simulator's: a shifted estimate moves the wrist along the shift."""
    import dataclasses

    wrist = WristConfig(workspace_radius=1.0, tip_tolerance=0.002, v_xy_max=1.0)
    cfg = WritingEnvConfig(num_envs=2, episode_steps=10, sim=SimConfig(dt=0.002), wrist=wrist, randomisation=RandomisationConfig(grasp_vertical=(0.0, 0.0)))
    env = WritingVecEnv(cfg, shape="circle")
    env.reset(seed=0)
    assert env._estimate is not None
    target = env.targets[:, 1]
    fake = env._estimate.x_ext.copy()
    fake[0, :2] = target[0] - np.array([0.005, 0.0])  # estimate 5 mm behind the target in -x
    fake[1, :2] = target[1]  # estimate on the target
    env._estimate = dataclasses.replace(env._estimate, x_ext=fake)
    w0 = env.sim.state.wrist.copy()
    env.step(np.zeros((2, 6)))
    moved = (env.sim.state.wrist - w0)[:, :2]
    np.testing.assert_allclose(moved[0], [wrist.xy_gain * 0.003 * cfg.control_dt, 0.0], rtol=0.05, atol=1e-7)
    np.testing.assert_allclose(moved[1], 0.0, atol=1e-9)


def test_newton_config_ties_the_wrist_to_the_finger_controller() -> None:
    """configs/writing_newton_bc.yaml: wrist workspace = the tilt's tip-offset bound, tip tolerance = where the finger request saturates; the NumPy defaults are unchanged."""
    from pathlib import Path

    from softact.config import load_config
    from softact.rigid.writing.training import WritingRunConfig

    cfg = load_config(WritingRunConfig, Path(__file__).parents[3] / "configs" / "writing_newton_bc.yaml", [])
    assert cfg.env.wrist.workspace_radius == pytest.approx(cfg.scripted.max_tip_offset) and cfg.scripted.max_tip_offset > 0
    assert cfg.env.wrist.tip_tolerance == pytest.approx(cfg.scripted.max_step / cfg.scripted.k_p)
    assert cfg.env.wrist.xy_feedforward == 1.0
    default = WristConfig()
    assert (default.workspace_radius, default.tip_tolerance, default.xy_feedforward) == (0.006, 0.0, 0.0)


def test_shapes_start_at_the_origin() -> None:
    """Every target shape starts at the pen's start point and has finite velocity."""
    for name in SHAPES:
        x, v = target_sequence(name, 50, 0.005, 0.05)
        np.testing.assert_allclose(x[0], 0.0, atol=1e-12)
        assert np.all(np.isfinite(v)) and np.abs(x).max() > 0.002


@pytest.fixture(scope="module")
def static_env() -> WritingVecEnv:
    """Two scenes, tip starting on the paper, compliant wrist on the estimate."""
    cfg = WritingEnvConfig(num_envs=2, episode_steps=40, sim=SimConfig(dt=0.002), randomisation=RandomisationConfig(grasp_vertical=(0.0, 0.0)))
    env = WritingVecEnv(cfg, shape="circle")
    env.reset(seed=3)
    return env


def test_estimator_error_bounded_on_a_static_grasp(static_env: WritingVecEnv) -> None:
    """With the fingers still, the estimated axis, tip and tip force stay close to simulator truth."""
    env = static_env
    errs = []
    for _ in range(20):
        _, _, term, trunc, info = env.step(np.zeros((2, 6)))
        assert not term.any() and not trunc.any()
        rec = info["record"]
        ang = np.degrees(np.arccos(np.clip((rec.estimate.p_obj * rec.axis_true).sum(-1), -1, 1)))
        errs.append((ang, np.linalg.norm(rec.estimate.x_ext - rec.tip_true, axis=-1), np.abs(rec.estimate.f_ext - rec.tip_force_true)))
    ang, pos, force = (np.array([e[i] for e in errs[-5:]]) for i in range(3))
    # Measured on this seed (last 5 steps, both scenes): axis 0.14°, tip 0.23 mm, tip force 0.019 N
    # (seeds 0-5: at most 0.14°, 0.27 mm, 0.019 N); bounds are about 3x those.
    assert ang.max() < 0.5
    assert pos.max() < 0.00075
    assert force.max() < 0.06
    assert (rec.tip_force_true > 0.05).all()  # the wrist has brought the tip onto the paper


@pytest.mark.slow
def test_estimator_tip_force_under_random_finger_motion() -> None:
    """Under random finger motion the tip-force estimate stays within 0.3 N of truth at the 90th percentile (0.34 N with the tip friction pinned at weight 0.3, 1.2 N at tactile weight 0.1)."""
    env = WritingVecEnv(WritingEnvConfig(num_envs=6))
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    errs = []
    for k in range(60):
        _, _, _, _, info = env.step(rng.normal(0.0, 0.4, (6, 6)))
        if k >= 20:
            errs.append(np.abs(info["record"].estimate.f_ext - info["record"].tip_force_true))
    assert np.percentile(np.concatenate(errs), 90) < 0.3


def test_observation_uses_estimates_not_truth(static_env: WritingVecEnv) -> None:
    """The extrinsic slots of the observation are the estimator's values, never the truth."""
    env = static_env
    obs, _, _, _, info = env.step(np.zeros((2, 6)))
    rec = info["record"]
    assert obs.shape == (2, OBS_DIM) and obs.dtype == np.float32
    np.testing.assert_allclose(obs[:, 22:25], rec.estimate.p_obj, atol=1e-6)
    np.testing.assert_allclose(obs[:, 28], rec.estimate.f_ext, atol=1e-5)
    assert not np.allclose(obs[:, 28], rec.tip_force_true, atol=1e-3)


def test_variants_without_perception_zero_the_extrinsic_slots() -> None:
    """Raw SP keeps its wrist still and sees zeros where the estimate would be."""
    cfg = WritingEnvConfig(num_envs=1, variant="raw_sp", episode_steps=3, sim=SimConfig(dt=0.002, settle_time=0.02))
    env = WritingVecEnv(cfg)
    obs, _ = env.reset(seed=0)
    w0 = env.sim.state.wrist.copy()
    for _ in range(3):
        obs, _, _, trunc, info = env.step(np.ones((1, 6)))
    np.testing.assert_allclose(info["final_obs"][:, 22:], 0.0)
    assert trunc.all()
    np.testing.assert_allclose(info["record"].wrist, w0)


def test_actions_move_targets_by_vmax_dt_within_limits() -> None:
    """An action of +1 moves each joint target by v_max·dt and targets never leave the limits."""
    cfg = WritingEnvConfig(num_envs=1, episode_steps=5, sim=SimConfig(dt=0.002, settle_time=0.02))
    env = WritingVecEnv(cfg)
    env.reset(seed=1)
    before = env.sim.state.q_target.copy()
    env.step(np.full((1, 6), 1.0))
    np.testing.assert_allclose(env.sim.state.q_target - before, cfg.hand.v_max * cfg.control_dt, atol=1e-12)
    for _ in range(3):
        env.step(np.full((1, 6), 50.0))
    assert np.all(env.sim.state.q_target <= cfg.hand.upper + 1e-12)


def test_dropped_pen_is_charged_the_unplayed_steps() -> None:
    """When the pen is lost the episode ends with the remaining steps charged at the dropped-state reward."""
    cfg = WritingEnvConfig(num_envs=1, episode_steps=40, drop_steps=3, sim=SimConfig(settle_time=0.02))
    env = WritingVecEnv(cfg)
    env.reset(seed=0)
    env.sim.state.wrist[:, 0] += 0.05  # pull the hand away from the pen
    for t in range(1, 30):
        _, r, term, trunc, info = env.step(np.zeros((1, 6)))
        if term[0]:
            break
    assert term[0] and not trunc[0]
    terms = info["terms"]
    per_step = terms["pos"] + terms["height"] + terms["time"] - 0.5 - 0.08 * cfg.wrist.force_target
    np.testing.assert_allclose(info["drop_penalty"], per_step * (40 - t), rtol=1e-6)
    np.testing.assert_allclose(r, total_reward(terms) + info["drop_penalty"], rtol=1e-5)
    assert info["drop_penalty"][0] < -10


def test_diverged_scene_terminates_with_a_finite_final_obs() -> None:
    """A scene whose state turns non-finite is terminated and its info['final_obs'] row holds no NaN or inf."""
    cfg = WritingEnvConfig(num_envs=2, episode_steps=5, sim=SimConfig(settle_time=0.02))
    env = WritingVecEnv(cfg)
    env.reset(seed=0)
    advance = env.sim.advance

    def diverge(duration: float) -> None:
        advance(duration)
        env.sim.state.pen_c[0] = np.nan
        env.sim.readings[0] = np.nan

    env.sim.advance = diverge  # type: ignore[method-assign]
    obs, r, term, trunc, info = env.step(np.zeros((2, 6)))
    assert term[0] and not trunc[0]
    assert np.isfinite(info["final_obs"]).all() and np.isfinite(obs).all() and np.isfinite(r).all()
