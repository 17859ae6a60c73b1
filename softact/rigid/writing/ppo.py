"""Proximal Policy Optimisation, readable top to bottom (after CleanRL's single-file PPO).

The policy and the value are MLPs of two hidden layers of 256 ReLU units with separate output
heads; by default each head has its own trunk, ``shared_trunk=True`` gives one trunk with two
output branches (the paper's wording). Continuous actions use a diagonal Gaussian with a learned,
state-independent log standard deviation; discrete actions a categorical head.

Any batched environment with ``num_envs``, ``reset(seed) -> (obs, info)`` and
``step(actions) -> (obs, reward, terminated, truncated, info)`` with same-step autoreset and
``info["final_obs"]`` works: :class:`softact.rigid.writing.env.WritingVecEnv`, or a gymnasium
task through :class:`GymVecAdapter`. Truncated episodes bootstrap from the value of the final
observation. Checkpoints (``checkpoint.pt``) hold the networks, optimiser, RNG states, step
counters and the learning curve (plain types and tensors, read with ``torch.load(weights_only=True)``),
and are written atomically every ``checkpoint_every`` updates; ``train(..., resume=True)`` continues
from one, which must exist (the environments restart from fresh episodes).
"""

from __future__ import annotations

import logging
import math
import os
import pickle
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import torch
from torch import nn
from torch.distributions import Categorical, Normal

from softact.config import config_to_dict, require
from softact.errors import ConfigError
from softact.fileio import atomic_path, write_json_atomic

log = logging.getLogger(__name__)


