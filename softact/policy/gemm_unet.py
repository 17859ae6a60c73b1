"""The UNet's inference pass as matrix products on time-major sequences (low-latency GPU sampling).

At batch 1 the temporal UNet works on sequences of 16, 8 and 4 time steps with 256–1024 channels.
cuDNN's convolution kernels for such shapes take several microseconds each and need layout
changes around them, and GroupNorm, Mish and FiLM add further small kernels: the chain of about
230 dependent kernels, not the weights, bounds one UNet call on an H100/H200
(``docs/performance.md``). :class:`GemmUnet` evaluates the same network with every convolution
written as one matrix product on a time-major ``(B, T, C)`` sequence:

- a kernel-``k`` convolution (any stride, zero padding ``p``) is ``unfold`` of the padded sequence
  into ``(B, T', C·k)`` windows times the weight reshaped to ``(C_out, C·k)``;
- the kernel-4, stride-2 transposed convolution (padding 1) gives output ``2s`` from inputs
  ``s − 1, s`` and output ``2s + 1`` from ``s, s + 1``: one product of the kernel-3 windows
  ``[x_{s−1}, x_s, x_{s+1}]`` with a ``(2 C_out, 3 C)`` weight whose two halves are interleaved;
- GroupNorm (statistics in float32), Mish, the FiLM scale and bias and the residual are
  elementwise or small reductions, which ``torch.compile`` fuses around the matrix products.

The action sequence ``(B, H, D)`` is already time-major, so no transposes are needed. The FiLM
values come precomputed (:class:`~softact.policy.fast_sampler.FastSampler`): ``film (B, F)`` holds
every block's ``[scale, bias]`` in the order of :func:`~softact.policy.fast_sampler.residual_blocks`.
Tested equal to :class:`~softact.policy.unet.ConditionalUnet1D` and to ``torch.nn.Conv1d`` /
``ConvTranspose1d`` (``tests/policy/test_gemm_unet.py``).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from softact.errors import InputError
from softact.policy.unet import ConditionalResidualBlock1D, ConditionalUnet1D, Conv1dBlock


class GemmConv(nn.Module):
    """``nn.Conv1d`` (any kernel size and stride, zero padding, no dilation/groups) on ``(B, T, C)``.

    Args:
        conv: The convolution to copy (weights are not shared).
        dtype: Dtype of the copied weight and bias.
    """

    def __init__(self, conv: nn.Conv1d, dtype: torch.dtype) -> None:
        super().__init__()
        if conv.groups != 1 or conv.dilation[0] != 1 or conv.padding_mode != "zeros" or isinstance(conv.padding, str):
            raise InputError(f"GemmConv: supports groups=1, dilation=1, numeric zero padding; got {conv}")
        cout, cin, k = conv.weight.shape
        self.k, self.stride, self.pad = k, conv.stride[0], conv.padding[0]
        w = conv.weight.detach().reshape(cout, cin * k)  # column index ci·k + j matches unfold's (C, k) layout
        self.register_buffer("weight", w.to(dtype).contiguous())
        self.register_buffer("bias", None if conv.bias is None else conv.bias.detach().to(dtype).clone())

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """``x (B, T, Cin)`` → ``(B, T', Cout)``, ``T' = (T + 2p − k) // stride + 1``."""
        if self.k == 1 and self.stride == 1 and self.pad == 0:
            return F.linear(x, self.weight, self.bias)
        return F.linear(self.windows(x), self.weight, self.bias)

    def windows(self, x: torch.Tensor) -> torch.Tensor:
        """The convolution's input windows: ``x (B, T, Cin)`` → ``(B, T', Cin·k)`` (column ``ci·k + j``)."""
        if self.pad:
            x = F.pad(x, (0, 0, self.pad, self.pad))
        cols = x.unfold(1, self.k, self.stride)  # (B, T', C, k)
        return cols.reshape(cols.shape[0], cols.shape[1], -1)


class GemmUpsample(nn.Module):
    """``nn.ConvTranspose1d(C, C_out, 4, stride=2, padding=1)`` on ``(B, T, C)`` → ``(B, 2T, C_out)``.

    Args:
        conv: The transposed convolution to copy.
        dtype: Dtype of the copied weight and bias.
    """

    def __init__(self, conv: nn.ConvTranspose1d, dtype: torch.dtype) -> None:
        super().__init__()
        if (conv.kernel_size[0], conv.stride[0], conv.padding[0], conv.output_padding[0], conv.groups, conv.dilation[0]) != (4, 2, 1, 0, 1, 1):
            raise InputError(f"GemmUpsample: supports ConvTranspose1d(kernel 4, stride 2, padding 1) only; got {conv}")
        w = conv.weight.detach()  # (Cin, Cout, 4): y[o] += x[i] W[:, :, k] where o = 2i − 1 + k
        cin, cout, _ = w.shape
        big = w.new_zeros(2, cout, cin, 3)  # [even/odd output, Cout, Cin, window j (input s − 1 + j)]
        big[0, :, :, 0] = w[:, :, 3].T  # y[2s]   ← x[s−1] W3 + x[s] W1
        big[0, :, :, 1] = w[:, :, 1].T
        big[1, :, :, 1] = w[:, :, 2].T  # y[2s+1] ← x[s] W2 + x[s+1] W0
        big[1, :, :, 2] = w[:, :, 0].T
        self.cout = cout
        self.register_buffer("weight", big.reshape(2 * cout, cin * 3).to(dtype).contiguous())
        b = torch.zeros(cout, dtype=w.dtype) if conv.bias is None else conv.bias.detach()
        self.register_buffer("bias", torch.cat([b, b]).to(dtype))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """``x (B, T, Cin)`` → ``(B, 2T, Cout)``."""
        b, t, _ = x.shape
        cols = F.pad(x, (0, 0, 1, 1)).unfold(1, 3, 1)  # (B, T, C, 3)
        y = F.linear(cols.reshape(b, t, -1), self.weight, self.bias)  # (B, T, [even Cout, odd Cout])
        return y.reshape(b, 2 * t, self.cout)


class GemmConvBlock(nn.Module):
    """:class:`~softact.policy.unet.Conv1dBlock` (conv → GroupNorm → Mish) on ``(B, T, C)``; float32 output."""

    def __init__(self, block: Conv1dBlock, dtype: torch.dtype) -> None:
        super().__init__()
        conv, norm = block[0], block[1]
        self.conv = GemmConv(conv, dtype)
        self.groups, self.eps = norm.num_groups, norm.eps
        self.register_buffer("gamma", norm.weight.detach().float().clone())
        self.register_buffer("beta", norm.bias.detach().float().clone())

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """``x (B, T, Cin)`` → ``Mish(GroupNorm(conv(x)))`` ``(B, T, Cout)`` float32 (statistics in float32)."""
        return self.norm_act(self.conv(x))

    def norm_act(self, y: torch.Tensor) -> torch.Tensor:
        """The block after its convolution: ``Mish(GroupNorm(y))`` for ``y (B, T, Cout)``, float32."""
        y = y.float()
        b, t, c = y.shape
        g = y.view(b, t, self.groups, c // self.groups)
        mean = g.mean(dim=(1, 3), keepdim=True)
        var = (g - mean).square().mean(dim=(1, 3), keepdim=True)
        y = ((g - mean) * torch.rsqrt(var + self.eps)).view(b, t, c) * self.gamma + self.beta
        return F.mish(y)


class GemmResidualBlock(nn.Module):
    """:class:`~softact.policy.unet.ConditionalResidualBlock1D` with its FiLM values given."""

    def __init__(self, blk: ConditionalResidualBlock1D, dtype: torch.dtype) -> None:
        super().__init__()
        self.dtype = dtype
        self.out_channels = blk.out_channels
        self.block1 = GemmConvBlock(blk.block1, dtype)
        self.block2 = GemmConvBlock(blk.block2, dtype)
        self.residual = GemmConv(blk.residual, dtype) if isinstance(blk.residual, nn.Conv1d) else None
        self.fused: GemmConv | None = None
        conv1 = self.block1.conv
        if self.residual is not None and self.residual.k == 1 and conv1.stride == 1 and conv1.pad == conv1.k // 2 and conv1.k % 2:
            # The 1×1 residual reads the centre column of conv1's windows: one product gives both.
            cout, cin = blk.out_channels, self.residual.weight.shape[1]
            res_w = conv1.weight.new_zeros(cout, cin, conv1.k)
            res_w[:, :, conv1.k // 2] = self.residual.weight
            self.fused = conv1
            self.register_buffer("fused_weight", torch.cat([conv1.weight, res_w.reshape(cout, -1)]).contiguous())
            zeros = conv1.weight.new_zeros(cout)
            self.register_buffer("fused_bias", torch.cat([zeros if conv1.bias is None else conv1.bias,
                                                          zeros if self.residual.bias is None else self.residual.bias]))

    def forward(self, x: torch.Tensor, film: torch.Tensor) -> torch.Tensor:
        """``x (B, T, Cin)``, ``film (B, 2 Cout)`` float32 ``[scale, bias]`` → ``(B, T, Cout)`` in ``dtype``."""
        scale, bias = film.unsqueeze(1).chunk(2, dim=-1)
        if self.fused is not None:
            y1, res = F.linear(self.fused.windows(x), self.fused_weight, self.fused_bias).chunk(2, dim=-1)
            y1 = self.block1.norm_act(y1)
        else:
            y1 = self.block1(x)
            res = x if self.residual is None else self.residual(x)
        h = (y1 * scale + bias).to(self.dtype)
        return (self.block2(h) + res.float()).to(self.dtype)


class GemmUnet(nn.Module):
    """Inference copy of a :class:`~softact.policy.unet.ConditionalUnet1D` that runs on matrix products.

    Args:
        unet: The trained UNet (not modified; weights are copied). Its step encoder and FiLM
            layers are not copied: the caller passes each block's FiLM output.
        dtype: Dtype of the weights and of the activations between layers (GroupNorm statistics,
            FiLM and residual sums are float32).

    Shapes:
        ``forward(x (B, H, D), film (B, F)) -> (B, H, D)`` float32, ``F = Σ_blocks 2 C_block``.
    """

    def __init__(self, unet: ConditionalUnet1D, *, dtype: torch.dtype = torch.float32) -> None:
        super().__init__()
        self.dtype = dtype
        self.input_dim = unet.input_dim
        self.down = nn.ModuleList(
            nn.ModuleList([GemmResidualBlock(r1, dtype), GemmResidualBlock(r2, dtype),
                           nn.Identity() if isinstance(ds, nn.Identity) else GemmConv(ds, dtype)])
            for r1, r2, ds in unet.down)
        self.mid = nn.ModuleList(GemmResidualBlock(r, dtype) for r in unet.mid)
        self.up = nn.ModuleList(
            nn.ModuleList([GemmResidualBlock(r1, dtype), GemmResidualBlock(r2, dtype), GemmUpsample(us, dtype)])
            for r1, r2, us in unet.up)
        self.final_block = GemmConvBlock(unet.final[0], dtype)
        self.final_proj = GemmConv(unet.final[1], dtype)
        self.widths = [blk.out_channels for blk in self.blocks()]

    def blocks(self) -> list[GemmResidualBlock]:
        """Residual blocks in the order of the forward pass (that of ``residual_blocks``)."""
        out: list[GemmResidualBlock] = []
        for r1, r2, _ in self.down:
            out += [r1, r2]
        out += list(self.mid)
        for r1, r2, _ in self.up:
            out += [r1, r2]
        return out

    def forward(self, x: torch.Tensor, film: torch.Tensor) -> torch.Tensor:
        """One denoiser evaluation: ``x (B, H, D)``, ``film (B, F)`` float32 → ``(B, H, D)`` float32."""
        if film.ndim != 2 or film.shape[1] != 2 * sum(self.widths):
            raise InputError(f"film: expected shape (B, {2 * sum(self.widths)}), got {tuple(film.shape)}")
        chunks = iter(torch.split(film.float(), [2 * c for c in self.widths], dim=1))
        h = x.to(self.dtype)
        skips = []
        for res1, res2, downsample in self.down:
            h = res2(res1(h, next(chunks)), next(chunks))
            skips.append(h)
            h = downsample(h)
        for res in self.mid:
            h = res(h, next(chunks))
        for res1, res2, upsample in self.up:
            h = torch.cat([h, skips.pop()], dim=-1)
            h = upsample(res2(res1(h, next(chunks)), next(chunks)))
        h = self.final_block(h).to(self.dtype)
        return self.final_proj(h).float()
