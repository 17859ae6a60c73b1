"""Behaviour cloning of the scripted controller into the PPO actor (a warm start for PPO).

The PPO actor (:class:`ppo.Agent`: two hidden layers of 256 ReLU units, its own policy head) is
fitted by mean-squared error to the actions of :class:`scripted.ScriptedController` on
observations collected in :class:`env.WritingVecEnv`: round 0 rolls out the scripted controller
itself, each further round (DAgger) rolls out the current cloned policy's mean and labels the
states it visits with the scripted action. The value head is left at its initialisation.

The result is written in the training run-dir format (``config.json``, ``checkpoint.pt`` at
update 0, ``history.json``) plus ``bc.json`` (losses per round), so ``softact writing eval
--run-dir`` and ``ablation --policy`` load it, and ``softact writing train --run-dir … --resume``
fine-tunes it with PPO.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from softact.config import config_to_dict, require
from softact.fileio import write_json_atomic
from softact.rigid.writing.env import ACT_DIM, OBS_DIM, WritingEnvConfig, WritingVecEnv
from softact.rigid.writing.ppo import Agent, PPOConfig, _save_checkpoint
from softact.rigid.writing.scripted import ScriptedConfig, ScriptedController, controller_for_task

log = logging.getLogger(__name__)


@dataclass(kw_only=True, frozen=True)
class BCConfig:
    """Data collection and fitting settings of the behaviour-cloning warm start."""

    steps_per_round: int = 4200
    """Environment transitions collected per round (over ``env.num_envs`` scenes)."""
    dagger_rounds: int = 1
    """Rounds after the first that roll out the cloned policy and label with the scripted action."""
    epochs: int = 40
    """Passes over the aggregated data set per round."""
    batch_size: int = 256
    """Minibatch size."""
    learning_rate: float = 1e-3
    """Adam learning rate of the fit."""
    augment: int = 4
    """Extra copies of every collected observation with the target-error slots (``x_tg − x̂_ext``)
    replaced by ``s·e + n`` (``s ~ U(−1.5, 1.5)``, ``n ~ N(0, augment_noise²)``), labelled by the
    scripted controller. The actions integrate into the joint targets, so a small bias of the clone
    at zero error drifts the grasp; these copies pin the map down around zero error."""
    augment_noise: float = 0.05
    """Standard deviation of the added error, cm (observation units)."""
    log_std: float = -1.5
    """Log standard deviation written into the actor (the exploration PPO fine-tuning starts from)."""
    seed: int = 0
    """Seed of torch and the environments."""

    def __post_init__(self) -> None:
        for n in ("steps_per_round", "epochs", "batch_size"):
            require(getattr(self, n) >= 1, n, f"must be >= 1, got {getattr(self, n)}")
        require(self.dagger_rounds >= 0, "dagger_rounds", f"must be >= 0, got {self.dagger_rounds}")
        require(self.augment >= 0 and self.augment_noise >= 0, "augment", f"augment and augment_noise must be >= 0, got {self.augment}, {self.augment_noise}")
        require(self.learning_rate > 0, "learning_rate", f"must be > 0, got {self.learning_rate}")


@dataclass
class BCResult:
    """Outcome of :func:`clone_scripted`: the agent and the fit's loss per round."""

    agent: Agent
    rounds: list[dict[str, float]]
    transitions: int


