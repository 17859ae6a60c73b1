"""Inference-only denoising loop with the FiLM conditioning precomputed (low-latency action generation).

Every residual block of :class:`~softact.policy.unet.ConditionalUnet1D` computes its FiLM scale
and bias as ``Linear(Mish([e_t, g]))``, with ``e_t`` the step embedding (the output of the step
MLP) and ``g`` the flattened observation window. Mish acts elementwise, so the layer splits
exactly into ``W_e Mish(e_t) + b`` plus ``W_g Mish(g)``:

- the step part depends only on the diffusion step, and a sampler visits a fixed sequence of
  steps: :class:`FastSampler` evaluates it once for every step when it is built, a table of shape
  ``(S, F)`` (``S`` steps, ``F`` = Σ over blocks of 2 × channels);
- the observation part is one matrix product per action sequence, for all blocks at once.

A denoising step then runs only the convolutions, GroupNorm, Mish, the FiLM add and the residuals:
the step MLP and the 12 (for three stages) FiLM linear layers leave the loop. DDPM step noise is
drawn for all steps with one call. :class:`CudaGraphSampler` captures the whole loop once in a
CUDA graph. The arithmetic of the sampler update is :meth:`UnrolledSampler.update`; tests compare
the output with :meth:`UnrolledSampler.sample` on the unmodified UNet (``tests/policy/test_fast_sampler.py``).

Shapes: ``cond (B, C)`` with ``C = To · Do``; action sequences ``(B, H, Da)``; normalised units.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING

import torch
import torch.nn.functional as F
from torch import nn

from softact.errors import InputError
from softact.policy.gemm_unet import GemmUnet
from softact.policy.sampling import Generators, UnrolledSampler, randn_rows
from softact.policy.unet import ConditionalResidualBlock1D, ConditionalUnet1D

if TYPE_CHECKING:
    from softact.policy.triton_unet import TritonSampler


def residual_blocks(unet: ConditionalUnet1D) -> Iterator[ConditionalResidualBlock1D]:
    """The UNet's residual blocks in the order its forward pass uses them."""
    for res1, res2, _ in unet.down:
        yield res1
        yield res2
    yield from unet.mid
    for res1, res2, _ in unet.up:
        yield res1
        yield res2


