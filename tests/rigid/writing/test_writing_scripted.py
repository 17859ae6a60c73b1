"""Tests of the scripted reference controller and its behaviour-cloning warm start."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from softact.cli import main
from softact.rigid.writing.bc import BCConfig, clone_scripted
from softact.rigid.writing.env import OBS_DIM, WritingEnvConfig
from softact.rigid.writing.hand import HandConfig, finger_axes, forward_kinematics, grasp_angles
from softact.rigid.writing.ppo import PPOConfig
from softact.rigid.writing.scripted import ScriptedConfig, ScriptedController, contact_jacobian
from softact.rigid.writing.sim import SimConfig
from softact.rigid.writing.training import WritingRunConfig, load_writing_agent, rollout, train_writing

PAD_R = 0.010


def _grasp_q(n: int = 1) -> np.ndarray:
    hand = HandConfig()
    q = grasp_angles(hand, hand.base_radius - 0.0025 - 0.0003, 0.1, PAD_R)
    return np.tile(q, (n, 3, 1))


def _contact_points(q: np.ndarray, q_ref: np.ndarray) -> np.ndarray:
    """Pad material points at ``q`` that touch a vertical pen at ``q_ref`` (normal ``−u``), by forward kinematics alone."""
    u, _ = finger_axes()
    hand = HandConfig()
    ref = forward_kinematics(hand, np.zeros((q.shape[0], 3)), q_ref, PAD_R)
    local = np.einsum("efji,fj->efi", ref.pad_rot, -u)  # the point's direction in the pad frame
    pose = forward_kinematics(hand, np.zeros((q.shape[0], 3)), q, PAD_R)
    return pose.pad_centre + PAD_R * np.einsum("efij,efj->efi", pose.pad_rot, local)


def test_contact_jacobian_matches_finite_differences() -> None:
    """The radial and vertical rows of the contact Jacobian equal central differences of the pad material point's forward kinematics."""
    q = _grasp_q() + np.random.default_rng(0).normal(0, 0.05, (1, 3, 2))
    _, J = contact_jacobian(HandConfig(), q, PAD_R)
    u, _ = finger_axes()
    h = 1e-6
    for k in range(2):
        dq = np.zeros_like(q)
        dq[..., k] = h
        dp = (_contact_points(q + dq, q) - _contact_points(q - dq, q)) / (2 * h)
        np.testing.assert_allclose(J[0, :, 0, k], (dp[0] * u).sum(-1), rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(J[0, :, 1, k], dp[0, :, 2], rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("mode", ["translate", "tilt"])
def test_joint_increment_moves_contact_points_as_requested(mode: str) -> None:
    """On a static grasp the commanded joint step moves each contact point by the requested radial/vertical amount to first order."""
    if mode == "translate":
        cfg = ScriptedConfig(translation_gain=1.0, tilt_gain=0.0, vertical_weight=1.0, regularisation=1e-12)
    else:
        cfg = ScriptedConfig(translation_gain=0.0, tilt_gain=0.056, vertical_weight=1.0, regularisation=1e-12)
    ctl = ScriptedController(cfg)
    q = _grasp_q()
    d = np.array([[2e-6, -1e-6]])  # small: first order
    dq = ctl.joint_increment(q, d)
    dp = _contact_points(q + dq, q) - _contact_points(q, q)
    u, _ = finger_axes()
    du = (d @ u[:, :2].T)[0]
    np.testing.assert_allclose((dp[0] * u).sum(-1), cfg.translation_gain * du, atol=2e-9)
    np.testing.assert_allclose(dp[0, :, 2], cfg.tilt_gain * du, atol=2e-9)
    # The tilt pattern's vertical motions cancel over the three pads: the pen's height is kept.
    assert abs(dp[0, :, 2].sum()) < 5e-9  # second-order residue; the requested motions are ~1e-7 m


def test_action_is_bounded_and_keeps_its_direction() -> None:
    """A large error saturates the largest action component at 1 without changing the direction of the joint step."""
    ctl = ScriptedController(ScriptedConfig(max_step=1.0))
    obs = np.zeros((2, OBS_DIM), np.float32)
    lo, hi = HandConfig().lower, HandConfig().upper
    obs[:, :6] = ((_grasp_q(2) - lo) / (hi - lo)).reshape(2, 6)
    obs[0, 6:8] = [0.05, 0.0]  # 0.5 mm, cm units
    obs[1, 6:8] = [5.0, 0.0]  # 50 mm
    a = ctl.action(obs)
    assert np.abs(a[1]).max() == pytest.approx(1.0) and np.abs(a[0]).max() < 1.0
    np.testing.assert_allclose(a[1] / np.linalg.norm(a[1]), a[0] / np.linalg.norm(a[0]), atol=1e-9)


def test_scripted_controller_tracks_better_than_holding() -> None:
    """On a seeded short circle rollout the scripted controller's tip ends closer to the target than the hold policy's."""
    cfg = WritingEnvConfig(num_envs=3, episode_steps=140)
    ctl = ScriptedController(ScriptedConfig())
    r_s = rollout(cfg, ctl, shape="circle", trials=3, seed=0, steps=50)
    r_h = rollout(cfg, None, shape="circle", trials=3, seed=0, steps=50)
    e_s = r_s.metrics()["summary"]["rms_tracking_error_mm"]
    e_h = r_h.metrics()["summary"]["rms_tracking_error_mm"]
    assert np.isfinite(e_s) and e_s < 0.8 * e_h


def test_bc_clones_the_scripted_actions_and_writes_a_loadable_run(tmp_path: Path) -> None:
    """A tiny behaviour-cloning run fits the scripted actions far below their variance and writes a run dir eval can load."""
    env = WritingEnvConfig(num_envs=2, episode_steps=20, sim=SimConfig(settle_time=0.02))
    ppo = PPOConfig(num_envs=2, num_steps=8, num_minibatches=2, hidden=32)
    bc = BCConfig(steps_per_round=60, dagger_rounds=1, epochs=150, batch_size=32, learning_rate=3e-3)
    res = clone_scripted(env, ppo, bc, ScriptedConfig(), tmp_path / "bc")
    last = res.rounds[-1]
    assert res.transitions == 120 and last["train_mse"] < 0.2 * last["action_var"]
    doc = json.loads((tmp_path / "bc" / "bc.json").read_text())
    assert len(doc["rounds"]) == 2
    agent = load_writing_agent(tmp_path / "bc", WritingRunConfig(env=env, ppo=ppo))
    assert agent.log_std is not None and torch.allclose(agent.log_std, torch.full((6,), bc.log_std))
    r = rollout(env, agent, shape="circle", trials=2, seed=0, steps=3)
    assert np.isfinite(r.metrics()["summary"]["rms_tracking_error_mm"])
    # PPO fine-tunes from the clone: resuming the run dir starts at update 1 from the cloned weights.
    ft = train_writing(WritingRunConfig(env=env, ppo=dataclasses.replace(ppo, total_timesteps=32)), tmp_path / "bc", resume=True, progress=False)
    assert ft.global_step == 32 and [h["update"] for h in ft.history] == [1.0, 2.0]


def test_cli_eval_accepts_the_scripted_policy(capsys: pytest.CaptureFixture[str]) -> None:
    """`softact writing eval --run-dir scripted --json` rolls out the scripted controller and prints the metrics."""
    rc = main(["writing", "eval", "--run-dir", "scripted", "--trials", "1", "--json",
               "--set", "env.num_envs=1", "--set", "ppo.num_envs=1", "--set", "ppo.num_minibatches=1",
               "--set", "env.episode_steps=4", "--set", "env.sim.settle_time=0.02"])
    assert rc == 0
    m = json.loads(capsys.readouterr().out)
    assert m["summary"]["steps_alive"] == 4


def test_cli_eval_out_writes_metrics_and_config(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """`softact writing eval --out DIR` writes metrics.json (as --json prints) and config.json (config and arguments)."""
    out = tmp_path / "ev"
    rc = main(["writing", "eval", "--run-dir", "scripted", "--trials", "1", "--seed", "3", "--shape", "line", "--json",
               "--out", str(out), "--set", "env.num_envs=1", "--set", "ppo.num_envs=1", "--set", "ppo.num_minibatches=1",
               "--set", "env.episode_steps=4", "--set", "env.sim.settle_time=0.02"])
    assert rc == 0
    printed = json.loads(capsys.readouterr().out)
    written = json.loads((out / "metrics.json").read_text())
    assert json.dumps(written, sort_keys=True) == json.dumps(printed, sort_keys=True)  # NaN-safe equality
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["shape"] == "line" and cfg["trials"] == 1 and cfg["seed"] == 3 and cfg["run_dir"] == "scripted"
    assert cfg["config"]["env"]["episode_steps"] == 4 and "env.episode_steps=4" in cfg["overrides"]
    assert sorted(p.name for p in out.iterdir()) == ["config.json", "metrics.json"]  # no temporary files left


def test_grip_term_acts_only_with_the_tip_on_the_paper() -> None:
    """The grip term squeezes (inward radial pad motion) only where the observed tip-force estimate shows contact; in the air the action is the pure tilt."""
    cfg = ScriptedConfig(grip_force=3.0, grip_gain=2e-4)
    ctl, tilt_only = ScriptedController(cfg), ScriptedController(dataclasses.replace(cfg, grip_gain=0.0))
    obs = np.zeros((2, OBS_DIM), np.float32)
    lo, hi = HandConfig().lower, HandConfig().upper
    obs[:, :6] = ((_grasp_q(2) - lo) / (hi - lo)).reshape(2, 6)
    obs[:, 6:8] = [0.01, 0.0]
    obs[:, 19:22] = 2.0  # pads read 2 N: 1 N below the grip force
    obs[0, 28], obs[1, 28] = 0.0, 0.5  # tip force estimate: in the air, on the paper
    a, a0 = ctl.action(obs), tilt_only.action(obs)
    np.testing.assert_allclose(a[0], a0[0], atol=1e-12)
    assert np.abs(a[1] - a0[1]).max() > 0.1
    # The extra motion moves every pad inward (towards the pen).
    q = lo + obs[1, :6].reshape(1, 3, 2) * (hi - lo)
    pts, J = contact_jacobian(HandConfig(), q, PAD_R)
    dq = ((a[1] - a0[1]) * HandConfig().v_max * 0.05).reshape(1, 3, 2)
    assert np.all(np.einsum("efk,efk->ef", J[..., 0, :], dq) < 0)


def _obs_of(q: np.ndarray) -> np.ndarray:
    lo, hi = HandConfig().lower, HandConfig().upper
    obs = np.zeros((q.shape[0], OBS_DIM))
    obs[:, :6] = ((q - lo) / (hi - lo)).reshape(q.shape[0], 6)
    return obs


def test_pad_offset_follows_the_requested_tilt() -> None:
    """The pads' tilt read from the joint angles is zero for the symmetric grasp and grows along the requested displacement, linearly in it."""
    ctl = ScriptedController(ScriptedConfig())
    q0 = _grasp_q(1)
    np.testing.assert_allclose(ctl.pad_offset(_obs_of(q0)), 0.0, atol=1e-12)
    d = np.array([[2e-4, -1e-4]])
    q1 = q0 + ctl.joint_increment(q0, d)
    q2 = q1 + ctl.joint_increment(q1, d)
    g1, g2 = ctl.pad_offset(_obs_of(q1))[0], ctl.pad_offset(_obs_of(q2))[0]
    assert g1 @ d[0] / (np.linalg.norm(g1) * np.linalg.norm(d)) > 0.999
    np.testing.assert_allclose(g2, 2 * g1, rtol=0.05)


def test_pad_tilt_limit_stops_the_wind_up_but_lets_the_tilt_come_back() -> None:
    """Beyond ``max_pad_offset`` the controller requests no further tilt outward and pulls back onto the bound; a request back inside passes unchanged; without the limit the outward request stands."""
    base = ScriptedConfig(max_step=0.1)
    free = ScriptedController(base)
    q = _grasp_q(1)
    for _ in range(40):  # tilt the pads along +x
        q = q + free.joint_increment(q, np.array([[1e-4, 0.0]]))
    obs = _obs_of(np.repeat(q, 3, 0))
    g = free.pad_offset(obs)[0]
    assert g[0] > 0 and abs(g[1]) < 0.05 * g[0]
    limited = ScriptedController(dataclasses.replace(base, max_pad_offset=0.8 * g[0]))
    radius = 0.8 * g[0] / base.tilt_gain
    obs[0, 6:8] = [0.1, 0.0]  # target 1 mm further out (+x, cm units)
    obs[1, 6:8] = [-0.1, 0.0]  # target 1 mm back
    obs[2, 6:8] = [0.0, 0.1]  # sideways
    d_lim, d_free = limited.displacement(obs), free.displacement(obs)
    D = g / base.tilt_gain
    assert d_free[0, 0] > 0 and d_lim[0, 0] < 0  # outward request replaced by a pull back onto the bound
    np.testing.assert_allclose(np.linalg.norm(D + d_lim[0]), radius, rtol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(D + d_lim[2]), radius, rtol=1e-9)
    loose = ScriptedController(dataclasses.replace(base, max_pad_offset=2.0 * g[0]))
    np.testing.assert_allclose(loose.displacement(obs)[1], d_free[1], atol=1e-12)  # well inside the bound: unchanged


def test_tip_offset_limit_keeps_the_requested_tip_near_the_wrist_axis() -> None:
    """With ``max_tip_offset`` the estimated tip plus the request stays within the disc around the wrist axis (observed ``x̂_ext − x_wrist``)."""
    ctl = ScriptedController(ScriptedConfig(max_step=0.1, k_p=1.0, max_tip_offset=0.0025))
    obs = np.zeros((2, OBS_DIM))
    lo, hi = HandConfig().lower, HandConfig().upper
    obs[:, :6] = ((_grasp_q(2) - lo) / (hi - lo)).reshape(2, 6)
    obs[:, 25:27] = [0.2, 0.0]  # tip estimated 2 mm from the wrist axis along +x
    obs[0, 6:8] = [0.3, 0.0]  # target 3 mm further out
    obs[1, 6:8] = [-0.3, 0.0]  # target 3 mm back through the axis
    d = ctl.displacement(obs)
    np.testing.assert_allclose(d[0], [0.0005, 0.0], atol=1e-12)
    np.testing.assert_allclose(d[1], [-0.003, 0.0], atol=1e-12)
