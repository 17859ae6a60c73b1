"""The fused inference sampler (FiLM step terms tabulated) equals the plain UNet + unrolled sampler."""

from __future__ import annotations

import pytest
import torch

from softact.errors import InputError
from softact.policy.config import DiffusionPolicyConfig
from softact.policy.fast_sampler import CudaGraphSampler, FastSampler
from softact.policy.model import make_inference_scheduler
from softact.policy.sampling import UnrolledSampler
from softact.policy.unet import ConditionalUnet1D
from .helpers import fast_vs_unrolled


def _setup(kind: str, steps: int, pred: str, cond_dim: int = 6, dtype: torch.dtype = torch.float64) -> tuple[ConditionalUnet1D, UnrolledSampler]:
    torch.manual_seed(0)
    cfg = DiffusionPolicyConfig(horizon=8, n_obs_steps=2, n_action_steps=4, diffusion_step_embed_dim=16, down_dims=(16, 32, 32),
                                n_groups=4, kernel_size=3, num_train_timesteps=20, prediction_type=pred)  # type: ignore[arg-type]
    unet = ConditionalUnet1D(2, cond_dim, diffusion_step_embed_dim=16, down_dims=(16, 32, 32), kernel_size=3, n_groups=4)
    with torch.no_grad():  # non-trivial FiLM and biases (a fresh init leaves some near zero)
        for p in unet.parameters():
            p.add_(0.05 * torch.randn_like(p))
    sampler = UnrolledSampler(make_inference_scheduler(cfg, kind, steps), pred, cfg.clip_sample, cfg.clip_sample_range)
    return unet.to(dtype).eval(), sampler