class FastSampler(nn.Module):
    """A UNet and a sampler fused for inference: FiLM step terms tabulated, one noise draw per sequence.

    Args:
        unet: The trained denoiser (not modified; a copy is kept in ``dtype``).
        sampler: The unrolled DDPM/DDIM steps (fixes the sequence of diffusion steps).
        dtype: Dtype of the UNet's convolutions (default: that of ``unet``); the FiLM tables are
            computed in float32 from the original weights and the sampler arithmetic stays float32.
    """

    def __init__(self, unet: ConditionalUnet1D, sampler: UnrolledSampler, *, dtype: torch.dtype | None = None,
                 layout: str = "conv") -> None:
        super().__init__()
        if layout not in ("conv", "gemm"):
            raise InputError(f"layout: expected 'conv' or 'gemm' (the fused Triton kernels are TritonSampler), got {layout!r}")
        self.layout = layout
        ref_w = unet.step_encoder[1].weight
        self.dtype = dtype or ref_w.dtype
        self.sampler = sampler
        self.global_cond_dim = unet.global_cond_dim
        self.input_dim = unet.input_dim
        self.down_factor = unet.down_factor
        e = unet.step_encoder[-1].out_features
        blocks = list(residual_blocks(unet))
        with torch.no_grad():
            t = torch.tensor(sampler.timesteps, device=ref_w.device)
            step_emb = unet.step_encoder[1:](unet.step_encoder[0](t).to(ref_w.dtype)).float()  # (S, E)
            m_e = F.mish(step_emb)
            tables, cond_w, self.widths = [], [], []
            for blk in blocks:
                lin = blk.film[1]
                w = lin.weight.float()
                tables.append(m_e @ w[:, :e].T + lin.bias.float())  # (S, 2C)
                cond_w.append(w[:, e:])  # (2C, G)
                self.widths.append(blk.out_channels)
        self.register_buffer("step_film", torch.cat(tables, dim=1).contiguous())  # (S, F), float32
        self.register_buffer("cond_weight", torch.cat(cond_w, dim=0).contiguous())  # (F, G), float32
        self.register_buffer("coef", torch.tensor(  # (S, 8) float32: the update's scalars (5, padded to 32-byte rows)
            [[s.sqrt_alpha, s.sqrt_beta, s.coef_x0, s.coef_xt, s.std or 0.0, 0.0, 0.0, 0.0] for s in sampler.steps],
            dtype=torch.float32, device=ref_w.device))
        self.net: nn.Module
        if layout == "gemm":
            self.net = GemmUnet(unet, dtype=self.dtype).to(ref_w.device).eval()
        else:
            net = copy.deepcopy(unet).to(self.dtype).eval()
            for blk in residual_blocks(net):
                blk.film = nn.Identity()  # tabulated above; the copy never calls it
            net.step_encoder = nn.Identity()
            self.net = net
        self._compiled_step: Callable[..., torch.Tensor] | None = None  # set by compile()

    def film(self, cond: torch.Tensor) -> torch.Tensor:
        """Observation part of every block's FiLM output: ``cond (B, G)`` → ``(B, F)`` float32."""
        if self.global_cond_dim == 0:
            return torch.zeros((cond.shape[0], self.step_film.shape[1]), device=cond.device)
        return F.mish(cond.float()) @ self.cond_weight.T

    def denoise(self, x: torch.Tensor, film: torch.Tensor) -> torch.Tensor:
        """One UNet evaluation from its FiLM values: ``x (B, H, D)``, ``film (B, F)`` → ``(B, H, D)`` float32."""
        net = self.net
        if self.layout == "gemm":
            return net(x, film)
        h = x.to(self.dtype).transpose(1, 2)
        film = film.to(self.dtype)
        chunks = iter(torch.split(film, [2 * c for c in self.widths], dim=1))

        def block(blk: ConditionalResidualBlock1D, inp: torch.Tensor) -> torch.Tensor:
            scale, bias = next(chunks).unsqueeze(-1).chunk(2, dim=1)
            y = blk.block2(scale * blk.block1(inp) + bias)
            return y + blk.residual(inp)

        return net.walk(h, block).transpose(1, 2).float()

    def step(self, x: torch.Tensor, step_film: torch.Tensor, g: torch.Tensor, coef: torch.Tensor,
             noise: torch.Tensor | None) -> torch.Tensor:
        """One denoising step with its scalars as tensors (so one compiled graph serves every step).

        Args:
            x: ``(B, H, D)`` current sample, float32.
            step_film: ``(F,)`` the step's row of :attr:`step_film`.
            g: ``(B, F)`` observation part of the FiLM values (:meth:`film`).
            coef: ``(8,)`` the step's row of :attr:`coef`: ``sqrt(ᾱ_t)``, ``sqrt(1 − ᾱ_t)``, the
                clean-sample and current-sample coefficients, the DDPM noise std (0 at the last step),
                then padding.
            noise: ``(B, H, D)`` DDPM step noise; None for DDIM.

        Returns:
            The next sample ``(B, H, D)``, float32 (:meth:`UnrolledSampler.combine`, as ``update`` uses).
        """
        out = self.denoise(x, step_film + g)
        return self.sampler.combine(x, out, coef[0], coef[1], coef[2], coef[3], coef[4], noise)

    def compile(self, mode: str = "default") -> FastSampler:
        """Compile :meth:`step` with ``torch.compile`` (static shapes, one graph for every step); returns self."""
        self._compiled_step = torch.compile(self.step, mode=mode, fullgraph=True, dynamic=False)
        return self

    @torch.no_grad()
    def sample(self, cond: torch.Tensor, x: torch.Tensor, *, step_noise: torch.Tensor | None = None,
               generator: Generators = None) -> torch.Tensor:
        """Denoise the initial noise ``x (B, H, D)`` conditioned on ``cond (B, C)``.

        Args:
            cond: Global condition (the flattened normalised observation window).
            x: Initial Gaussian noise.
            step_noise: ``(S, B, H, D)`` DDPM step noise (ignored by DDIM); drawn from ``generator``
                in one call when None.
            generator: Source of ``step_noise``: one generator, or one per batch row (row ``i`` then
                draws its ``(S, H, D)`` step noise from generator ``i``).

        Returns:
            The denoised sequence ``(B, H, D)``, float32.
        """
        steps = self.sampler.steps
        step_noise = check_sample_inputs(self, cond, x, step_noise, generator)
        g = self.film(cond)
        x = x.float()
        step = self._compiled_step or self.step
        for i in range(len(steps)):
            x = step(x, self.step_film[i], g, self.coef[i], None if step_noise is None else step_noise[i])
        return x


