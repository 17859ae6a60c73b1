"""The fused Triton sampler equals the GEMM-layout FastSampler (Triton's interpreter on CPU, the GPU where present)."""

from __future__ import annotations

import pytest
import torch
from torch import nn

from softact.errors import InputError
from softact.policy.config import DiffusionPolicyConfig
from softact.policy.fast_sampler import FastSampler
from softact.policy.model import make_inference_scheduler
from softact.policy.sampling import UnrolledSampler
from softact.policy.gemm_unet import GemmConv, GemmResidualBlock, GemmUpsample
from softact.policy.triton_unet import TritonSampler, _Planner, triton_available
from softact.policy.unet import ConditionalResidualBlock1D, ConditionalUnet1D

pytestmark = pytest.mark.skipif(not triton_available(), reason="needs the 'triton' package")


def _unet_and_sampler(kind: str, steps: int, *, down_dims: tuple[int, ...] = (16, 32, 32), n_groups: int = 4,
                      horizon: int = 8, device: str = "cpu", kernel_size: int = 5, prediction_type: str = "epsilon",
                      clip: bool = True) -> tuple[ConditionalUnet1D, UnrolledSampler]:
    torch.manual_seed(0)
    cfg = DiffusionPolicyConfig(horizon=horizon, n_obs_steps=2, n_action_steps=4, diffusion_step_embed_dim=16, down_dims=down_dims,
                                n_groups=n_groups, kernel_size=kernel_size, num_train_timesteps=20, prediction_type=prediction_type,
                                clip_sample=clip)
    unet = ConditionalUnet1D(3, 6, diffusion_step_embed_dim=16, down_dims=down_dims, kernel_size=kernel_size, n_groups=n_groups)
    with torch.no_grad():  # non-trivial norms, FiLM and biases
        for p in unet.parameters():
            p.add_(0.05 * torch.randn_like(p))
    sampler = UnrolledSampler(make_inference_scheduler(cfg, kind, steps), cfg.prediction_type, cfg.clip_sample, cfg.clip_sample_range)
    return unet.to(device).eval(), sampler


def _compare(kind: str, steps: int, device: str, target_programs: int, batch: int = 2, horizon: int = 8,
             noise_contiguous: bool = True, **unet_kw: object) -> TritonSampler:
    unet, sampler = _unet_and_sampler(kind, steps, horizon=horizon, device=device, **unet_kw)  # type: ignore[arg-type]
    ref = FastSampler(unet, sampler, dtype=torch.float32, layout="gemm")
    fused = TritonSampler(unet, sampler, dtype=torch.float32, target_programs=target_programs)
    gen = torch.Generator().manual_seed(7)
    x = torch.randn((batch, horizon, 3), generator=gen).to(device)
    cond = torch.randn((batch, 6), generator=gen).to(device)
    noise = torch.randn((steps, batch, horizon, 3), generator=gen).to(device)
    if not noise_contiguous:
        noise = noise.transpose(0, 1).contiguous().transpose(0, 1)  # same values, batch-major memory
    want = ref.sample(cond, x.clone(), step_noise=noise)
    got = fused.sample(cond, x.clone(), step_noise=noise)
    torch.testing.assert_close(got, want, rtol=1e-4, atol=1e-4)
    assert float(want.std()) > 0.1  # not a trivially small output
    return fused


def test_triton_sampler_equals_the_unet_itself(device: str) -> None:
    """DDIM through the fused kernels equals UnrolledSampler.sample on the unmodified ConditionalUnet1D (no shared tables)."""
    unet, sampler = _unet_and_sampler("ddim", 3, device=device)
    gen = torch.Generator().manual_seed(9)
    x = torch.randn((2, 8, 3), generator=gen).to(device)
    cond = torch.randn((2, 6), generator=gen).to(device)
    with torch.no_grad():
        want = sampler.sample(unet, cond, x.clone())
    got = TritonSampler(unet, sampler, dtype=torch.float32).sample(cond, x.clone())
    torch.testing.assert_close(got, want, rtol=1e-4, atol=1e-4)
    assert float(want.std()) > 0.1


@pytest.mark.parametrize(("kind", "steps"), [("ddpm", 2), ("ddim", 2)])
def test_triton_sampler_equals_fast_sampler(kind: str, steps: int, device: str) -> None:
    """Same noise: the fused kernels (split-K, in-kernel epilogues, sampler update) give FastSampler's sample."""
    _compare(kind, steps, device, target_programs=4)