@pytest.mark.parametrize("cond_dim", [6, 0])
def test_tabulated_film_equals_unet_forward(cond_dim: int) -> None:
    """denoise(x, table[i] + film(cond)) equals unet(x, t_i, cond) at every step (float64)."""
    unet, sampler = _setup("ddpm", 10, "epsilon", cond_dim)
    fast = FastSampler(unet, sampler, dtype=torch.float64)
    gen = torch.Generator().manual_seed(1)
    x = torch.randn((3, 8, 2), generator=gen, dtype=torch.float64)
    cond = torch.randn((3, cond_dim), generator=gen, dtype=torch.float64)
    with torch.no_grad():
        g = fast.film(cond)
        for i, t in enumerate(sampler.timesteps):
            got = fast.denoise(x, fast.step_film[i] + g)
            ref = unet(x, torch.tensor(t), cond if cond_dim else None).float()
            torch.testing.assert_close(got, ref, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize(("kind", "steps", "pred"), [("ddpm", 10, "epsilon"), ("ddpm", 5, "sample"), ("ddim", 4, "epsilon"), ("ddim", 4, "sample")])
def test_fast_sample_equals_unrolled_loop(kind: str, steps: int, pred: str) -> None:
    """Same initial and step noise: FastSampler.sample equals the unrolled loop on the original UNet."""
    unet, sampler = _setup(kind, steps, pred)
    fast = FastSampler(unet, sampler, dtype=torch.float64)
    got, ref = fast_vs_unrolled(fast, unet, sampler, kind, (2, 8, 2), 6, seed=2)
    torch.testing.assert_close(got, ref, rtol=1e-5, atol=1e-5)
    assert got.dtype == torch.float32


def test_ddpm_noise_is_drawn_and_seeded() -> None:
    """Without step_noise DDPM draws it from the generator: same seed same output, other seed differs."""
    unet, sampler = _setup("ddpm", 6, "epsilon", dtype=torch.float32)
    fast = FastSampler(unet, sampler)
    x0, cond = torch.zeros((1, 8, 2)), torch.ones((1, 6))
    a = fast.sample(cond, x0, generator=torch.Generator().manual_seed(3))
    b = fast.sample(cond, x0, generator=torch.Generator().manual_seed(3))
    c = fast.sample(cond, x0, generator=torch.Generator().manual_seed(4))
    torch.testing.assert_close(a, b)
    assert (a - c).abs().max() > 1e-3


def test_bf16_copy_stays_close_and_leaves_the_unet_alone() -> None:
    """A bf16 FastSampler tracks the fp32 one (DDIM, same noise); the source UNet keeps fp32 weights and its FiLM."""
    unet, sampler = _setup("ddim", 4, "epsilon", dtype=torch.float32)
    fp32, bf16 = FastSampler(unet, sampler), FastSampler(unet, sampler, dtype=torch.bfloat16)
    gen = torch.Generator().manual_seed(5)
    x0, cond = torch.randn((2, 8, 2), generator=gen), torch.randn((2, 6), generator=gen)
    diff = (fp32.sample(cond, x0) - bf16.sample(cond, x0)).abs().max()
    assert 0 < diff < 0.05
    assert next(unet.parameters()).dtype == torch.float32
    assert isinstance(unet.down[0][0].film[1], torch.nn.Linear)


def test_bad_shapes_and_cpu_graph_give_clear_errors() -> None:
    """Wrong x / cond / step_noise shapes and a CUDA graph on the CPU raise InputError naming the argument."""
    unet, sampler = _setup("ddpm", 4, "epsilon", dtype=torch.float32)
    fast = FastSampler(unet, sampler)
    with pytest.raises(InputError, match="x: expected"):
        fast.sample(torch.zeros((1, 6)), torch.zeros((1, 6, 2)))
    with pytest.raises(InputError, match="cond: expected"):
        fast.sample(torch.zeros((1, 5)), torch.zeros((1, 8, 2)))
    with pytest.raises(InputError, match="step_noise: expected"):
        fast.sample(torch.zeros((1, 6)), torch.zeros((1, 8, 2)), step_noise=torch.zeros((3, 1, 8, 2)))
    with pytest.raises(InputError, match="cond: expected a tensor on the sampler's device cpu"):
        fast.sample(torch.zeros((1, 6), device="meta"), torch.zeros((1, 8, 2)))
    if not torch.cuda.is_available():
        with pytest.raises(InputError, match="CUDA device"):
            CudaGraphSampler(fast, 1, 8)


@pytest.mark.gpu
def test_cuda_graph_replays_the_eager_result() -> None:
    """On CUDA the captured DDIM loop returns the eager FastSampler output for new inputs."""
    if not torch.cuda.is_available():
        pytest.skip("needs CUDA")
    unet, sampler = _setup("ddim", 4, "epsilon", dtype=torch.float32)
    fast = FastSampler(unet.cuda(), sampler)
    graph = CudaGraphSampler(fast, 2, 8)
    gen = torch.Generator(device="cuda").manual_seed(6)
    x0, cond = torch.randn((2, 8, 2), device="cuda", generator=gen), torch.randn((2, 6), device="cuda", generator=gen)
    torch.testing.assert_close(graph(cond, x0).clone(), fast.sample(cond, x0), rtol=1e-4, atol=1e-4)


def test_model_fast_sampler_matches_and_stays_out_of_the_checkpoint() -> None:
    """DiffusionModel.set_sampler(fast=True): DDIM output equals the diffusers loop; state_dict keys unchanged."""
    from softact.policy.model import DiffusionModel

    torch.manual_seed(0)
    cfg = DiffusionPolicyConfig(horizon=8, n_obs_steps=2, n_action_steps=4, diffusion_step_embed_dim=16, down_dims=(16, 32),
                                n_groups=4, kernel_size=3, num_train_timesteps=20)
    model = DiffusionModel(cfg, obs_dim=3, action_dim=2).eval()
    keys = set(model.state_dict())
    obs = torch.randn(2, 2, 3)
    model.set_sampler("ddim", 5)
    ref = model.conditional_sample(obs, generator=torch.Generator().manual_seed(8))
    model.set_sampler("ddim", 5, fast=True)
    got = model.conditional_sample(obs, generator=torch.Generator().manual_seed(8))
    torch.testing.assert_close(got, ref, rtol=1e-5, atol=1e-5)
    assert set(model.state_dict()) == keys
    with pytest.raises(InputError, match="layout: expected 'conv', 'gemm' or 'triton'"):
        model.set_sampler("ddim", 5, fast=True, layout="triton_unet")
