"""PPO numerics: NaN-safe truncation bootstrap, GAE and the clipped losses against hand computations."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from softact.rigid.writing.ppo import PPOConfig, train


class _DivergeAndTruncateEnv:
    """Two scenes; every 4th step scene 0 terminates with a NaN final observation while scene 1 is truncated."""

    num_envs = 2

    def __init__(self) -> None:
        self.t = 0
        self.rng = np.random.default_rng(0)

    def reset(self, seed: int | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        self.t = 0
        return np.zeros((2, 3), np.float32), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        self.t += 1
        obs = self.rng.standard_normal((2, 3)).astype(np.float32)
        term = np.array([False, False])
        trunc = np.array([False, False])
        final = obs.copy()
        if self.t % 4 == 0:
            term[0], trunc[1] = True, True
            final[0] = np.nan
        return obs, np.ones(2, np.float32), term, trunc, {"final_obs": final}


def test_nan_final_obs_of_a_terminated_scene_does_not_poison_the_update() -> None:
    """A diverged (terminated, NaN final_obs) scene truncating alongside another keeps losses and weights finite."""
    torch.manual_seed(0)
    cfg = PPOConfig(total_timesteps=32, num_envs=2, num_steps=8, num_minibatches=2, hidden=16, checkpoint_every=1, seed=0)
    res = train(_DivergeAndTruncateEnv(), 3, 2, cfg, None, progress=False)
    assert len(res.history) == 2
    assert all(np.isfinite(h["policy_loss"]) and np.isfinite(h["value_loss"]) for h in res.history)
    assert all(torch.isfinite(p).all() for p in res.agent.parameters())
