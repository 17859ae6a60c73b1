"""PPO smoke, checkpoint/resume, CLI and (slow) gymnasium cross-check tests."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from softact.cli import main
from softact.rigid.writing.env import WritingEnvConfig
from softact.rigid.writing.ppo import PPOConfig
from softact.rigid.writing.sim import SimConfig
from softact.rigid.writing.training import WritingRunConfig, load_writing_agent, rollout, train_writing


def _tiny(total: int) -> WritingRunConfig:
    env = WritingEnvConfig(num_envs=2, episode_steps=6, sim=SimConfig(settle_time=0.02))
    return WritingRunConfig(env=env, ppo=PPOConfig(total_timesteps=total, num_envs=2, num_steps=8, num_minibatches=2, hidden=32, checkpoint_every=1))


def test_ppo_smoke_run_writes_outputs_and_resumes(tmp_path: Path) -> None:
    """Two updates write config, checkpoint, history and curve; resuming continues to the third update."""
    run = tmp_path / "run"
    res = train_writing(_tiny(32), run, progress=False)
    assert res.global_step == 32 and len(res.history) == 2
    for name in ("config.json", "checkpoint.pt", "history.json", "curve.png"):
        assert (run / name).stat().st_size > 0
    assert json.loads((run / "config.json").read_text())["env"]["num_envs"] == 2
    assert all(np.isfinite(h["policy_loss"]) for h in res.history)
    res2 = train_writing(_tiny(48), run, resume=True, progress=False)
    assert res2.global_step == 48 and [h["update"] for h in res2.history] == [1.0, 2.0, 3.0]
    agent = load_writing_agent(run, _tiny(48))
    r = rollout(_tiny(48).env, agent, shape="line", trials=2, seed=0, steps=3)
    assert r.tip.shape == (3, 2, 3) and np.isfinite(r.metrics()["summary"]["rms_tracking_error_mm"])


def test_value_warmup_leaves_the_actor_unchanged(tmp_path: Path) -> None:
    """Resuming a saved agent with value_warmup_updates=1 fits only the value in update 1; update 2 moves the actor."""
    import dataclasses

    import torch

    from softact.rigid.writing.env import ACT_DIM, OBS_DIM
    from softact.rigid.writing.ppo import Agent, _save_checkpoint

    run = tmp_path / "ft"
    run.mkdir()
    torch.manual_seed(3)
    start = Agent(OBS_DIM, ACT_DIM, hidden=32)
    _save_checkpoint(run / "checkpoint.pt", start, torch.optim.Adam(start.parameters(), lr=1e-3), 0, 0, [])
    init = {k: v.clone() for k, v in start.state_dict().items()}

    def cfg(total: int) -> WritingRunConfig:
        base = _tiny(total)
        return dataclasses.replace(base, ppo=dataclasses.replace(base.ppo, value_warmup_updates=1, learning_rate=1e-2))

    def moved(agent: torch.nn.Module, prefix: str) -> bool:
        return any(not torch.equal(v, init[k]) for k, v in agent.state_dict().items() if k.startswith(prefix))

    res = train_writing(cfg(16), run, resume=True, progress=False)
    assert [h["value_warmup"] for h in res.history] == [1.0]
    assert not moved(res.agent, "pi_") and not moved(res.agent, "log_std") and moved(res.agent, "v_")
    res2 = train_writing(cfg(32), run, resume=True, progress=False)
    assert [h["value_warmup"] for h in res2.history] == [1.0, 0.0] and moved(res2.agent, "pi_")


def test_cli_calibrate_and_sysid(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The calibrate and sysid commands fit synthetic data and print JSON with the documented keys."""
    assert main(["writing", "synth-data", "--out", str(tmp_path)]) == 0
    capsys.readouterr()
    assert main(["writing", "calibrate", str(tmp_path / "calibration.csv"), "--json", "--out", str(tmp_path / "cal.json")]) == 0
    doc = json.loads(capsys.readouterr().out)
    t0 = doc["taxels"][0]
    assert {"a", "b", "c", "error_pct", "no_dead_zone"} <= set(t0) and (tmp_path / "cal.json").exists()
    # The fitted curves recover the true parameters synth-data recorded (outliers and noise included).
    truth = json.loads((tmp_path / "synth_config.json").read_text())
    assert truth["seed"] == 0 and len(truth["taxels"]) == len(doc["taxels"]) == 8
    for fit, true in zip(doc["taxels"], truth["taxels"]):
        assert fit["a"] == pytest.approx(true["a"], rel=0.06) and fit["b"] == pytest.approx(true["b"], rel=0.01)
        assert fit["c"] == pytest.approx(true["c"], abs=0.01)
    rec = np.load(tmp_path / "joints.npz")
    np.savez(tmp_path / "two.npz", t=rec["t"][:200], target=rec["target"][:200, :2], measured=rec["measured"][:200, :2])
    # --set takes one KEY=VALUE (repeatable), so the recording may follow it.
    assert main(["writing", "fit-gains", "--json", "--set", "max_iterations=10", "--set", "seed=1", str(tmp_path / "two.npz")]) == 0
    gains = json.loads(capsys.readouterr().out)["joints"]
    assert set(gains) == {"joint0", "joint1"} and {"kp", "kd"} <= set(gains["joint0"])


