"""Training and evaluation of the writing policy (the library behind ``softact writing train|eval``)."""

from __future__ import annotations

import dataclasses
import logging
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from softact.config import config_to_dict, require
from softact.rigid.writing.env import ACT_DIM, OBS_DIM, WritingEnvConfig, WritingVecEnv
from softact.rigid.writing.bc import BCConfig
from softact.rigid.writing.ppo import Agent, PPOConfig, TrainResult, load_agent, train
from softact.rigid.writing.scripted import ScriptedConfig, ScriptedController, controller_for_task

Policy = Agent | ScriptedController | None
"""A finger policy: a PPO agent (its mean when deterministic), the scripted controller, or None (hold)."""

log = logging.getLogger(__name__)


@dataclass(kw_only=True, frozen=True)
class WritingRunConfig:
    """A training run: the task, the PPO settings (``env.num_envs`` must equal ``ppo.num_envs``),
    the scripted reference controller and its behaviour-cloning warm start."""

    env: WritingEnvConfig = field(default_factory=WritingEnvConfig)
    """Task definition."""
    ppo: PPOConfig = field(default_factory=PPOConfig)
    """PPO hyper-parameters."""
    scripted: ScriptedConfig = field(default_factory=ScriptedConfig)
    """The scripted controller (``control_dt``, ``hand`` and ``pad_radius`` are taken from ``env``)."""
    bc: BCConfig = field(default_factory=BCConfig)
    """Behaviour cloning of the scripted controller (``softact writing bc``)."""

    def __post_init__(self) -> None:
        require(self.env.num_envs == self.ppo.num_envs, "ppo.num_envs", f"must equal env.num_envs ({self.env.num_envs}), got {self.ppo.num_envs}")


def train_writing(cfg: WritingRunConfig, run_dir: str | os.PathLike[str], *, resume: bool = False, progress: bool = True) -> TrainResult:
    """Train the finger policy on the writing environment; outputs go to ``run_dir`` (see :func:`ppo.train`)."""
    env = WritingVecEnv(cfg.env)
    return train(env, OBS_DIM, ACT_DIM, cfg.ppo, run_dir, resume=resume, progress=progress, extra_config={"env": config_to_dict(cfg.env)})


def scripted_controller(cfg: WritingRunConfig) -> ScriptedController:
    """The scripted controller of ``cfg`` with the task's step, hand and pad radius."""
    return controller_for_task(cfg.scripted, cfg.env)


def load_policy(spec: str | None, cfg: WritingRunConfig) -> Policy:
    """A policy from a command-line spec: None (hold), ``"scripted"``, or a run dir holding ``checkpoint.pt``."""
    if spec is None:
        return None
    if spec == "scripted":
        return scripted_controller(cfg)
    return load_writing_agent(spec, cfg)


def bc_writing(cfg: WritingRunConfig, run_dir: str | os.PathLike[str]) -> Any:
    """Behaviour-clone the scripted controller into a PPO agent written to ``run_dir`` (see :func:`bc.clone_scripted`)."""
    from softact.rigid.writing.bc import clone_scripted

    return clone_scripted(cfg.env, cfg.ppo, cfg.bc, cfg.scripted, run_dir)


def load_writing_agent(run_dir: str | os.PathLike[str], cfg: WritingRunConfig) -> Agent:
    """The agent of ``run_dir/checkpoint.pt``."""
    return load_agent(Path(run_dir) / "checkpoint.pt", OBS_DIM, ACT_DIM, cfg.ppo)