@dataclass(kw_only=True, frozen=True)
class PPOConfig:
    """PPO hyper-parameters (defaults: the paper's batch of 4200 transitions over 12 envs, 2 epochs)."""

    total_timesteps: int = 8_000_000
    """Environment transitions to collect in total (8 M for the paper's full run)."""
    num_envs: int = 12
    """Parallel environments."""
    num_steps: int = 350
    """Steps per environment per update (12 × 350 = 4200 transitions per update)."""
    update_epochs: int = 2
    """Passes over each batch."""
    num_minibatches: int = 4
    """Minibatches per epoch."""
    learning_rate: float = 3e-4
    """Adam learning rate."""
    anneal_lr: bool = True
    """Linearly decay the learning rate to zero over the run."""
    gamma: float = 0.99
    """Discount factor."""
    gae_lambda: float = 0.95
    """GAE λ."""
    clip_coef: float = 0.2
    """Policy ratio clipping."""
    clip_vloss: bool = True
    """Clip the value loss around the old values (by ``clip_coef`` in reward units: with unnormalised
    returns of tens or hundreds the value then moves at most ~``clip_coef`` per update; kept True
    by default because the presets and shipped runs rely on it, see docs/writing.md)."""
    ent_coef: float = 0.0
    """Entropy bonus coefficient."""
    vf_coef: float = 0.5
    """Value loss coefficient."""
    max_grad_norm: float = 0.5
    """Gradient norm clip."""
    norm_adv: bool = True
    """Normalise advantages per minibatch."""
    target_kl: float | None = None
    """Stop an update's epochs early above this approximate KL, or None."""
    value_warmup_updates: int = 0
    """Updates at the start of the run (updates 1..N, counted over resumes) that fit only the value:
    the policy and entropy losses are not applied and, with separate trunks, the actor's parameters
    get no gradient, so Adam leaves them unchanged. For fine-tunes from a behaviour clone
    (``softact writing bc``), whose value head is untrained."""
    value_warmup_learning_rate: float = 1e-3
    """Adam learning rate during the value warm-up (only the value's parameters move then)."""
    value_warmup_epochs: int = 20
    """Passes over each batch during the value warm-up."""
    hidden: int = 256
    """Units per hidden layer (two layers, ReLU)."""
    shared_trunk: bool = False
    """One trunk with separate policy/value heads (True, the paper's wording) or separate trunks
    (False, the default: on CartPole-v1 a shared trunk reached a return of ~28 after 25.6 k steps
    against ~120 for separate trunks, with the value loss dominating the shared features)."""
    init_log_std: float = -0.5
    """Initial log standard deviation of continuous actions."""
    seed: int = 0
    """Seed of torch, NumPy and the environments."""
    device: str = "cpu"
    """Torch device of the networks."""
    checkpoint_every: int = 5
    """Updates between checkpoints."""

    def __post_init__(self) -> None:
        for n in ("total_timesteps", "num_envs", "num_steps", "update_epochs", "num_minibatches", "hidden", "checkpoint_every"):
            require(getattr(self, n) >= 1, n, f"must be >= 1, got {getattr(self, n)}")
        require(self.value_warmup_updates >= 0, "value_warmup_updates", f"must be >= 0, got {self.value_warmup_updates}")
        require(self.value_warmup_epochs >= 1 and self.value_warmup_learning_rate > 0, "value_warmup_epochs",
                f"value_warmup_epochs must be >= 1 and value_warmup_learning_rate > 0, got {self.value_warmup_epochs}, {self.value_warmup_learning_rate}")
        require((self.num_envs * self.num_steps) % self.num_minibatches == 0, "num_minibatches",
                f"must divide the batch num_envs*num_steps = {self.num_envs * self.num_steps}")
        require(0 < self.gamma <= 1 and 0 <= self.gae_lambda <= 1, "gamma", "gamma in (0, 1], gae_lambda in [0, 1]")
        require(self.learning_rate > 0 and self.clip_coef > 0, "learning_rate", "learning_rate and clip_coef must be > 0")
        require(math.isfinite(self.ent_coef) and self.ent_coef >= 0, "ent_coef", f"must be finite and >= 0, got {self.ent_coef}")
        require(math.isfinite(self.vf_coef) and self.vf_coef > 0, "vf_coef", f"must be finite and > 0, got {self.vf_coef}")
        require(math.isfinite(self.max_grad_norm) and self.max_grad_norm > 0, "max_grad_norm", f"must be finite and > 0, got {self.max_grad_norm}")
        require(self.target_kl is None or (math.isfinite(self.target_kl) and self.target_kl > 0), "target_kl", f"must be > 0 or None, got {self.target_kl}")
        require(math.isfinite(self.init_log_std), "init_log_std", f"must be finite, got {self.init_log_std}")
        try:
            torch.device(self.device)
        except (RuntimeError, TypeError, ValueError) as exc:
            raise ConfigError(f"device: not a torch device string such as 'cpu' or 'cuda:0', got {self.device!r} ({exc})") from None

    @property
    def batch_size(self) -> int:
        """Transitions per update."""
        return self.num_envs * self.num_steps

    @property
    def num_updates(self) -> int:
        """Updates in the run (at least one)."""
        return max(1, self.total_timesteps // self.batch_size)


class VecEnv(Protocol):
    """What :func:`train` needs from a batched environment."""

    num_envs: int

    def reset(self, seed: int | None = None) -> tuple[np.ndarray, dict[str, Any]]: ...

    def step(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]: ...


def _layer(i: int, o: int, std: float = math.sqrt(2)) -> nn.Linear:
    lin = nn.Linear(i, o)
    nn.init.orthogonal_(lin.weight, std)
    nn.init.zeros_(lin.bias)
    return lin


class Agent(nn.Module):
    """Policy and value networks.

    Args:
        obs_dim: Observation size. act_dim: Action size (continuous) or number of actions (discrete).
        discrete: Categorical actions if True. hidden: Units per layer. shared_trunk: See PPOConfig.
        init_log_std: Initial log std (continuous).
    """

    def __init__(self, obs_dim: int, act_dim: int, *, discrete: bool = False, hidden: int = 256, shared_trunk: bool = False, init_log_std: float = -0.5) -> None:
        super().__init__()
        self.discrete = discrete

        def trunk() -> nn.Sequential:
            return nn.Sequential(_layer(obs_dim, hidden), nn.ReLU(), _layer(hidden, hidden), nn.ReLU())

        self.pi_trunk = trunk()
        self.v_trunk = self.pi_trunk if shared_trunk else trunk()
        self.pi_head = _layer(hidden, act_dim, 0.01)
        self.v_head = _layer(hidden, 1, 1.0)
        self.log_std = nn.Parameter(torch.full((act_dim,), float(init_log_std))) if not discrete else None

    def value(self, obs: torch.Tensor) -> torch.Tensor:
        """State value ``(B,)``."""
        return self.v_head(self.v_trunk(obs)).squeeze(-1)

    def dist(self, obs: torch.Tensor) -> Normal | Categorical:
        """Action distribution at ``obs (B, obs_dim)``."""
        out = self.pi_head(self.pi_trunk(obs))
        if self.discrete:
            return Categorical(logits=out)
        assert self.log_std is not None
        return Normal(out, self.log_std.exp().expand_as(out))

    def act(self, obs: torch.Tensor, action: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """Sample (or score) an action: ``(action, log_prob (B,), entropy (B,), value (B,))``."""
        d = self.dist(obs)
        if action is None:
            action = d.sample()
        if self.discrete:
            return action, d.log_prob(action), d.entropy(), self.value(obs)
        return action, d.log_prob(action).sum(-1), d.entropy().sum(-1), self.value(obs)

    def deterministic(self, obs: torch.Tensor) -> torch.Tensor:
        """Mean (continuous) or most likely (discrete) action."""
        out = self.pi_head(self.pi_trunk(obs))
        return out.argmax(-1) if self.discrete else out


class GymVecAdapter:
    """A gymnasium ``SyncVectorEnv`` with same-step autoreset, exposing the :class:`VecEnv` protocol.

    Args:
        env_id: Registered gymnasium id (e.g. ``"CartPole-v1"``). num_envs: Copies.
    """

    def __init__(self, env_id: str, num_envs: int) -> None:
        import gymnasium as gym

        self.env = gym.vector.SyncVectorEnv([lambda: gym.make(env_id) for _ in range(num_envs)], autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)
        self.num_envs = num_envs
        space = self.env.single_action_space
        self.discrete = isinstance(space, gym.spaces.Discrete)
        self.action_dim = int(space.n) if self.discrete else int(np.prod(space.shape))
        self.observation_dim = int(np.prod(self.env.single_observation_space.shape))
        self._low = None if self.discrete else space.low
        self._high = None if self.discrete else space.high

    def reset(self, seed: int | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset all copies."""
        obs, info = self.env.reset(seed=seed)
        return obs.astype(np.float32), info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step all copies; continuous actions are clipped to the action space."""
        a = action if self.discrete else np.clip(action, self._low, self._high)
        obs, r, te, tr, info = self.env.step(a)
        final = obs.copy()
        if "final_obs" in info:
            for i in np.flatnonzero(info.get("_final_obs", np.zeros(self.num_envs, bool))):
                final[i] = info["final_obs"][i]
        return obs.astype(np.float32), r.astype(np.float32), te, tr, {"final_obs": final.astype(np.float32)}

    def close(self) -> None:
        """Close the copies."""
        self.env.close()


@dataclass
class TrainResult:
    """Outcome of :func:`train`: the agent, global step, and the learning curve rows."""

    agent: Agent
    global_step: int
    history: list[dict[str, float]]


def gae(rewards: torch.Tensor, values: torch.Tensor, dones: torch.Tensor, next_value: torch.Tensor, next_done: torch.Tensor,
        gamma: float, lam: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Generalised advantage estimation over a rollout of ``S`` steps in ``E`` environments.

    ``dones[t]`` is 1 where the observation of step ``t`` starts a new episode (the previous step
    ended one, terminated or truncated); truncated steps carry their bootstrap ``γ·V(final_obs)``
    in ``rewards`` already (:func:`_bootstrap_values`), so a step that ends an episode never looks
    at the next value.

    Args:
        rewards, values, dones: ``(S, E)`` rewards, value estimates and episode-start flags.
        next_value, next_done: ``(E,)`` value and episode-start flag of the observation after the
            last step.
        gamma: Discount. lam: GAE λ.

    Returns:
        ``(advantages (S, E), returns (S, E))``, returns = advantages + values (reward units).
    """
    S = rewards.shape[0]
    adv = torch.zeros_like(rewards)
    last = torch.zeros_like(rewards[0])
    for t in reversed(range(S)):
        nonterminal = 1.0 - (next_done if t == S - 1 else dones[t + 1])
        nv = next_value if t == S - 1 else values[t + 1]
        delta = rewards[t] + gamma * nv * nonterminal - values[t]
        last = delta + gamma * lam * nonterminal * last
        adv[t] = last
    return adv, adv + values


def clipped_losses(ratio: torch.Tensor, adv: torch.Tensor, new_v: torch.Tensor, old_v: torch.Tensor, ret: torch.Tensor, *,
                   clip_coef: float, clip_vloss: bool, norm_adv: bool) -> tuple[torch.Tensor, torch.Tensor]:
    """PPO's clipped surrogate and value losses of a minibatch.

    ``pg = mean(max(−Â·ρ, −Â·clip(ρ, 1 ± ε)))`` with ``Â`` the advantages (standardised with the
    unbiased std plus 1e-8 when ``norm_adv``); ``v = ½·mean((V − R)²)``, or with ``clip_vloss``
    ``½·mean(max((V − R)², (V_old + clip(V − V_old, ±ε) − R)²))``. The value clip uses the same
    ``ε = clip_coef`` in reward units, so with returns of tens or hundreds it limits how far the
    value can move per update (see docs/writing.md).

    Args:
        ratio: ``(B,)`` probability ratios ``ρ`` new/old. adv: ``(B,)`` advantages.
        new_v, old_v: ``(B,)`` current and rollout-time values. ret: ``(B,)`` returns.
        clip_coef: ``ε``. clip_vloss: Clip the value loss. norm_adv: Standardise ``adv``.

    Returns:
        ``(policy loss, value loss)`` scalars.
    """
    if norm_adv:
        adv = (adv - adv.mean()) / (adv.std() + 1e-8)
    pg_loss = torch.max(-adv * ratio, -adv * ratio.clamp(1 - clip_coef, 1 + clip_coef)).mean()
    if clip_vloss:
        v_clipped = old_v + (new_v - old_v).clamp(-clip_coef, clip_coef)
        v_loss = 0.5 * torch.max((new_v - ret) ** 2, (v_clipped - ret) ** 2).mean()
    else:
        v_loss = 0.5 * ((new_v - ret) ** 2).mean()
    return pg_loss, v_loss


def _bootstrap_values(agent: Agent, final_obs: np.ndarray, term: np.ndarray, trunc: np.ndarray, dev: torch.device) -> np.ndarray:
    """Value of the final observation where an episode was truncated (and not terminated), else 0.

    Only truncated rows are read: a terminated scene's final observation may be non-finite (a
    diverged simulation), and ``v·0`` would still be NaN, so the other rows are zeroed before the
    value call and masked with ``np.where`` after it.

    Args:
        agent: The value network. final_obs: ``(E, obs_dim)`` final observations (``info["final_obs"]``).
        term, trunc: ``(E,)`` bool flags of the step. dev: Torch device of ``agent``.

    Returns:
        ``(E,)`` values (0 where no bootstrap applies), in reward units; float32 as the network
        gives them (the caller's ``γ·v`` then rounds as before this helper existed).
    """
    boot = np.asarray(trunc, bool) & ~np.asarray(term, bool)
    if not boot.any():
        return np.zeros(boot.shape)
    fo = np.where(boot[:, None], np.asarray(final_obs, np.float32), np.float32(0.0))
    with torch.no_grad():
        v_final = agent.value(torch.as_tensor(fo, device=dev)).cpu().numpy()
    return np.where(boot, v_final, np.float32(0.0))


def _save_checkpoint(path: Path, agent: Agent, opt: torch.optim.Optimizer, update: int, global_step: int, history: list[dict[str, float]]) -> None:
    state = {
        "agent": agent.state_dict(), "optimizer": opt.state_dict(), "update": update, "global_step": global_step, "history": history,
        "torch_rng": torch.get_rng_state(), "numpy_rng": _numpy_rng_to_plain(np.random.get_state()),
    }
    with atomic_path(path) as tmp:
        torch.save(state, tmp)


def _numpy_rng_to_plain(state: Any) -> dict[str, Any]:
    """NumPy's legacy global RNG state as plain types (``torch.load(weights_only=True)`` reads them without allow-listing)."""
    name, key, pos, has_gauss, cached = state
    return {"bit_generator": str(name), "key": [int(k) for k in key], "pos": int(pos), "has_gauss": int(has_gauss), "cached_gaussian": float(cached)}


def _numpy_rng_from_saved(saved: Any) -> tuple[Any, ...]:
    """The ``np.random.set_state`` tuple of a checkpoint's ``numpy_rng``: the plain dict written now, or the legacy tuple."""
    if isinstance(saved, dict):
        return (saved["bit_generator"], np.asarray(saved["key"], dtype=np.uint32), int(saved["pos"]), int(saved["has_gauss"]), float(saved["cached_gaussian"]))
    return tuple(saved)


def _legacy_numpy_globals() -> list[Any]:
    """Globals a checkpoint written before the plain RNG format needs: a ``uint32`` NumPy array (the MT19937 key).

    These rebuild a numeric ndarray only (no object dtype, no arbitrary callables), so the
    shipped ``policies/writing-*`` checkpoints load with ``weights_only=True``.
    """
    try:
        from numpy._core.multiarray import _reconstruct
    except ImportError:  # NumPy 1.x
        from numpy.core.multiarray import _reconstruct  # type: ignore[no-redef]

    return [_reconstruct, np.ndarray, np.dtype, type(np.dtype(np.uint32))]


def _load_checkpoint(path: Path, dev: torch.device | str) -> Any:
    """``torch.load`` of a checkpoint with ``weights_only=True`` (tensors, plain containers, legacy uint32 RNG keys)."""
    with torch.serialization.safe_globals(_legacy_numpy_globals()):
        return torch.load(path, map_location=dev, weights_only=True)


def _write_run_config(path: Path, doc: dict[str, Any], *, merge: bool) -> None:
    """Write ``config.json``; with ``merge`` keep the existing file's other top-level sections.

    A resumed run (``train --resume``) replaces the sections it owns (``ppo`` and those of
    ``extra_config``, e.g. ``env``) and keeps the rest, so a ``softact writing bc`` run dir keeps
    its ``bc`` and ``scripted`` sections. An existing file that is not a JSON object is replaced
    (logged).
    """
    if merge and path.exists():
        import json

        try:
            old = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            log.warning("%s: not readable as JSON (%s); replacing it with this run's config", path, exc)
            old = None
        if isinstance(old, dict):
            doc = {**old, **doc}
        elif old is not None:
            log.warning("%s: not a JSON object; replacing it with this run's config", path)
    write_json_atomic(path, doc)


def plot_curve(history: list[dict[str, float]], path: str | os.PathLike[str], title: str = "PPO") -> None:
    """Write the learning curve (mean episodic return against steps) as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = [h["global_step"] for h in history if not math.isnan(h["episode_return"])]
    rets = [h["episode_return"] for h in history if not math.isnan(h["episode_return"])]
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(steps, rets, marker="o", ms=3)
    ax.set_xlabel("environment steps")
    ax.set_ylabel("mean episodic return (episodes ended in the update)")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)


def train(
    env: VecEnv,
    obs_dim: int,
    act_dim: int,
    cfg: PPOConfig,
    run_dir: str | os.PathLike[str] | None = None,
    *,
    discrete: bool = False,
    resume: bool = False,
    progress: bool = True,
    extra_config: dict[str, Any] | None = None,
) -> TrainResult:
    """Train a PPO agent.

    Args:
        env: Batched environment with ``cfg.num_envs`` copies.
        obs_dim, act_dim: Sizes (``act_dim`` = number of actions when ``discrete``).
        cfg: Hyper-parameters.
        run_dir: Where ``config.json``, ``checkpoint.pt``, ``history.json`` and ``curve.png`` go
            (None: nothing is written).
        discrete: Categorical policy.
        resume: Continue from ``run_dir/checkpoint.pt``, which must exist; it is loaded and
            validated before anything is written, and ``config.json`` is then merged (this run's
            ``ppo`` and ``extra_config`` sections replace those of the file, other sections such
            as a behaviour clone's ``bc`` and ``scripted`` are kept).
        progress: Show a tqdm bar.
        extra_config: Recorded in ``config.json`` next to the PPO settings (e.g. the env config).

    Raises:
        InputError: ``resume`` without ``run_dir/checkpoint.pt`` (run dir and file named), or a
            checkpoint that cannot be resumed (see :func:`_resume_from`).
    """
    from tqdm import tqdm

    require(getattr(env, "num_envs", cfg.num_envs) == cfg.num_envs, "num_envs", f"config says {cfg.num_envs}, env has {getattr(env, 'num_envs', None)}")
    torch.manual_seed(cfg.seed)
    np.random.seed(cfg.seed)
    dev = torch.device(cfg.device)
    agent = Agent(obs_dim, act_dim, discrete=discrete, hidden=cfg.hidden, shared_trunk=cfg.shared_trunk, init_log_std=cfg.init_log_std).to(dev)
    opt = torch.optim.Adam(agent.parameters(), lr=cfg.learning_rate, eps=1e-5)
    out = Path(run_dir) if run_dir is not None else None
    start_update, global_step = 1, 0
    history: list[dict[str, float]] = []
    if out is not None:
        ck = out / "checkpoint.pt"
        if resume:
            # Load and validate the checkpoint before anything is written to the run dir.
            if not ck.is_file():
                from softact.errors import InputError

                raise InputError(f"{out}: cannot resume: the run dir holds no checkpoint.pt ({ck} is missing); "
                                 "train without --resume to start from scratch")
            start_update, global_step, history = _resume_from(ck, agent, opt, dev, obs_dim, act_dim, cfg)
        out.mkdir(parents=True, exist_ok=True)
        _write_run_config(out / "config.json", {"ppo": config_to_dict(cfg), **(extra_config or {})}, merge=resume)

    E, S = cfg.num_envs, cfg.num_steps
    obs_buf = torch.zeros((S, E, obs_dim), device=dev)
    act_buf = torch.zeros((S, E) if discrete else (S, E, act_dim), device=dev, dtype=torch.long if discrete else torch.float32)
    logp_buf = torch.zeros((S, E), device=dev)
    rew_buf = torch.zeros((S, E), device=dev)
    done_buf = torch.zeros((S, E), device=dev)
    val_buf = torch.zeros((S, E), device=dev)

    next_obs_np, _ = env.reset(seed=cfg.seed + start_update)
    next_obs = torch.as_tensor(next_obs_np, device=dev)
    next_done = torch.zeros(E, device=dev)
    ep_ret = np.zeros(E)
    ep_len = np.zeros(E, dtype=np.int64)
    bar = tqdm(range(start_update, cfg.num_updates + 1), disable=not progress, desc="ppo", unit="update")
    for update in bar:
        t0 = time.perf_counter()
        warmup = update <= cfg.value_warmup_updates
        if warmup:
            opt.param_groups[0]["lr"] = cfg.value_warmup_learning_rate
        elif cfg.anneal_lr:
            opt.param_groups[0]["lr"] = cfg.learning_rate * (1.0 - (update - 1.0) / cfg.num_updates)
        else:
            opt.param_groups[0]["lr"] = cfg.learning_rate
        finished: list[float] = []
        finished_len: list[int] = []

        # 1. Roll out S steps in every environment.
        for step in range(S):
            global_step += E
            obs_buf[step] = next_obs
            done_buf[step] = next_done
            with torch.no_grad():
                action, logp, _, value = agent.act(next_obs)
            val_buf[step] = value
            act_buf[step] = action
            logp_buf[step] = logp
            obs_np, reward, term, trunc, info = env.step(action.cpu().numpy())
            reward = np.asarray(reward, np.float64)
            ep_ret += reward
            ep_len += 1
            reward = reward + cfg.gamma * _bootstrap_values(agent, info["final_obs"], term, trunc, dev)
            done = np.logical_or(term, trunc)
            for i in np.flatnonzero(done):
                finished.append(float(ep_ret[i]))
                finished_len.append(int(ep_len[i]))
                ep_ret[i], ep_len[i] = 0.0, 0
            rew_buf[step] = torch.as_tensor(reward, device=dev, dtype=torch.float32)
            next_obs = torch.as_tensor(obs_np, device=dev)
            next_done = torch.as_tensor(done, device=dev, dtype=torch.float32)

        # 2. Generalised advantage estimation.
        with torch.no_grad():
            adv, ret = gae(rew_buf, val_buf, done_buf, agent.value(next_obs), next_done, cfg.gamma, cfg.gae_lambda)

        # 3. Optimise the clipped surrogate for a few epochs of minibatches.
        b_obs = obs_buf.reshape(-1, obs_dim)
        b_act = act_buf.reshape(-1) if discrete else act_buf.reshape(-1, act_dim)
        b_logp, b_adv, b_ret, b_val = logp_buf.reshape(-1), adv.reshape(-1), ret.reshape(-1), val_buf.reshape(-1)
        mb = cfg.batch_size // cfg.num_minibatches
        clipfracs: list[float] = []
        approx_kl = torch.zeros(())
        pg_loss = v_loss = entropy = torch.zeros(())
        for _epoch in range(cfg.value_warmup_epochs if warmup else cfg.update_epochs):
            perm = torch.randperm(cfg.batch_size, device=dev)
            for start in range(0, cfg.batch_size, mb):
                idx = perm[start:start + mb]
                if warmup:
                    # Critic warm-up: the value alone (the actor's graph is not built, so its
                    # gradients stay None and Adam skips it).
                    new_v = agent.value(b_obs[idx])
                    v_loss = 0.5 * ((new_v - b_ret[idx]) ** 2).mean()
                    opt.zero_grad(set_to_none=True)
                    (cfg.vf_coef * v_loss).backward()
                    nn.utils.clip_grad_norm_(agent.parameters(), cfg.max_grad_norm)
                    opt.step()
                    continue
                _, new_logp, ent, new_v = agent.act(b_obs[idx], b_act[idx])
                log_ratio = new_logp - b_logp[idx]
                ratio = log_ratio.exp()
                with torch.no_grad():
                    approx_kl = ((ratio - 1) - log_ratio).mean()
                    clipfracs.append(((ratio - 1.0).abs() > cfg.clip_coef).float().mean().item())
                pg_loss, v_loss = clipped_losses(ratio, b_adv[idx], new_v, b_val[idx], b_ret[idx],
                                                 clip_coef=cfg.clip_coef, clip_vloss=cfg.clip_vloss, norm_adv=cfg.norm_adv)
                entropy = ent.mean()
                loss = pg_loss - cfg.ent_coef * entropy + cfg.vf_coef * v_loss
                opt.zero_grad(set_to_none=True)
                loss.backward()
                nn.utils.clip_grad_norm_(agent.parameters(), cfg.max_grad_norm)
                opt.step()
            if cfg.target_kl is not None and approx_kl.item() > cfg.target_kl:
                break

        row = {
            "update": float(update), "global_step": float(global_step),
            "episode_return": float(np.mean(finished)) if finished else float("nan"),
            "episode_length": float(np.mean(finished_len)) if finished_len else float("nan"),
            "episodes": float(len(finished)), "policy_loss": float(pg_loss.item()), "value_loss": float(v_loss.item()),
            "entropy": float(entropy.item()), "approx_kl": float(approx_kl.item()), "clipfrac": float(np.mean(clipfracs)) if clipfracs else 0.0,
            "seconds": time.perf_counter() - t0, "value_warmup": float(warmup),
        }
        history.append(row)
        bar.set_postfix(ret=f"{row['episode_return']:.2f}", steps=global_step)
        log.info("update %d: steps %d, return %.3f, %.1f s", update, global_step, row["episode_return"], row["seconds"])
        if out is not None and (update % cfg.checkpoint_every == 0 or update == cfg.num_updates):
            _save_checkpoint(out / "checkpoint.pt", agent, opt, update, global_step, history)
            write_json_atomic(out / "history.json", history)
            plot_curve(history, out / "curve.png")
    return TrainResult(agent=agent, global_step=global_step, history=history)


def _load_agent_state(agent: Agent, sd: Any, path: Path, obs_dim: int, act_dim: int, cfg: PPOConfig) -> None:
    """Load network weights ``sd`` into ``agent``, raising InputError naming ``path`` on any mismatch.

    A shared-trunk agent's state lists its trunk under both ``pi_trunk`` and ``v_trunk``; loading a
    separate-trunk checkpoint into it would pass PyTorch's key check and silently keep only the
    value trunk, so differing trunks are reported as a mismatch.
    """
    from softact.errors import InputError

    what = f"networks do not match obs_dim={obs_dim}, act_dim={act_dim}, hidden={cfg.hidden}, shared_trunk={cfg.shared_trunk} of this run"
    try:
        agent.load_state_dict(sd)
    except (RuntimeError, TypeError, AttributeError) as exc:
        raise InputError(f"{path}: key 'agent': {what} ({exc})") from exc
    if cfg.shared_trunk:
        differ = [k for k in sd if k.startswith("pi_trunk.") and not torch.equal(sd[k], sd.get("v_trunk." + k[len("pi_trunk."):], sd[k]))]
        if differ:
            raise InputError(f"{path}: key 'agent': {what} (the checkpoint has separate policy and value trunks)")


def _resume_from(ck: Path, agent: Agent, opt: torch.optim.Optimizer, dev: torch.device, obs_dim: int, act_dim: int,
                 cfg: PPOConfig) -> tuple[int, int, list[dict[str, float]]]:
    """Restore networks, optimiser and RNG states from ``ck``; return ``(next update, global step, history)``.

    Raises:
        InputError: Unreadable checkpoint, a missing key, networks of another shape than
            ``obs_dim``/``act_dim``/``hidden``/``shared_trunk``, or an optimiser state that does not fit
            them (the checkpoint path and the key named).
    """
    from softact.errors import InputError

    try:
        state = _load_checkpoint(ck, dev)
    except (OSError, RuntimeError, EOFError, ValueError, pickle.UnpicklingError) as exc:
        raise InputError(f"{ck}: cannot read PPO checkpoint to resume ({exc})") from exc
    if not isinstance(state, dict):
        raise InputError(f"{ck}: not a PPO checkpoint (got {type(state).__name__})")
    need = ("agent", "optimizer", "update", "global_step", "history", "torch_rng", "numpy_rng")
    missing = [k for k in need if k not in state]
    if missing:
        raise InputError(f"{ck}: PPO checkpoint lacks keys {missing}")
    _load_agent_state(agent, state["agent"], ck, obs_dim, act_dim, cfg)
    try:
        opt.load_state_dict(state["optimizer"])
    except (RuntimeError, ValueError, KeyError, TypeError) as exc:
        raise InputError(f"{ck}: key 'optimizer': Adam state does not match this run's networks ({exc})") from exc
    try:
        torch.set_rng_state(state["torch_rng"])
        np.random.set_state(_numpy_rng_from_saved(state["numpy_rng"]))
    except (RuntimeError, TypeError, ValueError, KeyError) as exc:
        raise InputError(f"{ck}: keys 'torch_rng'/'numpy_rng': not RNG states ({exc})") from exc
    log.info("resumed from %s at update %d (%d steps)", ck, state["update"], state["global_step"])
    return int(state["update"]) + 1, int(state["global_step"]), list(state["history"])


def load_agent(path: str | os.PathLike[str], obs_dim: int, act_dim: int, cfg: PPOConfig, *, discrete: bool = False) -> Agent:
    """Load the agent from a ``checkpoint.pt`` written by :func:`train`.

    Raises:
        InputError: Missing or unreadable checkpoint, or networks of another shape.
    """
    from softact.errors import InputError

    p = Path(path)
    try:
        state = _load_checkpoint(p, cfg.device)
    except (OSError, RuntimeError, EOFError, ValueError, pickle.UnpicklingError) as exc:
        raise InputError(f"{p}: cannot read PPO checkpoint ({exc})") from exc
    agent = Agent(obs_dim, act_dim, discrete=discrete, hidden=cfg.hidden, shared_trunk=cfg.shared_trunk, init_log_std=cfg.init_log_std)
    if not isinstance(state, dict) or "agent" not in state:
        raise InputError(f"{p}: key 'agent': missing from the PPO checkpoint")
    _load_agent_state(agent, state["agent"], p, obs_dim, act_dim, cfg)
    return agent.to(cfg.device)
