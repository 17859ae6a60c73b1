"""1-D temporal UNet with FiLM global conditioning (the Diffusion Policy backbone).

The network maps a noisy action sequence ``(B, H, D)``, a diffusion step ``(B,)`` and a global
conditioning vector ``(B, C)`` (the flattened observation window) to a sequence of the same shape
as the input: the predicted noise (or clean sample). Architecture (Chi et al., Diffusion Policy,
2023; SoftAct appendix F):

- sinusoidal embedding of the diffusion step → Linear(E, 4E) → Mish → Linear(4E, E);
- the FiLM condition of every residual block is ``[step embedding, global_cond]``; a block is
  Conv1d → GroupNorm → Mish, then ``scale * h + bias`` from Linear(Mish(cond)), then a second
  Conv1d → GroupNorm → Mish, plus a 1×1-conv residual;
- one encoder stage per entry of ``down_dims`` (two residual blocks each, a stride-2 convolution
  between stages), two bottleneck blocks, a mirrored decoder with skip connections and transposed
  convolutions, then a final Conv1d block and a 1×1 projection back to ``input_dim``.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence

import torch
from torch import nn

from softact.errors import InputError

log = logging.getLogger(__name__)


class SinusoidalStepEmbedding(nn.Module):
    """Transformer-style sinusoidal embedding of a scalar step: ``(B,)`` → ``(B, dim)``."""

    def __init__(self, dim: int) -> None:
        super().__init__()
        if dim % 2:
            raise InputError(f"diffusion_step_embed_dim: must be even, got {dim}")
        self.dim = dim

    def forward(self, t: torch.Tensor) -> torch.Tensor:
        """Embed steps ``t`` of shape ``(B,)`` as ``[sin(t w_k), cos(t w_k)]``, ``w_k = 10000^(-k/(half-1))``."""
        half = self.dim // 2
        scale = math.log(10000.0) / max(half - 1, 1)
        freqs = torch.exp(torch.arange(half, device=t.device, dtype=torch.float32) * -scale)
        args = t.float()[:, None] * freqs[None, :]
        return torch.cat([args.sin(), args.cos()], dim=-1)


class Conv1dBlock(nn.Sequential):
    """Conv1d (same padding) → GroupNorm → Mish on ``(B, C, T)``."""

    def __init__(self, in_channels: int, out_channels: int, kernel_size: int, n_groups: int) -> None:
        super().__init__(
            nn.Conv1d(in_channels, out_channels, kernel_size, padding=kernel_size // 2),
            nn.GroupNorm(n_groups, out_channels),
            nn.Mish(),
        )


class ConditionalResidualBlock1D(nn.Module):
    """Two conv blocks with FiLM (per-channel scale and bias) from the condition in between."""

    def __init__(self, in_channels: int, out_channels: int, cond_dim: int, kernel_size: int, n_groups: int) -> None:
        super().__init__()
        self.out_channels = out_channels
        self.block1 = Conv1dBlock(in_channels, out_channels, kernel_size, n_groups)
        self.block2 = Conv1dBlock(out_channels, out_channels, kernel_size, n_groups)
        self.film = nn.Sequential(nn.Mish(), nn.Linear(cond_dim, 2 * out_channels))
        self.residual = nn.Conv1d(in_channels, out_channels, 1) if in_channels != out_channels else nn.Identity()

    def forward(self, x: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        """``x (B, Cin, T)``, ``cond (B, cond_dim)`` → ``(B, Cout, T)``."""
        h = self.block1(x)
        scale, bias = self.film(cond).unsqueeze(-1).chunk(2, dim=1)
        h = scale * h + bias
        h = self.block2(h)
        return h + self.residual(x)


class ConditionalUnet1D(nn.Module):
    """Temporal UNet denoiser conditioned on the diffusion step and a global observation vector.

    Args:
        input_dim: Action dimension ``D`` (channels of the sequence).
        global_cond_dim: Length ``C`` of the global condition (``To × Do`` for an observation
            window), 0 for an unconditional model.
        diffusion_step_embed_dim: Width ``E`` of the step embedding.
        down_dims: Channel widths of the encoder stages; the horizon must be divisible by
            ``2 ** (len(down_dims) - 1)``.
        kernel_size: Temporal kernel size (odd).
        n_groups: GroupNorm groups (must divide every ``down_dims`` entry).

    Shapes:
        ``forward(sample (B, H, D), timestep (B,) or scalar, global_cond (B, C)) -> (B, H, D)``.
    """

    def __init__(
        self,
        input_dim: int,
        global_cond_dim: int,
        *,
        diffusion_step_embed_dim: int = 256,
        down_dims: Sequence[int] = (256, 512, 1024),
        kernel_size: int = 5,
        n_groups: int = 8,
    ) -> None:
        super().__init__()
        down_dims = tuple(int(d) for d in down_dims)
        if input_dim < 1:
            raise InputError(f"input_dim: must be >= 1, got {input_dim}")
        if global_cond_dim < 0:
            raise InputError(f"global_cond_dim: must be >= 0, got {global_cond_dim}")
        if not down_dims or any(d % n_groups for d in down_dims):
            raise InputError(f"down_dims: need >= 1 stage, each divisible by n_groups={n_groups}, got {down_dims}")
        if kernel_size % 2 == 0:
            raise InputError(f"kernel_size: must be odd, got {kernel_size}")
        if len(down_dims) > 1 and down_dims[0] < 2 * input_dim:
            log.warning(
                "down_dims[0]=%d < 2 x input_dim=%d: the decoder only sees the half-resolution skip, so the first "
                "stride-2 convolution (down_dims[0] x H/2 values) cannot carry all H x input_dim noise values; "
                "the loss will plateau. Use down_dims[0] >= %d.", down_dims[0], input_dim, 2 * input_dim)
        self.input_dim = input_dim
        self.global_cond_dim = global_cond_dim
        self.down_factor = 2 ** (len(down_dims) - 1)
        e = diffusion_step_embed_dim
        self.step_encoder = nn.Sequential(SinusoidalStepEmbedding(e), nn.Linear(e, 4 * e), nn.Mish(), nn.Linear(4 * e, e))
        cond_dim = e + global_cond_dim
        dims = (input_dim, *down_dims)
        stages = list(zip(dims[:-1], dims[1:]))

        def block(cin: int, cout: int) -> ConditionalResidualBlock1D:
            return ConditionalResidualBlock1D(cin, cout, cond_dim, kernel_size, n_groups)

        self.down = nn.ModuleList()
        for i, (cin, cout) in enumerate(stages):
            last = i == len(stages) - 1
            self.down.append(nn.ModuleList([
                block(cin, cout), block(cout, cout),
                nn.Identity() if last else nn.Conv1d(cout, cout, 3, stride=2, padding=1),
            ]))
        mid = down_dims[-1]
        self.mid = nn.ModuleList([block(mid, mid), block(mid, mid)])
        self.up = nn.ModuleList()
        # Every decoder stage upsamples once, undoing the stride-2 convolutions of the encoder; the
        # skip of the first encoder stage (full resolution) is not consumed, as in Diffusion Policy.
        for cin, cout in reversed(stages[1:]):
            self.up.append(nn.ModuleList([
                block(2 * cout, cin), block(cin, cin), nn.ConvTranspose1d(cin, cin, 4, stride=2, padding=1),
            ]))
        self.final = nn.Sequential(
            Conv1dBlock(down_dims[0], down_dims[0], kernel_size, n_groups), nn.Conv1d(down_dims[0], input_dim, 1)
        )

    def forward(
        self, sample: torch.Tensor, timestep: torch.Tensor | int, global_cond: torch.Tensor | None = None
    ) -> torch.Tensor:
        """Predict noise (or the clean sequence) for ``sample``.

        Args:
            sample: ``(B, H, D)`` noisy action sequence (normalised units).
            timestep: ``(B,)`` or scalar diffusion step.
            global_cond: ``(B, C)`` flattened observation window; None only when ``C == 0``.

        Returns:
            ``(B, H, D)``.
        """
        if sample.ndim != 3 or sample.shape[-1] != self.input_dim:
            raise InputError(f"sample: expected shape (B, H, {self.input_dim}), got {tuple(sample.shape)}")
        if sample.shape[1] % self.down_factor:
            raise InputError(f"sample: horizon {sample.shape[1]} is not divisible by {self.down_factor} (2**(stages-1))")
        b = sample.shape[0]
        t = torch.as_tensor(timestep, device=sample.device)
        if t.ndim == 0:
            t = t.expand(b)
        # The sinusoid is computed in float32; the MLP runs in the weights' dtype (bf16 weights work).
        emb = self.step_encoder[0](t.to(sample.device))
        cond = self.step_encoder[1:](emb.to(self.step_encoder[1].weight.dtype))
        if self.global_cond_dim:
            if global_cond is None or global_cond.shape != (b, self.global_cond_dim):
                got = None if global_cond is None else tuple(global_cond.shape)
                raise InputError(f"global_cond: expected shape ({b}, {self.global_cond_dim}), got {got}")
            cond = torch.cat([cond, global_cond.to(cond.dtype)], dim=-1)
        return self.walk(sample.transpose(1, 2), lambda res, x: res(x, cond)).transpose(1, 2)

    def walk(self, x: torch.Tensor, block: Callable[[ConditionalResidualBlock1D, torch.Tensor], torch.Tensor]) -> torch.Tensor:
        """The encoder/bottleneck/decoder pass on ``x (B, D, H)`` (channels first) → ``(B, D, H)``.

        Args:
            x: Input sequence, channels first.
            block: Applies one residual block to its input (``forward`` passes the FiLM condition;
                :class:`~softact.policy.fast_sampler.FastSampler` passes tabulated FiLM values).
                Blocks are visited in the order of :func:`~softact.policy.fast_sampler.residual_blocks`.
        """
        skips = []
        for res1, res2, downsample in self.down:
            x = block(res2, block(res1, x))
            skips.append(x)
            x = downsample(x)
        for res in self.mid:
            x = block(res, x)
        for res1, res2, upsample in self.up:
            x = torch.cat([x, skips.pop()], dim=1)
            x = upsample(block(res2, block(res1, x)))
        return self.final(x)