@dataclass
class Rollout:
    """Per-step arrays of an evaluation batch (``E`` trials, ``T`` steps).

    Attributes:
        tip: ``(T, E, 3)`` true pen tip, m. target: ``(T, E, 2)`` m. tip_force: ``(T, E)`` true, N.
        tip_force_est: ``(T, E)`` estimated, N. axis_err_deg: ``(T, E)``. tip_err_est: ``(T, E)`` m
        (estimate vs truth). reward: ``(T, E)``. alive: ``(T, E)`` false after the pen was dropped.
    """

    tip: np.ndarray
    target: np.ndarray
    tip_force: np.ndarray
    tip_force_est: np.ndarray
    axis_err_deg: np.ndarray
    tip_err_est: np.ndarray
    reward: np.ndarray
    alive: np.ndarray

    def metrics(self, contact_force: float = 0.05) -> dict[str, Any]:
        """Summary per trial and overall: contact fraction, force, tracking error (mm), estimator errors."""
        a = self.alive
        d = np.linalg.norm(self.tip[..., :2] - self.target, axis=-1)
        in_contact = (self.tip_force > contact_force) & a

        def per_trial(x: np.ndarray, m: np.ndarray) -> list[float]:
            return [float(x[m[:, e], e].mean()) if m[:, e].any() else float("nan") for e in range(x.shape[1])]

        trials = {
            "contact_fraction": in_contact.mean(axis=0).tolist(),
            "mean_tip_force_n": per_trial(self.tip_force, a),
            "rms_tracking_error_mm": [float(np.sqrt((d[a[:, e], e] ** 2).mean()) * 1000) if a[:, e].any() else float("nan") for e in range(d.shape[1])],
            "tracking_error_in_contact_mm": per_trial(d * 1000, in_contact),
            "estimator_force_error_n": per_trial(np.abs(self.tip_force_est - self.tip_force), a),
            "estimator_tip_error_mm": per_trial(self.tip_err_est * 1000, a),
            "estimator_axis_error_deg": per_trial(self.axis_err_deg, a),
            "steps_alive": a.sum(axis=0).tolist(),
            "return": (self.reward * a).sum(axis=0).tolist(),
        }
        summary = {k: _nanmean(v) for k, v in trials.items()}
        return {"summary": summary, "trials": trials}


def _nanmean(values: list[float]) -> float:
    arr = np.asarray(values, float)
    ok = np.isfinite(arr)
    return float(arr[ok].mean()) if ok.any() else float("nan")


def rollout(
    env_cfg: WritingEnvConfig, agent: Policy, *, shape: str | None, trials: int, seed: int, deterministic: bool = True, steps: int | None = None
) -> Rollout:
    """Run ``trials`` episodes in parallel (one scene each) and record truth and estimates.

    Args:
        env_cfg: Task; ``num_envs`` is replaced by ``trials``.
        agent: PPO agent, :class:`ScriptedController`, or None for the hold policy (zero action:
            the fingers keep their grasp).
        shape: Target shape for every trial, or None to draw from ``env_cfg.shapes``.
        trials: Parallel trials. seed: Environment seed.
        deterministic: Use the policy mean.
        steps: Steps to record (default ``env_cfg.episode_steps``).
    """
    import torch

    cfg = dataclasses.replace(env_cfg, num_envs=trials)
    env = WritingVecEnv(cfg, shape=shape)
    obs, _ = env.reset(seed=seed)
    T = steps or cfg.episode_steps
    rec: dict[str, list[np.ndarray]] = {k: [] for k in ("tip", "target", "tip_force", "tip_force_est", "axis_err_deg", "tip_err_est", "reward", "alive")}
    alive = np.ones(trials, bool)
    for _ in range(T):
        if agent is None:
            act = np.zeros((trials, ACT_DIM))
        elif isinstance(agent, ScriptedController):
            act = agent.action(obs)
        else:
            with torch.no_grad():
                o = torch.as_tensor(obs, device=next(agent.parameters()).device)
                act = (agent.deterministic(o) if deterministic else agent.act(o)[0]).cpu().numpy()
        obs, reward, term, trunc, info = env.step(act)
        r = info["record"]
        rec["tip"].append(r.tip_true)
        rec["target"].append(r.target)
        rec["tip_force"].append(r.tip_force_true)
        rec["tip_force_est"].append(r.estimate.f_ext)
        cosang = np.clip((r.estimate.p_obj * r.axis_true).sum(-1), -1.0, 1.0)
        rec["axis_err_deg"].append(np.degrees(np.arccos(cosang)))
        rec["tip_err_est"].append(np.linalg.norm(r.estimate.x_ext - r.tip_true, axis=-1))
        rec["reward"].append(reward)
        rec["alive"].append(alive.copy())
        alive &= ~term
        if trunc.any():
            break
    return Rollout(**{k: np.stack(v) for k, v in rec.items()})
