"""Small generated inputs shared by the policy tests."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from softact.fileio import save_npz_atomic
from softact.hands.spine import QuasiStaticSpineHand, SpineHandConfig
from softact.policy.config import DiffusionPolicyConfig, DiffusionTrainConfig, TrainConfig
from softact.policy.data import Episode
from softact.policy.synthetic import episode_arrays, synthetic_episode

TINY_POLICY = DiffusionPolicyConfig(
    horizon=8, n_obs_steps=2, n_action_steps=4, diffusion_step_embed_dim=16, down_dims=(16, 32), n_groups=4,
    kernel_size=3, num_train_timesteps=20,
)


def small_hand() -> QuasiStaticSpineHand:
    """A 2-finger, 3-capsule spine hand (A = 4)."""
    return QuasiStaticSpineHand(SpineHandConfig(num_fingers=2, num_capsules=3, capsule_length=0.02))


def episodes(n: int, seed: int = 0, frames: int = 24, with_object: bool = True) -> list[Episode]:
    """``n`` synthetic episodes of the small hand."""
    rng = np.random.default_rng(seed)
    hand = small_hand()
    return [synthetic_episode(hand, rng, num_frames=frames, with_object=with_object, name=f"ep{i}") for i in range(n)]


def write_episodes(folder: Path, eps: list[Episode]) -> list[Path]:
    """Save episodes as softact-retarget/1 files."""
    paths = []
    for i, ep in enumerate(eps):
        paths.append(save_npz_atomic(folder / f"ep{i}.npz", episode_arrays(ep)))
    return paths


def tiny_run(**train: object) -> DiffusionTrainConfig:
    """A run config with the tiny policy and CPU training."""
    base = dict(epochs=4, batch_size=16, warmup_steps=3, val_every_epochs=2, checkpoint_every_epochs=2, device="cpu")
    base.update(train)
    return DiffusionTrainConfig(policy=TINY_POLICY, train=TrainConfig(**base))  # type: ignore[arg-type]


def fast_vs_unrolled(fast: object, unet: torch.nn.Module, sampler: object, kind: str, shape: tuple[int, int, int],
                     cond_dim: int, seed: int) -> tuple[torch.Tensor, torch.Tensor]:
    """``fast.sample`` and the float64 unrolled loop on ``unet`` for the same initial and step noise."""
    gen = torch.Generator().manual_seed(seed)
    x0 = torch.randn(shape, generator=gen)
    cond = torch.randn((shape[0], cond_dim), generator=gen)
    steps = len(sampler.timesteps)  # type: ignore[attr-defined]
    noise = torch.randn((steps, *shape), generator=gen)
    with torch.no_grad():
        ref = x0.double()
        for i, t in enumerate(sampler.timesteps):  # type: ignore[attr-defined]
            ref = sampler.update(i, ref, unet(ref, torch.tensor(t), cond.double()), noise[i].double())  # type: ignore[attr-defined]
        got = fast.sample(cond, x0, step_noise=noise if kind == "ddpm" else None)  # type: ignore[attr-defined]
    return got, ref.float()
