"""The diffusion model: a ConditionalUnet1D denoiser with diffusers noise schedulers.

Works in normalised units only (the policy wrapper normalises). Shapes: observation window
``(B, To, Do)`` → global condition ``(B, To·Do)``; action sequence ``(B, H, Da)``.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from diffusers import DDIMScheduler, DDPMScheduler
from torch import nn

from softact.errors import InputError
from softact.policy.config import DiffusionPolicyConfig
from softact.policy.fast_sampler import CudaGraphSampler, FastSampler
from softact.policy.sampling import Generators, UnrolledSampler, randn_rows
from softact.policy.triton_unet import TritonSampler
from softact.policy.unet import ConditionalUnet1D


def make_train_scheduler(config: DiffusionPolicyConfig) -> DDPMScheduler:
    """The DDPM forward process of ``config`` (also the source of the inference schedulers)."""
    return DDPMScheduler(
        num_train_timesteps=config.num_train_timesteps, beta_start=config.beta_start, beta_end=config.beta_end,
        beta_schedule=config.beta_schedule, clip_sample=config.clip_sample, clip_sample_range=config.clip_sample_range,
        prediction_type=config.prediction_type, variance_type="fixed_small",
    )


def make_inference_scheduler(config: DiffusionPolicyConfig, kind: str | None = None, steps: int | None = None) -> DDPMScheduler | DDIMScheduler:
    """A DDPM or DDIM sampler sharing the training noise schedule, with its timesteps set.

    Args:
        config: Policy config.
        kind: 'ddpm' or 'ddim' (default ``config.inference_scheduler``).
        steps: Denoising steps (default ``config.inference_steps``).
    """
    kind = kind or config.inference_scheduler
    steps = steps or config.inference_steps
    if not 1 <= steps <= config.num_train_timesteps:
        raise InputError(f"num_inference_steps: must be in [1, {config.num_train_timesteps}], got {steps}")
    train = make_train_scheduler(config)
    if kind == "ddpm":
        sched: DDPMScheduler | DDIMScheduler = DDPMScheduler.from_config(train.config)
    elif kind == "ddim":
        sched = DDIMScheduler.from_config(train.config, set_alpha_to_one=True, steps_offset=0)
    else:
        raise InputError(f"inference_scheduler: expected 'ddpm' or 'ddim', got {kind!r}")
    sched.set_timesteps(steps)
    return sched


class DiffusionModel(nn.Module):
    """Noise-prediction training loss and conditional sampling of action sequences.

    Args:
        config: Policy config (windows, UNet, schedule).
        obs_dim: Observation dimension ``Do``.
        action_dim: Action dimension ``Da``.
    """

    def __init__(self, config: DiffusionPolicyConfig, obs_dim: int, action_dim: int) -> None:
        super().__init__()
        self.config = config
        self.obs_dim = obs_dim
        self.action_dim = action_dim
        self.unet = ConditionalUnet1D(
            action_dim, obs_dim * config.n_obs_steps, diffusion_step_embed_dim=config.diffusion_step_embed_dim,
            down_dims=config.down_dims, kernel_size=config.kernel_size, n_groups=config.n_groups,
        )
        self.train_scheduler = make_train_scheduler(config)
        self.sampler = make_inference_scheduler(config)
        # Held in a tuple so that nn.Module does not register the fast sampler as a submodule
        # (it must stay out of state_dict and checkpoints).
        self._fast: tuple[FastSampler | TritonSampler, ...] = ()
        self._graphs: dict[int, CudaGraphSampler] = {}
        self._cuda_graph = True
        self.sampler_options: dict[str, object] = {"fast": False, "dtype": None, "cuda_graph": True, "layout": "conv"}
        """The keyword options of the last :meth:`set_sampler` call (fast path, dtype, CUDA graph, layout)."""

    @property
    def sampler_spec(self) -> tuple[str, int]:
        """The inference sampler in use: ``('ddpm' | 'ddim', denoising steps)``."""
        return ("ddim" if isinstance(self.sampler, DDIMScheduler) else "ddpm", len(self.sampler.timesteps))

    def set_sampler(self, kind: str, steps: int | None = None, *, fast: bool = False, dtype: torch.dtype | None = None,
                    cuda_graph: bool = True, layout: str = "conv") -> None:
        """Switch the inference sampler ('ddpm' or 'ddim') and its number of steps.

        Args:
            kind: 'ddpm' or 'ddim'.
            steps: Denoising steps (default ``config.inference_steps``).
            fast: Sample through :class:`~softact.policy.fast_sampler.FastSampler` (FiLM step terms
                tabulated; same result up to float rounding, DDPM noise drawn in one call). It
                snapshots the current weights and device: call ``set_sampler`` again after
                changing the weights or moving the model.
            dtype: Dtype of the fast sampler's UNet copy (e.g. ``torch.bfloat16`` on a GPU).
            cuda_graph: With ``fast`` on a CUDA device, capture the loop once per batch size in a
                CUDA graph and replay it (the generator argument of sampling is then not used).
            layout: With ``fast``, 'conv' (the UNet's own convolutions), 'gemm'
                (:class:`~softact.policy.gemm_unet.GemmUnet`: every convolution one matrix product on
                time-major sequences, fewer and cheaper kernels at batch 1 on a GPU) or 'triton'
                (:class:`~softact.policy.triton_unet.TritonSampler`: one fused Triton kernel per
                convolution, the fastest at batch 1 on a GPU; bf16 weights on a GPU unless ``dtype``
                is given; needs Triton and a CUDA device, or Triton's CPU interpreter for tests).
        """
        if layout not in ("conv", "gemm", "triton"):
            raise InputError(f"layout: expected 'conv', 'gemm' or 'triton', got {layout!r}")
        self.sampler = make_inference_scheduler(self.config, kind, steps)
        self.sampler_options = {"fast": fast, "dtype": dtype, "cuda_graph": cuda_graph, "layout": layout}
        self._graphs = {}
        self._fast = ()
        if fast:
            c = self.config
            unrolled = UnrolledSampler(self.sampler, c.prediction_type, c.clip_sample, c.clip_sample_range)
            if layout == "triton":
                on_gpu = self.unet.step_encoder[1].weight.device.type == "cuda"
                self._fast = (TritonSampler(self.unet, unrolled, dtype=dtype or (torch.bfloat16 if on_gpu else torch.float32)),)
            else:
                self._fast = (FastSampler(self.unet, unrolled, dtype=dtype, layout=layout),)
        self._cuda_graph = cuda_graph

    def global_cond(self, obs: torch.Tensor) -> torch.Tensor:
        """Flatten a normalised observation window ``(B, To, Do)`` to ``(B, To·Do)``."""
        want = (self.config.n_obs_steps, self.obs_dim)
        if obs.ndim != 3 or tuple(obs.shape[1:]) != want:
            raise InputError(f"obs: expected shape (B, {want[0]}, {want[1]}), got {tuple(obs.shape)}")
        return obs.reshape(obs.shape[0], -1)

    def compute_loss(
        self, obs: torch.Tensor, action: torch.Tensor, *, noise: torch.Tensor | None = None,
        timesteps: torch.Tensor | None = None, generator: torch.Generator | None = None,
    ) -> torch.Tensor:
        """Mean squared error of the UNet's noise (or sample) prediction.

        Args:
            obs: ``(B, To, Do)`` normalised observations.
            action: ``(B, H, Da)`` normalised actions.
            noise: ``(B, H, Da)`` Gaussian noise to add (drawn from ``generator`` when None).
            timesteps: ``(B,)`` int diffusion steps (uniform in ``[0, num_train_timesteps)`` when None).
            generator: Torch generator for the noise and steps (on the action's device).

        Returns:
            Scalar loss.
        """
        want = (self.config.horizon, self.action_dim)
        if action.ndim != 3 or tuple(action.shape[1:]) != want:
            raise InputError(f"action: expected shape (B, {want[0]}, {want[1]}), got {tuple(action.shape)}")
        cond = self.global_cond(obs)
        b = action.shape[0]
        if noise is None:
            noise = torch.randn(action.shape, device=action.device, dtype=action.dtype, generator=generator)
        if timesteps is None:
            timesteps = torch.randint(0, self.config.num_train_timesteps, (b,), device=action.device, generator=generator)
        noisy = self.train_scheduler.add_noise(action, noise, timesteps)
        pred = self.unet(noisy, timesteps, cond)
        target = noise if self.config.prediction_type == "epsilon" else action
        return F.mse_loss(pred, target)

    @torch.no_grad()
    def conditional_sample(self, obs: torch.Tensor, *, generator: Generators = None) -> torch.Tensor:
        """Denoise a Gaussian action sequence conditioned on ``obs`` ``(B, To, Do)`` → ``(B, H, Da)`` (normalised).

        Args:
            obs: Normalised observation window.
            generator: Source of the initial and the DDPM step noise: one generator for the batch, or
                a sequence of ``B`` generators, one per row (row ``i`` then draws all its noise from
                generator ``i`` and its sample does not depend on the other rows or the batch size;
                in a captured CUDA graph only the initial noise follows the generators).
        """
        cond = self.global_cond(obs)
        b = obs.shape[0]
        x = randn_rows((b, self.config.horizon, self.action_dim), generator, device=obs.device, dtype=obs.dtype)
        if self._fast:
            fast = self._fast[0]
            if self._cuda_graph and obs.device.type == "cuda":
                if b not in self._graphs:
                    self._graphs[b] = CudaGraphSampler(fast, b, self.config.horizon)
                return self._graphs[b](cond, x).clone()
            return fast.sample(cond, x, generator=generator)
        step_gen = list(generator) if generator is not None and not isinstance(generator, torch.Generator) else generator
        for t in self.sampler.timesteps:
            out = self.unet(x, t.to(obs.device), cond)
            # diffusers draws the step noise row by row from a list of generators (like randn_rows).
            x = self.sampler.step(out, t, x, generator=step_gen).prev_sample
        return x
