"""The unrolled (graph-capturable) sampler reproduces diffusers' scheduler.step loop."""

from __future__ import annotations

import pytest
import torch

from softact.policy.config import DiffusionPolicyConfig
from softact.policy.model import DiffusionModel, make_inference_scheduler
from softact.policy.sampling import UnrolledSampler


@pytest.mark.parametrize(("kind", "steps", "pred"), [("ddpm", 20, "epsilon"), ("ddpm", 5, "epsilon"), ("ddim", 4, "epsilon"), ("ddim", 4, "sample")])
def test_unrolled_matches_scheduler_step(kind: str, steps: int, pred: str) -> None:
    """Same noise, same network: the unrolled loop equals conditional_sample (diffusers step) to float32 rounding."""
    torch.manual_seed(0)
    cfg = DiffusionPolicyConfig(horizon=8, n_obs_steps=2, n_action_steps=4, diffusion_step_embed_dim=16, down_dims=(16, 32),
                                n_groups=4, kernel_size=3, num_train_timesteps=20, prediction_type=pred)  # type: ignore[arg-type]
    model = DiffusionModel(cfg, obs_dim=3, action_dim=2).eval()
    model.set_sampler(kind, steps)
    obs = torch.randn(3, 2, 3)
    ref = model.conditional_sample(obs, generator=torch.Generator().manual_seed(7))
    sampler = UnrolledSampler(make_inference_scheduler(cfg, kind, steps), pred, cfg.clip_sample, cfg.clip_sample_range)
    assert sampler.timesteps == [int(t) for t in model.sampler.timesteps]
    g = torch.Generator().manual_seed(7)
    x = torch.randn((3, 8, 2), generator=g)
    with torch.no_grad():
        got = sampler.sample(model.unet, model.global_cond(obs), x, generator=g)
    torch.testing.assert_close(got, ref, rtol=1e-5, atol=1e-6)
