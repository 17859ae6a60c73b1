"""The matrix-product UNet equals torch's convolutions and the original ConditionalUnet1D."""

from __future__ import annotations

import pytest
import torch
from torch import nn

from softact.errors import InputError
from softact.policy.config import DiffusionPolicyConfig
from softact.policy.fast_sampler import FastSampler
from softact.policy.gemm_unet import GemmConv, GemmUnet, GemmUpsample
from softact.policy.model import make_inference_scheduler
from softact.policy.sampling import UnrolledSampler
from softact.policy.unet import ConditionalUnet1D
from .helpers import fast_vs_unrolled


@pytest.mark.parametrize(("k", "stride", "pad", "t"), [(5, 1, 2, 16), (3, 2, 1, 16), (3, 2, 1, 8), (1, 1, 0, 4), (3, 1, 1, 5)])
def test_gemm_conv_equals_conv1d(k: int, stride: int, pad: int, t: int) -> None:
    """GemmConv on (B, T, C) equals nn.Conv1d on (B, C, T) for kernel/stride/padding combinations."""
    torch.manual_seed(0)
    conv = nn.Conv1d(6, 7, k, stride=stride, padding=pad).double()
    x = torch.randn(3, 6, t, dtype=torch.float64)
    got = GemmConv(conv, torch.float64)(x.transpose(1, 2))
    torch.testing.assert_close(got, conv(x).transpose(1, 2), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("t", [1, 4, 8])
def test_gemm_upsample_equals_conv_transpose(t: int) -> None:
    """GemmUpsample equals nn.ConvTranspose1d(kernel 4, stride 2, padding 1), including the sequence edges."""
    torch.manual_seed(1)
    conv = nn.ConvTranspose1d(5, 4, 4, stride=2, padding=1).double()
    x = torch.randn(2, 5, t, dtype=torch.float64)
    got = GemmUpsample(conv, torch.float64)(x.transpose(1, 2))
    torch.testing.assert_close(got, conv(x).transpose(1, 2), rtol=1e-12, atol=1e-12)


def test_gemm_rejects_unsupported_layers() -> None:
    """Layers the rewrite does not cover (grouped conv, other transposed-conv shapes) raise InputError."""
    with pytest.raises(InputError, match="groups=1"):
        GemmConv(nn.Conv1d(4, 4, 3, groups=2), torch.float32)
    with pytest.raises(InputError, match="kernel 4, stride 2"):
        GemmUpsample(nn.ConvTranspose1d(4, 4, 3, stride=2, padding=1), torch.float32)


def _unet_and_sampler(kind: str, steps: int) -> tuple[ConditionalUnet1D, UnrolledSampler]:
    torch.manual_seed(0)
    cfg = DiffusionPolicyConfig(horizon=8, n_obs_steps=2, n_action_steps=4, diffusion_step_embed_dim=16, down_dims=(16, 32, 32),
                                n_groups=4, kernel_size=5, num_train_timesteps=20)
    unet = ConditionalUnet1D(3, 6, diffusion_step_embed_dim=16, down_dims=(16, 32, 32), kernel_size=5, n_groups=4)
    with torch.no_grad():  # non-trivial norms, FiLM and biases (a fresh init leaves GroupNorm at identity)
        for p in unet.parameters():
            p.add_(0.05 * torch.randn_like(p))
    sampler = UnrolledSampler(make_inference_scheduler(cfg, kind, steps), cfg.prediction_type, cfg.clip_sample, cfg.clip_sample_range)
    return unet.double().eval(), sampler


def test_gemm_unet_equals_unet_forward() -> None:
    """GemmUnet(x, table[i] + film(cond)) equals unet(x, t_i, cond) at every step (float64 weights)."""
    unet, sampler = _unet_and_sampler("ddpm", 6)
    conv = FastSampler(unet, sampler, dtype=torch.float64)
    gemm = FastSampler(unet, sampler, dtype=torch.float64, layout="gemm")
    assert isinstance(gemm.net, GemmUnet)
    gen = torch.Generator().manual_seed(3)
    x = torch.randn((2, 8, 3), generator=gen, dtype=torch.float64)
    cond = torch.randn((2, 6), generator=gen, dtype=torch.float64)
    with torch.no_grad():
        g = gemm.film(cond)
        for i, t in enumerate(sampler.timesteps):
            ref = unet(x, torch.tensor(t), cond).float()
            torch.testing.assert_close(gemm.denoise(x, gemm.step_film[i] + g), ref, rtol=1e-5, atol=1e-6)
            torch.testing.assert_close(conv.denoise(x, conv.step_film[i] + g), ref, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize(("kind", "steps"), [("ddpm", 6), ("ddim", 3)])
def test_gemm_sampler_equals_unrolled_loop(kind: str, steps: int) -> None:
    """Same noise: the gemm-layout FastSampler (tensor-coefficient step) equals the unrolled loop on the UNet."""
    unet, sampler = _unet_and_sampler(kind, steps)
    fast = FastSampler(unet, sampler, dtype=torch.float64, layout="gemm")
    got, ref = fast_vs_unrolled(fast, unet, sampler, kind, (2, 8, 3), 6, seed=4)
    torch.testing.assert_close(got, ref, rtol=1e-5, atol=1e-5)


def test_gemm_unet_bf16_close_to_fp32() -> None:
    """bf16 weights and activations (float32 norms) stay within bf16 rounding of the float32 network."""
    unet, sampler = _unet_and_sampler("ddim", 3)
    unet = unet.float()
    ref = FastSampler(unet, sampler, layout="gemm")
    bf = FastSampler(unet, sampler, dtype=torch.bfloat16, layout="gemm")
    x = torch.randn(1, 8, 3)
    with torch.no_grad():
        g = ref.film(torch.randn(1, 6))
        a, b = ref.denoise(x, ref.step_film[0] + g), bf.denoise(x, bf.step_film[0] + g)
    assert b.dtype == torch.float32
    assert float((a - b).abs().max()) < 0.05 * float(a.abs().max()) + 1e-3


def test_gemm_unet_rejects_wrong_film_width() -> None:
    """A FiLM vector of the wrong width raises InputError naming the expected shape."""
    unet, _ = _unet_and_sampler("ddim", 3)
    net = GemmUnet(unet.float())
    with pytest.raises(InputError, match="film: expected shape"):
        net(torch.zeros(1, 8, 3), torch.zeros(1, 5))


@pytest.mark.slow
def test_compiled_gemm_step_equals_eager() -> None:
    """FastSampler.compile() (inductor, one graph for all steps) gives the eager gemm-layout sample."""
    unet, sampler = _unet_and_sampler("ddpm", 6)
    unet = unet.float()
    eager = FastSampler(unet, sampler, layout="gemm")
    compiled = FastSampler(unet, sampler, layout="gemm").compile("default")
    gen = torch.Generator().manual_seed(5)
    x0, cond = torch.randn((1, 8, 3), generator=gen), torch.randn((1, 6), generator=gen)
    noise = torch.randn((6, 1, 8, 3), generator=gen)
    with torch.no_grad():
        ref = eager.sample(cond, x0, step_noise=noise)
        got = compiled.sample(cond, x0, step_noise=noise)
    torch.testing.assert_close(got, ref, rtol=1e-4, atol=1e-5)


def test_fused_residual_equals_separate_products() -> None:
    """Blocks whose 1×1 residual is merged into conv1's product equal the two separate products."""
    unet, _ = _unet_and_sampler("ddpm", 2)
    net = GemmUnet(unet, dtype=torch.float64)
    fused = [b for b in net.blocks() if b.fused is not None]
    assert fused, "the test UNet has blocks with a 1x1 residual (channel changes)"
    gen = torch.Generator().manual_seed(5)
    for blk in fused:
        cin = blk.fused_weight.shape[1] // blk.fused.k
        x = torch.randn((2, 8, cin), generator=gen, dtype=torch.float64)
        film = torch.randn((2, 2 * blk.out_channels), generator=gen, dtype=torch.float64)
        with torch.no_grad():
            merged = blk(x, film)
            keep, blk.fused = blk.fused, None
            separate = blk(x, film)
            blk.fused = keep
        torch.testing.assert_close(merged, separate, rtol=1e-12, atol=1e-12)
