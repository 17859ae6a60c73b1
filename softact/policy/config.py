"""Configuration of the diffusion policy, its dataset windows and its training run.

Three frozen dataclasses, each validated in ``__post_init__`` (errors name the field):

- :class:`DiffusionPolicyConfig`: what the checkpoint needs to rebuild the policy (window sizes,
  observation features, UNet shape, noise schedule). Saved as ``config.json`` beside the weights.
- :class:`TrainConfig`: optimiser, schedule, EMA, epochs, seeds, device.
- :class:`DiffusionTrainConfig`: the whole run (``policy`` + ``train`` + ``augment`` groups), the
  type loaded from ``configs/diffusion*.yaml``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from softact.config import require

OBS_FEATURES = ("actuation", "fingertip_actual", "ee_pose", "object_pose")
"""Observation features a policy may use (see :mod:`softact.policy.data` for their meaning)."""


@dataclass(kw_only=True, frozen=True)
class DiffusionPolicyConfig:
    """Windows, observation features, UNet architecture and noise schedule of a diffusion policy."""

    n_obs_steps: int = 2
    """Observation steps ``To`` in the conditioning window (the current one and ``To - 1`` before)."""
    horizon: int = 16
    """Action steps ``H`` predicted per denoising run; must be divisible by ``2**(len(down_dims)-1)``."""
    n_action_steps: int = 8
    """Action steps ``Ta`` executed from each prediction before re-planning (receding horizon)."""
    obs_features: tuple[str, ...] = ("actuation", "fingertip_actual", "ee_pose", "object_pose")
    """Observation features, concatenated in this order; a subset of
    ``actuation`` (N·m), ``fingertip_actual`` (m, EE frame), ``ee_pose`` (position m + the first two
    rotation-matrix columns), ``object_pose`` (the same; used only when every training episode has it)."""
    diffusion_step_embed_dim: int = 256
    """Width of the sinusoidal diffusion-step embedding."""
    down_dims: tuple[int, ...] = (256, 512, 1024)
    """Channel widths of the UNet stages (one stage per entry)."""
    kernel_size: int = 5
    """Temporal convolution kernel size (odd)."""
    n_groups: int = 8
    """GroupNorm groups; must divide every entry of ``down_dims``."""
    num_train_timesteps: int = 100
    """Diffusion steps of the forward (noising) process."""
    num_inference_steps: int | None = None
    """Denoising steps at inference; None = ``num_train_timesteps``."""
    inference_scheduler: Literal["ddpm", "ddim"] = "ddpm"
    """Sampler used at inference: DDPM (ancestral) or DDIM (deterministic, fewer steps)."""
    beta_schedule: Literal["squaredcos_cap_v2", "linear", "scaled_linear"] = "squaredcos_cap_v2"
    """Noise schedule of :class:`diffusers.DDPMScheduler`."""
    beta_start: float = 0.0001
    """First beta of the linear schedules (unused by ``squaredcos_cap_v2``)."""
    beta_end: float = 0.02
    """Last beta of the linear schedules (unused by ``squaredcos_cap_v2``)."""
    clip_sample: bool = True
    """Clip the predicted clean sample to ``[-clip_sample_range, clip_sample_range]`` while sampling."""
    clip_sample_range: float = 1.0
    """Clip bound in normalised action units (actions are normalised to [-1, 1])."""
    prediction_type: Literal["epsilon", "sample"] = "epsilon"
    """What the UNet predicts: the added noise (epsilon) or the clean action sequence."""

    def __post_init__(self) -> None:
        require(self.n_obs_steps >= 1, "n_obs_steps", f"must be >= 1, got {self.n_obs_steps}")
        require(self.n_action_steps >= 1, "n_action_steps", f"must be >= 1, got {self.n_action_steps}")
        require(
            self.n_obs_steps - 1 + self.n_action_steps <= self.horizon,
            "n_action_steps",
            f"n_obs_steps - 1 + n_action_steps = {self.n_obs_steps - 1 + self.n_action_steps} exceeds horizon {self.horizon}",
        )
        require(len(self.obs_features) >= 1, "obs_features", "needs at least one feature")
        unknown = [f for f in self.obs_features if f not in OBS_FEATURES]
        require(not unknown, "obs_features", f"unknown feature(s) {unknown}; choose from {list(OBS_FEATURES)}")
        require(len(set(self.obs_features)) == len(self.obs_features), "obs_features", "has duplicates")
        require(len(self.down_dims) >= 1, "down_dims", "needs at least one stage")
        require(all(d >= 1 for d in self.down_dims), "down_dims", f"must be positive, got {self.down_dims}")
        factor = 2 ** (len(self.down_dims) - 1)
        require(self.horizon % factor == 0, "horizon", f"{self.horizon} is not divisible by 2**(len(down_dims)-1) = {factor}")
        require(self.kernel_size >= 1 and self.kernel_size % 2 == 1, "kernel_size", f"must be odd and >= 1, got {self.kernel_size}")
        require(self.n_groups >= 1, "n_groups", f"must be >= 1, got {self.n_groups}")
        bad = [d for d in self.down_dims if d % self.n_groups]
        require(not bad, "n_groups", f"{self.n_groups} does not divide down_dims entries {bad}")
        require(self.diffusion_step_embed_dim >= 2 and self.diffusion_step_embed_dim % 2 == 0,
                "diffusion_step_embed_dim", f"must be even and >= 2, got {self.diffusion_step_embed_dim}")
        require(self.num_train_timesteps >= 1, "num_train_timesteps", f"must be >= 1, got {self.num_train_timesteps}")
        if self.num_inference_steps is not None:
            require(1 <= self.num_inference_steps <= self.num_train_timesteps, "num_inference_steps",
                    f"must be in [1, num_train_timesteps={self.num_train_timesteps}], got {self.num_inference_steps}")
        require(self.clip_sample_range > 0, "clip_sample_range", f"must be > 0, got {self.clip_sample_range}")
        require(0 < self.beta_start < self.beta_end < 1, "beta_start", "need 0 < beta_start < beta_end < 1")

    @property
    def inference_steps(self) -> int:
        """Denoising steps actually used at inference."""
        return self.num_inference_steps or self.num_train_timesteps


@dataclass(kw_only=True, frozen=True)
class TrainConfig:
    """Optimisation of the diffusion policy (defaults follow the SoftAct paper, Table V)."""

    epochs: int = 3000
    """Passes over the training windows."""
    max_steps: int | None = None
    """Stop after this many optimiser steps in total (None = run all epochs); the LR schedule
    still spans ``epochs``, unless ``schedule_steps`` says otherwise."""
    schedule_steps: int | None = None
    """Length of the cosine LR schedule in optimiser steps (None = epochs × steps per epoch)."""
    batch_size: int = 256
    """Global batch size (split evenly across DDP processes)."""
    lr: float = 1e-4
    """Peak AdamW learning rate."""
    betas: tuple[float, float] = (0.95, 0.999)
    """AdamW betas."""
    weight_decay: float = 1e-6
    """AdamW weight decay."""
    warmup_steps: int = 500
    """Linear warm-up steps of the cosine LR schedule."""
    ema_decay: float = 0.999
    """Upper bound of the EMA decay (with the usual power-0.75 warm-up); the EMA weights are saved."""
    ema_power: float = 0.75
    """Power of the EMA warm-up: decay_k = min(ema_decay, 1 - (1 + k) ** -ema_power)."""
    grad_clip_norm: float | None = 1.0
    """Clip the global gradient norm to this value (None = no clipping)."""
    val_fraction: float = 0.1
    """Fraction of episodes (not windows) held out for validation; at least one when >= 2 episodes."""
    seed: int = 0
    """Seed of the split, initialisation, batching and diffusion noise."""
    device: str = "auto"
    """'auto' (CUDA when present, else CPU), 'cpu', 'cuda' or 'cuda:N'."""
    checkpoint_every_epochs: int = 50
    """Write the resumable checkpoint (and the EMA policy) every this many epochs and at the end."""
    val_every_epochs: int = 10
    """Compute the validation loss every this many epochs."""

    def __post_init__(self) -> None:
        require(self.epochs >= 1, "epochs", f"must be >= 1, got {self.epochs}")
        require(self.max_steps is None or self.max_steps >= 1, "max_steps", f"must be >= 1, got {self.max_steps}")
        require(self.schedule_steps is None or self.schedule_steps >= 1, "schedule_steps", f"must be >= 1, got {self.schedule_steps}")
        require(self.batch_size >= 1, "batch_size", f"must be >= 1, got {self.batch_size}")
        require(self.lr > 0, "lr", f"must be > 0, got {self.lr}")
        require(all(0 <= b < 1 for b in self.betas), "betas", f"must be in [0, 1), got {self.betas}")
        require(self.weight_decay >= 0, "weight_decay", f"must be >= 0, got {self.weight_decay}")
        require(self.warmup_steps >= 0, "warmup_steps", f"must be >= 0, got {self.warmup_steps}")
        require(0 <= self.ema_decay < 1, "ema_decay", f"must be in [0, 1), got {self.ema_decay}")
        require(self.ema_power > 0, "ema_power", f"must be > 0, got {self.ema_power}")
        require(self.grad_clip_norm is None or self.grad_clip_norm > 0, "grad_clip_norm", f"must be > 0, got {self.grad_clip_norm}")
        require(0 <= self.val_fraction < 1, "val_fraction", f"must be in [0, 1), got {self.val_fraction}")
        require(self.checkpoint_every_epochs >= 1, "checkpoint_every_epochs", "must be >= 1")
        require(self.val_every_epochs >= 1, "val_every_epochs", "must be >= 1")
        require(self.device == "auto" or self.device == "cpu" or self.device.startswith("cuda"), "device",
                f"expected 'auto', 'cpu', 'cuda' or 'cuda:N', got {self.device!r}")


@dataclass(kw_only=True, frozen=True)
class AugmentConfig:
    """Re-retargeting a demo under randomised hand and EE perturbations (see ``docs/policy.md``)."""

    copies: int = 0
    """Perturbed re-retargeted episodes made per source demo (0 = no augmentation)."""
    seed: int = 0
    """Seed of the perturbations."""
    capsule_length_scale: float = 0.05
    """Relative half-range of the uniform scaling of the spine capsule length (±5 %)."""
    stiffness_scale: float = 0.10
    """Relative half-range of the uniform scaling of the joint stiffness (±10 %)."""
    base_radius_scale: float = 0.05
    """Relative half-range of the uniform scaling of the finger-base radius (±5 %)."""
    ee_translation: float = 0.005
    """Half-range of a constant random offset of the wrist/EE position per copy, m."""
    ee_rotation: float = 0.05
    """Half-range of a constant random rotation of the wrist/EE about a random axis, rad."""
    time_scale: float = 0.1
    """Relative half-range of the playback-speed change (resampling in time, ±10 %)."""

    def __post_init__(self) -> None:
        require(self.copies >= 0, "copies", f"must be >= 0, got {self.copies}")
        for name in ("capsule_length_scale", "stiffness_scale", "base_radius_scale", "time_scale"):
            value = getattr(self, name)
            require(0 <= value < 0.5, name, f"must be in [0, 0.5), got {value}")
        require(self.ee_translation >= 0, "ee_translation", f"must be >= 0 m, got {self.ee_translation}")
        require(0 <= self.ee_rotation <= 3.14159, "ee_rotation", f"must be in [0, pi] rad, got {self.ee_rotation}")


@dataclass(kw_only=True, frozen=True)
class DiffusionTrainConfig:
    """A whole training run: the policy, its optimisation and the data augmentation."""

    policy: DiffusionPolicyConfig = field(default_factory=DiffusionPolicyConfig)
    """Policy architecture and windows (saved with the checkpoint)."""
    train: TrainConfig = field(default_factory=TrainConfig)
    """Optimisation settings."""
    augment: AugmentConfig = field(default_factory=AugmentConfig)
    """Re-retargeting augmentation of the input demos."""
