"""ConditionalUnet1D: shapes, conditioning, errors."""

from __future__ import annotations

import pytest
import torch

from softact.errors import InputError
from softact.policy import ConditionalUnet1D


def _net(**kw: object) -> ConditionalUnet1D:
    torch.manual_seed(0)
    return ConditionalUnet1D(6, 10, diffusion_step_embed_dim=16, down_dims=(16, 32, 64), kernel_size=5, n_groups=8, **kw)


def test_output_shape_matches_input() -> None:
    """(B, H, D) in, (B, H, D) out, for scalar and per-sample steps."""
    net = _net()
    x = torch.randn(3, 16, 6)
    cond = torch.randn(3, 10)
    assert net(x, torch.tensor([0, 5, 9]), cond).shape == (3, 16, 6)
    assert net(x, 7, cond).shape == (3, 16, 6)


def test_global_condition_changes_output_per_sample() -> None:
    """Changing one sample's condition changes only that sample's output."""
    net = _net().eval()
    x = torch.randn(2, 16, 6)
    cond = torch.randn(2, 10)
    y0 = net(x, 3, cond)
    cond2 = cond.clone()
    cond2[1] += 1.0
    y1 = net(x, 3, cond2)
    assert torch.equal(y0[0], y1[0])
    assert (y0[1] - y1[1]).abs().max() > 1e-4


def test_timestep_changes_output() -> None:
    """The diffusion step embedding reaches the output."""
    net = _net().eval()
    x, cond = torch.randn(1, 16, 6), torch.randn(1, 10)
    assert (net(x, 1, cond) - net(x, 50, cond)).abs().max() > 1e-4


def test_full_size_parameter_count() -> None:
    """The paper-size UNet (256, 512, 1024) has the expected ~67 M parameters for Da=42, To*Do=130."""
    with torch.device("meta"):
        net = ConditionalUnet1D(42, 130)
    n = sum(p.numel() for p in net.parameters())
    assert 60e6 < n < 75e6
    # three encoder stages of two residual blocks each, two bottleneck blocks, two decoder stages
    assert len(net.down) == 3 and len(net.mid) == 2 and len(net.up) == 2


def test_bad_inputs_raise_clear_errors() -> None:
    """Wrong action dim, horizon not divisible by 4, or missing condition are named errors."""
    net = _net()
    with pytest.raises(InputError, match="sample"):
        net(torch.randn(1, 16, 5), 0, torch.randn(1, 10))
    with pytest.raises(InputError, match="divisible"):
        net(torch.randn(1, 10, 6), 0, torch.randn(1, 10))
    with pytest.raises(InputError, match="global_cond"):
        net(torch.randn(1, 16, 6), 0, None)
    with pytest.raises(InputError, match="n_groups"):
        ConditionalUnet1D(6, 10, down_dims=(12, 24), n_groups=8)


def test_bfloat16_weights_run_and_stay_close_to_float32() -> None:
    """A bf16 copy (as used by the GPU latency benchmark) runs and agrees with fp32 to bf16 precision."""
    import copy

    net = _net().eval()
    x, cond = torch.randn(2, 16, 6), torch.randn(2, 10)
    with torch.no_grad():
        ref = net(x, 4, cond)
        out = copy.deepcopy(net).to(torch.bfloat16)(x.bfloat16(), 4, cond.bfloat16())
    assert out.dtype == torch.bfloat16
    assert float((out.float() - ref).abs().max()) < 0.1 * float(ref.abs().max())