@pytest.mark.parametrize(("down_dims", "horizon", "batch", "kernel_size", "prediction", "clip"), [
    ((16, 32, 32, 32), 32, 3, 3, "sample", False),  # four stages, several row tiles, no clipping
    ((16, 32), 16, 2, 5, "epsilon", True),  # two stages
])
def test_triton_sampler_other_unets(down_dims: tuple[int, ...], horizon: int, batch: int, kernel_size: int, prediction: str,
                                    clip: bool, device: str) -> None:
    """DDPM with other stage counts, horizons, kernel sizes, sample prediction, no clipping and non-contiguous noise equals FastSampler."""
    _compare("ddpm", 2, device, target_programs=4, batch=batch, horizon=horizon, noise_contiguous=False, down_dims=down_dims,
             kernel_size=kernel_size, prediction_type=prediction, clip=clip)


@pytest.mark.parametrize("target_programs", [1, 32])
def test_triton_sampler_any_split(target_programs: int, device: str) -> None:
    """The fewest K splits (one or two per tile) and many-way splits give the same sample (batch 1)."""
    fused = _compare("ddim", 2, device, target_programs=target_programs, batch=1)
    splits = [ln.grid[1] for ln in fused._plan(1, 8)[0]]
    if target_programs == 1:  # K blocks are the largest power of two <= K, so K = 80 still splits in two
        assert 1 in splits and max(splits) <= 2
    else:
        assert max(splits) >= 4


def test_triton_sampler_is_reused_per_batch_size(device: str) -> None:
    """Another batch size plans new buffers (rows independent of the batch); repeating a size reuses them and agrees."""
    unet, sampler = _unet_and_sampler("ddim", 1, device=device)
    fused = TritonSampler(unet, sampler, dtype=torch.float32)
    gen = torch.Generator().manual_seed(8)
    x, cond = torch.randn((1, 8, 3), generator=gen).to(device), torch.randn((1, 6), generator=gen).to(device)
    first = fused.sample(cond, x)
    x2, cond2 = torch.randn((1, 8, 3), generator=gen).to(device), torch.randn((1, 6), generator=gen).to(device)
    pair = fused.sample(torch.cat([cond2, cond]), torch.cat([x2, x]))  # row 1 is the batch-1 problem, row 0 another
    torch.testing.assert_close(pair[1], first[0], rtol=1e-5, atol=1e-5)
    again = fused.sample(cond, x)
    work = fused._plans[(1, 8)][1]["x"]
    assert again.data_ptr() != work.data_ptr()  # a copy: the next call overwrites the working buffer
    fused.sample(cond2, x2)
    torch.testing.assert_close(again, first, rtol=1e-5, atol=1e-6)  # ... and not the returned one
    torch.testing.assert_close(again, first, rtol=1e-5, atol=1e-6)
    assert len(fused._plans) == 2


def test_policy_model_samples_through_triton(device: str) -> None:
    """DiffusionModel.set_sampler(fast=True, layout='triton') samples what the GEMM-layout fast sampler samples."""
    from softact.policy.model import DiffusionModel

    torch.manual_seed(0)
    cfg = DiffusionPolicyConfig(horizon=8, n_obs_steps=2, n_action_steps=4, diffusion_step_embed_dim=16, down_dims=(16, 32, 32),
                                n_groups=4, kernel_size=5, num_train_timesteps=20, inference_scheduler="ddim", num_inference_steps=2)
    model = DiffusionModel(cfg, obs_dim=3, action_dim=3).to(device).eval()
    obs = torch.randn(1, 2, 3, device=device)
    model.set_sampler("ddim", 2, fast=True, layout="gemm", dtype=torch.float32, cuda_graph=False)
    want = model.conditional_sample(obs, generator=torch.Generator(device=device).manual_seed(1))
    model.set_sampler("ddim", 2, fast=True, layout="triton", dtype=torch.float32, cuda_graph=False)
    got = model.conditional_sample(obs, generator=torch.Generator(device=device).manual_seed(1))
    torch.testing.assert_close(got, want, rtol=1e-4, atol=1e-4)