def collect(env: WritingVecEnv, expert: ScriptedController, steps: int, policy: Agent | None = None, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Observations and expert actions of ``steps`` transitions.

    Args:
        env: Environment (its scenes are reset with ``seed``).
        expert: Labeller; it also acts when ``policy`` is None.
        steps: Transitions to collect (rounded up to whole vector steps).
        policy: Agent whose mean acts (DAgger), or None.
        seed: Environment seed.

    Returns:
        ``(obs (N, 29), actions (N, 6))`` float32.
    """
    obs, _ = env.reset(seed=seed)
    O, A = [], []
    for _ in range(-(-steps // env.num_envs)):
        label = expert.action(obs)
        O.append(obs.copy())
        A.append(label)
        if policy is None:
            act = label
        else:
            with torch.no_grad():
                act = policy.deterministic(torch.as_tensor(obs)).numpy()
        obs, *_ = env.step(act)
    return np.concatenate(O).astype(np.float32), np.clip(np.concatenate(A), -1, 1).astype(np.float32)


def augment_errors(obs: np.ndarray, expert: ScriptedController, copies: int, noise: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """``copies`` relabelled copies of ``obs (N, 29)`` with rescaled, perturbed target errors (see :attr:`BCConfig.augment`)."""
    if copies == 0:
        return np.zeros((0, obs.shape[1]), np.float32), np.zeros((0, 6), np.float32)
    o = np.repeat(obs, copies, axis=0).astype(np.float64)
    scale = rng.uniform(-1.5, 1.5, (o.shape[0], 1))
    o[:, 6:8] = scale * o[:, 6:8] + noise * rng.standard_normal((o.shape[0], 2))
    return o.astype(np.float32), np.clip(expert.action(o), -1, 1).astype(np.float32)


def fit_actor(agent: Agent, obs: np.ndarray, act: np.ndarray, cfg: BCConfig, gen: torch.Generator) -> float:
    """Fit the actor mean to ``act`` by MSE; returns the last epoch's mean loss."""
    params = list(agent.pi_trunk.parameters()) + list(agent.pi_head.parameters())
    opt = torch.optim.Adam(params, lr=cfg.learning_rate)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=cfg.epochs)
    X, Y = torch.as_tensor(obs), torch.as_tensor(act)
    n = X.shape[0]
    loss_mean = float("nan")
    for _ in range(cfg.epochs):
        perm = torch.randperm(n, generator=gen)
        tot = 0.0
        for s in range(0, n, cfg.batch_size):
            idx = perm[s:s + cfg.batch_size]
            loss = nn.functional.mse_loss(agent.deterministic(X[idx]), Y[idx])
            opt.zero_grad()
            loss.backward()
            opt.step()
            tot += float(loss.item()) * idx.numel()
        sched.step()
        loss_mean = tot / n
    return loss_mean


def clone_scripted(env_cfg: WritingEnvConfig, ppo: PPOConfig, bc: BCConfig, scripted: ScriptedConfig,
                   run_dir: str | os.PathLike[str] | None = None) -> BCResult:
    """Behaviour-clone the scripted controller into a fresh PPO agent (DAgger rounds optional).

    Args:
        env_cfg: Task the data is collected on. ppo: Network shape (``hidden``, ``shared_trunk``).
        bc: Collection and fit settings. scripted: The controller cloned.
        run_dir: Where to write ``config.json``, ``checkpoint.pt``, ``history.json`` and
            ``bc.json`` (None: nothing is written).
    """
    torch.manual_seed(bc.seed)
    gen = torch.Generator().manual_seed(bc.seed)
    rng = np.random.default_rng(bc.seed)
    expert = controller_for_task(scripted, env_cfg)
    agent = Agent(OBS_DIM, ACT_DIM, hidden=ppo.hidden, shared_trunk=ppo.shared_trunk, init_log_std=bc.log_std)
    env = WritingVecEnv(env_cfg)
    O: list[np.ndarray] = []
    A: list[np.ndarray] = []
    rounds: list[dict[str, float]] = []
    for r in range(bc.dagger_rounds + 1):
        o, a = collect(env, expert, bc.steps_per_round, policy=None if r == 0 else agent, seed=bc.seed + r)
        oa, aa = augment_errors(o, expert, bc.augment, bc.augment_noise, rng)
        O += [o, oa]
        A += [a, aa]
        loss = fit_actor(agent, np.concatenate(O), np.concatenate(A), bc, gen)
        with torch.no_grad():
            held = float(nn.functional.mse_loss(agent.deterministic(torch.as_tensor(o)), torch.as_tensor(a)).item())
        rounds.append({"round": float(r), "samples": float(sum(x.shape[0] for x in O)), "train_mse": loss, "round_data_mse": held,
                       "action_var": float(np.concatenate(A).var(axis=0).mean())})
        rounds[-1]["transitions"] = float((r + 1) * o.shape[0])
        log.info("bc round %d: %d samples, train MSE %.4f", r, rounds[-1]["samples"], loss)
    with torch.no_grad():
        assert agent.log_std is not None
        agent.log_std.fill_(bc.log_std)
    n = int(rounds[-1]["transitions"])
    if run_dir is not None:
        out = Path(run_dir)
        out.mkdir(parents=True, exist_ok=True)
        doc: dict[str, Any] = {"ppo": config_to_dict(ppo), "env": config_to_dict(env_cfg), "bc": config_to_dict(bc), "scripted": config_to_dict(scripted)}
        write_json_atomic(out / "config.json", doc)
        opt = torch.optim.Adam(agent.parameters(), lr=ppo.learning_rate, eps=1e-5)
        _save_checkpoint(out / "checkpoint.pt", agent, opt, 0, 0, [])
        write_json_atomic(out / "history.json", [])
        write_json_atomic(out / "bc.json", {"rounds": rounds, "transitions": n})
    return BCResult(agent=agent, rounds=rounds, transitions=n)