def test_cli_bad_csv_is_a_clean_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A malformed CSV gives exit code 2 and a message naming file, row and column."""
    bad = tmp_path / "bad.csv"
    bad.write_text("taxel,voltage,force\n1,12,x\n", encoding="utf-8")
    assert main(["writing", "calibrate", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "bad.csv" in err and "row 2" in err and "'force'" in err


@pytest.mark.slow
def test_ppo_solves_cartpole() -> None:
    """PPO with CleanRL's CartPole settings reaches a 5-update mean training return above 250 (measured 296 by 73 k steps)."""
    from softact.rigid.writing.ppo import GymVecAdapter, train

    cfg = PPOConfig(total_timesteps=150_000, num_envs=4, num_steps=128, update_epochs=4, num_minibatches=4, learning_rate=2.5e-4,
                    ent_coef=0.01, hidden=64, shared_trunk=False, seed=1)
    env = GymVecAdapter("CartPole-v1", 4)
    res = train(env, env.observation_dim, env.action_dim, cfg, None, discrete=True, progress=False)
    rets = [h["episode_return"] for h in res.history if np.isfinite(h["episode_return"])]
    # CleanRL's ppo.py with these settings after 50 k steps: evaluation returns of 194-440 in
    # public model cards; this implementation's training return was ~190 at 50 k, ~280 at 100 k.
    assert max(np.mean(rets[i:i + 5]) for i in range(len(rets) - 5)) > 250


def test_ablation_writes_metrics_and_plots(tmp_path: Path) -> None:
    """The ablation runs all three variants and writes ablation.json with the documented metrics and both PNGs."""
    from softact.rigid.writing.ablation import run_ablation

    env = WritingEnvConfig(num_envs=2, sim=SimConfig(settle_time=0.02))
    doc = run_ablation(env, {}, tmp_path, shapes=("line",), trials=2, steps=3, seed=0)
    res = doc["results"]["line"]
    assert set(res) == {"raw_sp", "compliant_sp", "full"}
    for m in res.values():
        assert {"contact_fraction", "mean_tip_force_n", "rms_tracking_error_mm"} <= set(m["summary"])
        assert len(m["tip_force_over_time_n"]) == 3
    assert json.loads((tmp_path / "ablation.json").read_text())["steps"] == 3
    assert (tmp_path / "trajectories_line.png").stat().st_size > 0 and (tmp_path / "force_line.png").stat().st_size > 0


def test_ablation_force_curve_ignores_dropped_trials() -> None:
    """The force-over-time curve averages only trials still alive: a dropped trial's auto-reset episode is left out."""
    from softact.rigid.writing.ablation import alive_force_over_time
    from softact.rigid.writing.training import Rollout

    T, E = 4, 3
    force = np.array([[1.0, 2.0, 3.0], [1.0, 2.0, 9.0], [1.0, 8.0, 9.0], [5.0, 8.0, 9.0]])
    alive = np.array([[1, 1, 1], [1, 1, 0], [1, 0, 0], [0, 0, 0]], bool)
    z = np.zeros((T, E))
    r = Rollout(tip=np.zeros((T, E, 3)), target=np.zeros((T, E, 2)), tip_force=force, tip_force_est=z, axis_err_deg=z, tip_err_est=z, reward=z, alive=alive)
    mean, lo, hi = alive_force_over_time(r)
    np.testing.assert_allclose(mean[:3], [2.0, 1.5, 1.0])
    np.testing.assert_allclose(lo[:3], [1.0, 1.0, 1.0])
    np.testing.assert_allclose(hi[:3], [3.0, 2.0, 1.0])
    assert np.isnan(mean[3]) and np.isnan(lo[3]) and np.isnan(hi[3])