def test_triton_sampler_rejects_unsupported_shapes(device: str) -> None:
    """A horizon that is not a power of two, non-power-of-two group sizes, bad options and shapes raise InputError."""
    unet, sampler = _unet_and_sampler("ddim", 2, horizon=12, device=device)
    fused = TritonSampler(unet, sampler, dtype=torch.float32)
    with pytest.raises(InputError, match="power of two"):
        fused.sample(torch.zeros(1, 6, device=device), torch.zeros(1, 12, 3, device=device))
    with pytest.raises(InputError, match=r"x: expected shape \(B, H, 3\)"):
        fused.sample(torch.zeros(1, 6, device=device), torch.zeros(1, 8, 4, device=device))
    with pytest.raises(InputError, match="cond: expected shape"):
        fused.sample(torch.zeros(2, 6, device=device), torch.zeros(1, 8, 3, device=device))
    if device == "cpu":
        with pytest.raises(InputError, match="x: expected a tensor on the sampler's device"):
            fused.sample(torch.zeros(1, 6), torch.zeros(1, 8, 3, dtype=torch.float32, device="meta"))
    else:
        with pytest.raises(InputError, match="x: expected a tensor on the sampler's device"):
            fused.sample(torch.zeros(1, 6, device=device), torch.zeros(1, 8, 3))
    unet, sampler = _unet_and_sampler("ddim", 2, down_dims=(24, 48, 48), n_groups=4, device=device)
    with pytest.raises(InputError, match="group size 6"):  # when the sampler is built, not at the first sample
        TritonSampler(unet, sampler, dtype=torch.float32)
    unet, sampler = _unet_and_sampler("ddim", 2, down_dims=(8, 16, 16), n_groups=4, device=device)
    with pytest.raises(InputError, match="not a multiple of the 16-column tile"):
        TritonSampler(unet, sampler, dtype=torch.float32)
    unet, sampler = _unet_and_sampler("ddim", 2, device=device)
    with pytest.raises(InputError, match="dtype: expected"):
        TritonSampler(unet, sampler, dtype=torch.float64)
    with pytest.raises(InputError, match="max_tile"):
        TritonSampler(unet, sampler, dtype=torch.float32, max_tile=1000)
    with pytest.raises(InputError, match="num_warps"):
        TritonSampler(unet, sampler, dtype=torch.float32, num_warps=3)
    if not _CUDA:
        with pytest.raises(InputError, match="bfloat16"):
            TritonSampler(unet, sampler, dtype=torch.bfloat16)


_CUDA = torch.cuda.is_available()
_LAYERS = [("residual", 42, 256, 16), ("residual", 256, 256, 16), ("down", 256, 256, 16), ("up", 512, 512, 4)]
if _CUDA:  # the wider layers too (slow in the interpreter)
    _LAYERS += [("residual", 512, 1024, 4), ("residual", 1024, 1024, 4), ("residual", 2048, 512, 4)]


@pytest.mark.parametrize(("kind", "cin", "cout", "t"), _LAYERS)
@pytest.mark.parametrize(("warps", "target"), [(4, 1), (4, 264), (8, 264)] if _CUDA else [(4, 4)])
def test_triton_layer_equals_gemm_layer(kind: str, cin: int, cout: int, t: int, warps: int, target: int) -> None:
    """Paper-size layers (bf16 on CUDA, float32 in the interpreter) equal the GEMM-layout modules, for any split and warps."""
    device, dtype = ("cuda", torch.bfloat16) if _CUDA else ("cpu", torch.float32)
    unet, sampler = _unet_and_sampler("ddim", 2, device=device)
    ts = TritonSampler(unet, sampler, dtype=dtype, target_programs=target, num_warps=warps)
    torch.manual_seed(1)
    batch = 2
    pl = _Planner(ts, batch, t)
    film, sf = torch.randn(batch, 2 * cout, device=device), torch.randn(2 * cout, device=device)
    pl.bufs["g"] = pl.alloc(batch, 2 * cout)
    pl.bufs["g"].copy_(film - sf)
    x = torch.randn(batch * t, cin, device=device)
    xb = x.view(batch, t, cin).to(dtype)
    with torch.no_grad():
        if kind == "residual":
            blk = ConditionalResidualBlock1D(cin, cout, 4, 5, 8)
            for p in blk.parameters():
                p.data.add_(0.1 * torch.randn_like(p))
            layer = GemmResidualBlock(blk, dtype).to(device)
            out = pl.residual(layer, x, t)
            ref = layer(xb, film)
        elif kind == "down":
            layer = GemmConv(nn.Conv1d(cin, cout, 3, stride=2, padding=1), dtype).to(device)
            out, _ = pl.conv(layer, x, t)
            ref = layer(xb)
        else:
            layer = GemmUpsample(nn.ConvTranspose1d(cin, cout, 4, stride=2, padding=1), dtype).to(device)
            out, _ = pl.upsample(layer, x, t)
            ref = layer(xb)
        launches, _ = pl.finish()
        for ln in launches:
            ts.launch(ln, sf, ts.fast.coef[0], None)
    ref = ref.float().reshape(out.shape)
    tol = (0.02 * float(ref.abs().max()) + 1e-2) if _CUDA else 1e-4
    assert float((out - ref).abs().max()) < tol


