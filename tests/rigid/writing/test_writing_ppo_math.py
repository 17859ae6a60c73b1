"""PPO numerics: NaN-safe truncation bootstrap, GAE and the clipped losses against hand computations."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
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


class _FirstFeatureValue:
    """Stand-in value network: V(obs) = obs[:, 0]."""

    def value(self, obs: torch.Tensor) -> torch.Tensor:
        return obs[:, 0]


def test_gae_with_a_truncation_and_a_termination_matches_a_hand_computation() -> None:
    """A 4-step rollout (env 0 truncated at step 1, terminated with NaN final_obs at step 3; env 1 never done) gives the hand-computed advantages and returns."""
    from softact.rigid.writing.ppo import _bootstrap_values, gae

    g, lam = 0.9, 0.5
    r = np.array([[1.0, 1.0], [-1.0, 1.0], [2.0, 1.0], [0.5, 1.0]])
    v = torch.tensor([[0.5, 0.0], [1.0, 0.0], [-0.5, 0.0], [2.0, 0.0]])
    term = [np.array([False, False]), np.array([False, False]), np.array([False, False]), np.array([True, False])]
    trunc = [np.array([False, False]), np.array([True, False]), np.array([False, False]), np.array([False, False])]
    finals = [np.zeros((2, 3), np.float32) for _ in range(4)]
    finals[1][0, 0] = 3.0  # V(final_obs) of the truncated episode
    finals[3][0] = np.nan  # the terminated scene diverged
    rew = np.stack([r[t] + g * _bootstrap_values(_FirstFeatureValue(), finals[t], term[t], trunc[t], torch.device("cpu")) for t in range(4)])
    dones = torch.tensor([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [0.0, 0.0]])  # step 2 starts a new episode in env 0
    adv, ret = gae(torch.as_tensor(rew, dtype=torch.float32), v, dones, torch.tensor([7.0, 1.0]), torch.tensor([1.0, 0.0]), g, lam)
    # env 0 by hand: A3 = 0.5 - 2 (terminated); A2 = 2 + 0.9*2 + 0.5 + 0.45*A3; A1 = -1 + 0.9*3 - 1 (truncated); A0 = 1 + 0.9*1 - 0.5 + 0.45*A1.
    a0 = [1.715, 0.7, 3.625, -1.5]
    # env 1 (V = 0, next value 1): A3 = 1 + 0.9; A_t = 1 + 0.45*A_{t+1}.
    a1 = [1.8256375, 1.83475, 1.855, 1.9]
    np.testing.assert_allclose(adv.numpy(), np.array([a0, a1]).T, rtol=1e-6)
    np.testing.assert_allclose(ret.numpy(), np.array([[2.215, 1.7, 3.125, 0.5], a1]).T, rtol=1e-6)


def test_clipped_surrogate_and_value_clip_match_a_hand_computation() -> None:
    """On a 4-sample batch the clipped policy loss is -0.2 and the value loss 0.3875 clipped / 0.33875 unclipped."""
    from softact.rigid.writing.ppo import clipped_losses

    ratio = torch.tensor([1.5, 0.7, 1.1, 0.9])
    adv = torch.tensor([1.0, -1.0, 2.0, -2.0])
    old_v = torch.tensor([0.0, 1.0, 2.0, 3.0])
    new_v = torch.tensor([0.5, 1.1, 1.0, 3.0])
    ret = torch.tensor([1.0, 0.0, 2.0, 3.5])
    # -A·ρ vs -A·clip(ρ, 0.8, 1.2): max(-1.5, -1.2), max(0.7, 0.8), -2.2, 1.8 → mean -0.2.
    # V_clip = [0.2, 1.1, 1.8, 3.0]; max of squared errors [0.64, 1.21, 1.0, 0.25] → 0.5·mean = 0.3875.
    pg, vl = clipped_losses(ratio, adv, new_v, old_v, ret, clip_coef=0.2, clip_vloss=True, norm_adv=False)
    assert pg.item() == pytest.approx(-0.2, rel=1e-6) and vl.item() == pytest.approx(0.3875, rel=1e-6)
    _, vl_plain = clipped_losses(ratio, adv, new_v, old_v, ret, clip_coef=0.2, clip_vloss=False, norm_adv=False)
    assert vl_plain.item() == pytest.approx(0.5 * (0.25 + 1.21 + 1.0 + 0.25) / 4, rel=1e-6)
    # Standardised advantages (unbiased std): Â = A / std(A) with mean 0, std sqrt(10/3).
    pg_n, _ = clipped_losses(ratio, adv, new_v, old_v, ret, clip_coef=0.2, clip_vloss=True, norm_adv=True)
    assert pg_n.item() == pytest.approx(-0.2 / np.sqrt(10 / 3), rel=1e-5)
