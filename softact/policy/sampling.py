"""Graph-friendly denoising loop with the same arithmetic as the diffusers DDPM/DDIM ``step``.

diffusers' ``scheduler.step`` does Python-side timestep look-ups per call, which is fine eagerly
but cannot be captured in a CUDA graph as one unit. :class:`UnrolledSampler` precomputes every
step's coefficients from the scheduler (in float32, exactly as ``step`` computes them, kept as
Python floats holding those float32 values) so the whole loop is a fixed sequence of tensor
operations with constant scalars: capturable with ``torch.cuda.CUDAGraph`` and compilable with
``torch.compile`` (no CPU tensors in the graph). Tested against
``scheduler.step`` in ``tests/policy/test_sampling.py``.

Supported: ``prediction_type`` epsilon or sample, DDPM ``variance_type="fixed_small"``, DDIM with
``eta = 0``, optional clipping of the predicted clean sample.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch
from diffusers import DDIMScheduler, DDPMScheduler
from torch import nn

from softact.errors import InputError

Generators = torch.Generator | Sequence[torch.Generator] | None
"""One generator for a whole batch, one per batch row (each row's noise independent of the batch), or None."""


def randn_rows(shape: Sequence[int], generator: Generators, *, device: torch.device | str | None = None,
               dtype: torch.dtype | None = None, dim: int = 0) -> torch.Tensor:
    """Standard Gaussian noise of ``shape``; with a sequence of generators, slice ``i`` along ``dim`` comes from generator ``i``.

    With per-row generators, a row's noise depends only on its own generator (not on the batch size
    or on the other rows), so a batched rollout draws exactly what it would draw alone.

    Raises:
        InputError: The number of generators differs from ``shape[dim]``.
    """
    shape = tuple(int(x) for x in shape)
    if generator is None or isinstance(generator, torch.Generator):
        return torch.randn(shape, generator=generator, device=device, dtype=dtype)
    gens = list(generator)
    if len(gens) != shape[dim]:
        raise InputError(f"generator: {len(gens)} per-row generators for {shape[dim]} rows (shape {shape}, dim {dim})")
    row = list(shape)
    row[dim] = 1
    return torch.cat([torch.randn(row, generator=g, device=device, dtype=dtype) for g in gens], dim=dim)


@dataclass
class _Step:
    t: int
    sqrt_alpha: float
    sqrt_beta: float
    coef_x0: float
    coef_xt: float
    std: float | None


class UnrolledSampler:
    """Precomputed denoising steps of a DDPM or DDIM scheduler (its timesteps already set).

    Args:
        scheduler: ``DDPMScheduler`` (fixed_small variance) or ``DDIMScheduler`` (eta 0).
        prediction_type: 'epsilon' or 'sample'.
        clip: Clip the predicted clean sample to ``±clip_range``.
        clip_range: Clip bound.
    """

    def __init__(self, scheduler: DDPMScheduler | DDIMScheduler, prediction_type: str, clip: bool, clip_range: float) -> None:
        if prediction_type not in ("epsilon", "sample"):
            raise InputError(f"prediction_type: unrolled sampling supports 'epsilon' or 'sample', got {prediction_type!r}")
        self.kind = "ddim" if isinstance(scheduler, DDIMScheduler) else "ddpm"
        if self.kind == "ddpm" and scheduler.config.variance_type != "fixed_small":
            raise InputError(f"variance_type: unrolled DDPM supports 'fixed_small', got {scheduler.config.variance_type!r}")
        self.prediction_type, self.clip, self.clip_range = prediction_type, clip, clip_range
        ac = scheduler.alphas_cumprod
        ts = [int(t) for t in scheduler.timesteps]
        one = torch.tensor(1.0)
        self.steps: list[_Step] = []
        for i, t in enumerate(ts):
            a_t = ac[t]
            if self.kind == "ddpm":
                prev = ts[i + 1] if i + 1 < len(ts) else -1
                a_prev = ac[prev] if prev >= 0 else one
                cur_alpha = a_t / a_prev
                cur_beta = 1 - cur_alpha
                coef_x0 = (a_prev ** (0.5) * cur_beta) / (1 - a_t)
                coef_xt = cur_alpha ** (0.5) * (1 - a_prev) / (1 - a_t)
                var = torch.clamp((1 - a_prev) / (1 - a_t) * cur_beta, min=1e-20)
                std = var ** 0.5 if t > 0 else None
            else:
                prev = t - scheduler.config.num_train_timesteps // scheduler.num_inference_steps
                a_prev = ac[prev] if prev >= 0 else scheduler.final_alpha_cumprod
                coef_x0, coef_xt, std = a_prev ** (0.5), (1 - a_prev) ** (0.5), None
            self.steps.append(_Step(t, float(a_t ** (0.5)), float((1 - a_t) ** (0.5)), float(coef_x0), float(coef_xt),
                                    None if std is None else float(std)))

    @property
    def timesteps(self) -> list[int]:
        """Diffusion steps visited, in order."""
        return [s.t for s in self.steps]

    def sample(self, unet: nn.Module, cond: torch.Tensor, x: torch.Tensor, *, generator: Generators = None,
               timestep_tensors: list[torch.Tensor] | None = None) -> torch.Tensor:
        """Denoise ``x`` (initial Gaussian noise ``(B, H, D)``) conditioned on ``cond`` ``(B, C)``.

        Args:
            unet: The denoiser ``unet(x, t, cond)``.
            cond: Global condition.
            x: Initial noise (drawn by the caller, so the loop has no hidden allocation of it).
            generator: Source of the DDPM step noise (drawn in the same order as diffusers); one per
                batch row for rows independent of the batch.
            timestep_tensors: Preallocated ``()`` int tensors on the device, one per step (for graphs).
        """
        for i, s in enumerate(self.steps):
            t = timestep_tensors[i] if timestep_tensors is not None else torch.tensor(s.t, device=x.device)
            out = unet(x, t, cond)
            noise = None
            if self.kind == "ddpm" and s.std is not None:
                noise = randn_rows(x.shape, generator, device=x.device, dtype=x.dtype)
            x = self.update(i, x, out, noise)
        return x

    def update(self, i: int, x: torch.Tensor, out: torch.Tensor, noise: torch.Tensor | None = None) -> torch.Tensor:
        """The sampler update of step ``i``: current sample ``x`` and UNet output ``out`` → next sample.

        Args:
            i: Index into :attr:`steps`.
            x: ``(B, H, D)`` current sample.
            out: ``(B, H, D)`` UNet prediction (noise or clean sample, per ``prediction_type``).
            noise: ``(B, H, D)`` standard Gaussian noise of a DDPM step (unused by DDIM and by the
                last DDPM step; required by the other DDPM steps).
        """
        s = self.steps[i]
        if self.kind == "ddpm" and s.std is not None and noise is None:
            raise InputError(f"update: DDPM step {i} (t = {s.t}) needs its noise")
        return self.combine(x, out, s.sqrt_alpha, s.sqrt_beta, s.coef_x0, s.coef_xt, s.std, noise)

    def combine(self, x: torch.Tensor, out: torch.Tensor, sqrt_alpha: float | torch.Tensor, sqrt_beta: float | torch.Tensor,
                coef_x0: float | torch.Tensor, coef_xt: float | torch.Tensor, std: float | torch.Tensor | None,
                noise: torch.Tensor | None) -> torch.Tensor:
        """The update arithmetic from one step's coefficients (Python floats, or 0-d tensors for a compiled step).

        Args:
            x: ``(B, H, D)`` current sample.
            out: ``(B, H, D)`` UNet prediction.
            sqrt_alpha: ``sqrt(ᾱ_t)``.
            sqrt_beta: ``sqrt(1 − ᾱ_t)``.
            coef_x0: Coefficient of the predicted clean sample.
            coef_xt: Coefficient of the current sample (DDPM) or of the noise estimate (DDIM).
            std: DDPM noise std; None (or with ``noise`` None) adds no noise.
            noise: ``(B, H, D)`` standard Gaussian noise, or None.
        """
        if self.prediction_type == "epsilon":
            x0 = (x - sqrt_beta * out) / sqrt_alpha
            eps = out
        else:
            x0 = out
            eps = (x - sqrt_alpha * x0) / sqrt_beta
        if self.clip:
            x0 = x0.clamp(-self.clip_range, self.clip_range)
        if self.kind == "ddim":
            return coef_x0 * x0 + coef_xt * eps
        x = coef_x0 * x0 + coef_xt * x
        if std is not None and noise is not None:
            x = x + std * noise
        return x