def _paper_unet(kind: str, steps: int) -> tuple[ConditionalUnet1D, UnrolledSampler]:
    torch.manual_seed(0)
    cfg = DiffusionPolicyConfig(horizon=16, n_obs_steps=2, n_action_steps=8, num_train_timesteps=100)
    unet = ConditionalUnet1D(42, 2 * 69, diffusion_step_embed_dim=256, down_dims=(256, 512, 1024)).cuda().eval()
    with torch.no_grad():
        for mod in unet.modules():
            if isinstance(mod, nn.GroupNorm):
                mod.weight.add_(0.1 * torch.randn_like(mod.weight))
                mod.bias.add_(0.1 * torch.randn_like(mod.bias))
    sampler = UnrolledSampler(make_inference_scheduler(cfg, kind, steps), cfg.prediction_type, cfg.clip_sample, cfg.clip_sample_range)
    return unet, sampler


@pytest.mark.gpu
@pytest.mark.skipif(not _CUDA, reason="needs CUDA")
def test_triton_sampler_bf16_graph_paper_size() -> None:
    """Paper-size UNet, bf16 weights: eager launches and the CUDA-graph replay stay near float32 GEMM sampling."""
    from softact.policy.fast_sampler import CudaGraphSampler

    unet, sampler = _paper_unet("ddim", 10)
    fused = TritonSampler(unet, sampler, dtype=torch.bfloat16)
    ref = FastSampler(unet, sampler, dtype=torch.float32, layout="gemm")
    x = torch.randn(1, 16, 42, device="cuda")
    cond = torch.randn(1, 2 * 69, device="cuda")
    eager = fused.sample(cond, x).clone()
    replay = CudaGraphSampler(fused, 1, 16)(cond, x).clone()
    want = ref.sample(cond, x)
    # bf16 rounding through 10 steps of this untrained net moves the output by ~0.03-0.05 (a 1e-3 change of x: 0.03)
    assert float((eager - want).abs().max()) < 0.1
    assert float((replay - want).abs().max()) < 0.1


@pytest.mark.gpu
@pytest.mark.skipif(not _CUDA, reason="needs CUDA")
@pytest.mark.parametrize("warps", [4, 8])
def test_triton_launches_repeat(warps: int) -> None:
    """Every launch of a paper-size bf16 step, repeated 30 times on the same inputs, gives the same output (to float32 sum order)."""
    unet, sampler = _paper_unet("ddim", 10)
    fused = TritonSampler(unet, sampler, dtype=torch.bfloat16, num_warps=warps)
    x, cond = torch.randn(1, 16, 42, device="cuda"), torch.randn(1, 2 * 69, device="cuda")
    fused.sample(cond, x)
    launches, bufs = fused._plan(1, 16)
    bufs["x"].copy_(x.reshape(16, 42))
    for j, ln in enumerate(launches[:-1]):  # the last one updates the sample in place
        fused.launch(ln, fused.step_film[0], fused.fast.coef[0], None)
        outs = [ln.args["out_ptr"], ln.args["out2_ptr"]]
        first = [o.clone() for o in outs]
        for _ in range(30):
            fused.launch(ln, fused.step_film[0], fused.fast.coef[0], None)
            dev = max(float((a - b).abs().max()) for a, b in zip(first, outs))
            assert dev < 1e-3, f"launch {j} (grid {ln.grid}, KS {ln.args['KS']}, BN {ln.args['BN']}): outputs differ by {dev:.3g}"