@pytest.mark.parametrize(("field", "value"), [("ent_coef", -0.01), ("vf_coef", 0.0), ("max_grad_norm", -1.0), ("target_kl", 0.0),
                                              ("init_log_std", float("inf")), ("device", "gpu")])
def test_ppo_config_rejects_bad_values(field: str, value: object) -> None:
    """Out-of-range PPO coefficients and an unparsable device are rejected with the field named."""
    from softact.errors import ConfigError

    with pytest.raises(ConfigError, match=f"^{field}: "):
        PPOConfig(**{field: value})


def test_resume_from_a_mismatched_checkpoint_is_an_input_error(tmp_path: Path) -> None:
    """Resuming from a checkpoint of other networks, or an unreadable one, raises InputError naming the checkpoint and the key."""
    import dataclasses

    import torch

    from softact.errors import InputError
    from softact.rigid.writing.env import ACT_DIM, OBS_DIM
    from softact.rigid.writing.ppo import Agent, _save_checkpoint

    run = tmp_path / "run"
    run.mkdir()
    torch.manual_seed(0)
    other = Agent(OBS_DIM, ACT_DIM, hidden=16)
    _save_checkpoint(run / "checkpoint.pt", other, torch.optim.Adam(other.parameters(), lr=1e-3), 1, 16, [])
    cfg = _tiny(32)
    with pytest.raises(InputError, match=r"checkpoint\.pt: key 'agent': networks do not match .*hidden=32"):
        train_writing(cfg, run, resume=True, progress=False)
    (run / "checkpoint.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(InputError, match=r"checkpoint\.pt: cannot read PPO checkpoint"):
        train_writing(cfg, run, resume=True, progress=False)
    shared = dataclasses.replace(cfg, ppo=dataclasses.replace(cfg.ppo, shared_trunk=True))
    same = Agent(OBS_DIM, ACT_DIM, hidden=32)
    _save_checkpoint(run / "checkpoint.pt", same, torch.optim.Adam(same.parameters(), lr=1e-3), 1, 16, [])
    with pytest.raises(InputError, match=r"key 'agent'.*shared_trunk=True"):
        train_writing(shared, run, resume=True, progress=False)


def _bc_like_config(run: Path) -> dict[str, object]:
    doc = {"bc": {"rounds": 3}, "scripted": {"gain": 1.0}, "ppo": {"seed": 99}, "env": {"num_envs": 2}}
    (run / "config.json").write_text(json.dumps(doc), encoding="utf-8")
    return doc


def test_resume_validates_the_checkpoint_before_touching_config_and_merges_it(tmp_path: Path) -> None:
    """A bad checkpoint leaves config.json untouched; a good resume keeps its bc/scripted sections and replaces ppo/env."""
    import torch

    from softact.errors import InputError
    from softact.rigid.writing.env import ACT_DIM, OBS_DIM
    from softact.rigid.writing.ppo import Agent, _save_checkpoint

    run = tmp_path / "bc"
    run.mkdir()
    before = _bc_like_config(run)
    (run / "checkpoint.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(InputError, match=r"checkpoint\.pt: cannot read PPO checkpoint"):
        train_writing(_tiny(16), run, resume=True, progress=False)
    assert json.loads((run / "config.json").read_text()) == before
    torch.manual_seed(0)
    agent = Agent(OBS_DIM, ACT_DIM, hidden=32)
    _save_checkpoint(run / "checkpoint.pt", agent, torch.optim.Adam(agent.parameters(), lr=1e-3), 0, 0, [])
    train_writing(_tiny(16), run, resume=True, progress=False)
    after = json.loads((run / "config.json").read_text())
    assert after["bc"] == before["bc"] and after["scripted"] == before["scripted"]
    assert after["ppo"]["seed"] == 0 and after["ppo"]["hidden"] == 32 and after["env"]["episode_steps"] == 6


def test_resume_without_a_checkpoint_is_an_input_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """--resume on a run dir without checkpoint.pt raises InputError naming the dir and the file, writing nothing."""
    from softact.errors import InputError

    run = tmp_path / "empty"
    run.mkdir()
    with pytest.raises(InputError, match=r"empty: cannot resume: .*no checkpoint\.pt"):
        train_writing(_tiny(16), run, resume=True, progress=False)
    assert list(run.iterdir()) == []
    assert main(["writing", "train", "--run-dir", str(tmp_path / "none"), "--resume", "--no-progress", "--set", "env.num_envs=2",
                 "--set", "ppo.num_envs=2", "--set", "ppo.num_steps=8", "--set", "ppo.num_minibatches=2"]) == 2
    assert "checkpoint.pt" in capsys.readouterr().err and not (tmp_path / "none").exists()


def test_checkpoints_load_with_weights_only(tmp_path: Path) -> None:
    """New checkpoints hold only plain types and tensors (weights_only=True without allow-lists) and restore NumPy's RNG exactly."""
    import torch

    from softact.rigid.writing.env import ACT_DIM, OBS_DIM
    from softact.rigid.writing.ppo import Agent, _numpy_rng_from_saved, _save_checkpoint

    np.random.seed(5)
    expect = np.random.get_state()
    agent = Agent(OBS_DIM, ACT_DIM, hidden=16)
    _save_checkpoint(tmp_path / "checkpoint.pt", agent, torch.optim.Adam(agent.parameters(), lr=1e-3), 0, 0, [])
    state = torch.load(tmp_path / "checkpoint.pt", weights_only=True)
    got = _numpy_rng_from_saved(state["numpy_rng"])
    assert got[0] == expect[0] and np.array_equal(got[1], expect[1]) and got[2:] == expect[2:]


@pytest.mark.parametrize("name", ["writing-bc", "writing-bc-newton", "writing-ppo-newton"])
def test_shipped_policies_load_with_weights_only(name: str) -> None:
    """The shipped policies/writing-* checkpoints (legacy NumPy RNG tuple) still load through the weights_only loader."""
    from softact.rigid.writing.ppo import _load_checkpoint

    path = Path(__file__).resolve().parents[3] / "policies" / name / "checkpoint.pt"
    state = _load_checkpoint(path, "cpu")
    cfg = WritingRunConfig()
    agent = load_writing_agent(path.parent, cfg)
    assert "numpy_rng" in state and all(np.isfinite(p.detach().numpy()).all() for p in agent.parameters())


def test_cli_eval_unknown_shape_is_a_usage_error(capsys: pytest.CaptureFixture[str]) -> None:
    """writing eval --shape bogus exits with code 2 and lists the shapes before any environment is built."""
    with pytest.raises(SystemExit) as exc:
        main(["writing", "eval", "--shape", "bogus"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "--shape" in err and "'bogus'" in err and "figure_eight" in err


def test_cli_eval_defaults_to_the_run_dirs_config(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Without --config, eval takes env and ppo from RUN_DIR/config.json (non-default wrist, hidden=32), says so, and --set still applies on top."""
    import dataclasses

    import torch

    from softact.config import config_to_dict
    from softact.rigid.writing.env import ACT_DIM, OBS_DIM
    from softact.rigid.writing.ppo import Agent, _save_checkpoint
    from softact.rigid.writing.wrist import WristConfig

    base = _tiny(16)
    cfg = dataclasses.replace(base, env=dataclasses.replace(base.env, wrist=WristConfig(force_target=0.7)))
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text(json.dumps({**config_to_dict(cfg), "note": "ignored"}), encoding="utf-8")
    torch.manual_seed(0)
    agent = Agent(OBS_DIM, ACT_DIM, hidden=32)
    _save_checkpoint(run / "checkpoint.pt", agent, torch.optim.Adam(agent.parameters(), lr=1e-3), 1, 16, [])
    out = tmp_path / "eval"
    assert main(["writing", "eval", "--run-dir", str(run), "--trials", "1", "--shape", "line", "--json", "--out", str(out),
                 "--set", "env.episode_steps=3"]) == 0
    assert f"config: {run / 'config.json'}" in capsys.readouterr().err
    doc = json.loads((out / "config.json").read_text())
    assert doc["config_file"] == str(run / "config.json")
    assert doc["config"]["env"]["wrist"]["force_target"] == 0.7 and doc["config"]["ppo"]["hidden"] == 32
    assert doc["config"]["env"]["episode_steps"] == 3
    assert json.loads((out / "metrics.json").read_text())["trials"]["steps_alive"][0] <= 3