def check_sample_inputs(fast: FastSampler | TritonSampler, cond: torch.Tensor, x: torch.Tensor,
                        step_noise: torch.Tensor | None, generator: Generators) -> torch.Tensor | None:
    """Check a ``sample`` call's inputs against the sampler; returns the DDPM step noise on its device.

    Args:
        fast: The sampler (its ``input_dim``, ``global_cond_dim``, ``down_factor``, ``sampler`` and
            the device of its ``step_film`` table).
        cond: Global condition ``(B, C)``.
        x: Initial noise ``(B, H, D)``, ``H`` divisible by the UNet's down factor.
        step_noise: ``(S, B, H, D)`` DDPM step noise, or None (drawn here from ``generator`` for DDPM).
        generator: Source of the drawn step noise (see :meth:`FastSampler.sample`).

    Returns:
        The step noise as float32 on the sampler's device (None for DDIM without given noise).

    Raises:
        InputError: A shape or device that does not match the sampler, naming the argument.
    """
    device = fast.step_film.device
    if x.ndim != 3 or x.shape[-1] != fast.input_dim or x.shape[1] % fast.down_factor:
        raise InputError(f"x: expected shape (B, H, {fast.input_dim}) with H divisible by {fast.down_factor}, got {tuple(x.shape)}")
    if cond.shape != (x.shape[0], fast.global_cond_dim):
        raise InputError(f"cond: expected shape ({x.shape[0]}, {fast.global_cond_dim}), got {tuple(cond.shape)}")
    for name, t in (("x", x), ("cond", cond)):
        if t.device != device:
            raise InputError(f"{name}: expected a tensor on the sampler's device {device}, got one on {t.device}")
    steps = fast.sampler.steps
    if fast.sampler.kind == "ddpm" and step_noise is None:
        step_noise = randn_rows((len(steps), *x.shape), generator, device=device, dtype=torch.float32, dim=1)
    if step_noise is not None and step_noise.shape != (len(steps), *x.shape):
        raise InputError(f"step_noise: expected shape ({len(steps)}, {', '.join(map(str, x.shape))}), got {tuple(step_noise.shape)}")
    return None if step_noise is None else step_noise.to(device=device, dtype=torch.float32)


class CudaGraphSampler:
    """:meth:`FastSampler.sample` for one batch size, captured once in a CUDA graph and replayed.

    The DDPM step noise is drawn inside the graph (CUDA graphs replay the default generator's
    Philox stream with a fresh offset each time), so every call samples new noise.

    Args:
        fast: The fused sampler (:class:`FastSampler` or :class:`~softact.policy.triton_unet.TritonSampler`), on a CUDA device.
        batch_size: Batch size ``B`` of every call.
        horizon: Sequence length ``H``.
        warmup: Eager calls on a side stream before capture (cuDNN autotuning, compilation).
    """

    def __init__(self, fast: FastSampler | TritonSampler, batch_size: int, horizon: int, *, warmup: int = 3) -> None:
        device = fast.step_film.device
        if device.type != "cuda":
            raise InputError(f"CudaGraphSampler: needs a CUDA device, the sampler is on {device}")
        self.fast = fast
        self.static_cond = torch.zeros((batch_size, fast.global_cond_dim), device=device)
        self.static_x = torch.randn((batch_size, horizon, fast.input_dim), device=device)
        stream = torch.cuda.Stream(device)
        stream.wait_stream(torch.cuda.current_stream(device))
        with torch.cuda.stream(stream):
            for _ in range(warmup):
                fast.sample(self.static_cond, self.static_x)
        torch.cuda.current_stream(device).wait_stream(stream)
        self.graph = torch.cuda.CUDAGraph()
        with torch.cuda.graph(self.graph):
            self.static_out = fast.sample(self.static_cond, self.static_x)
        torch.cuda.synchronize(device)

    def __call__(self, cond: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
        """Copy ``cond (B, C)`` and the initial noise ``x (B, H, D)`` in, replay; returns the graph's output buffer."""
        if cond.shape != self.static_cond.shape or x.shape != self.static_x.shape:
            raise InputError(f"CudaGraphSampler: captured for cond {tuple(self.static_cond.shape)} and x "
                             f"{tuple(self.static_x.shape)}, got {tuple(cond.shape)} and {tuple(x.shape)}")
        self.static_cond.copy_(cond)
        self.static_x.copy_(x)
        self.graph.replay()
        return self.static_out
