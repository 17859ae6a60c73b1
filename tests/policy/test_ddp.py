"""DistributedDataParallel code path on the CPU: gloo backend, 2 processes."""

from __future__ import annotations

import os
import socket
from pathlib import Path

import torch
import torch.multiprocessing as mp

from softact.policy import DiffusionPolicy
from softact.policy.train import build_policy, train

from .helpers import episodes, tiny_run

BATCH = 8


def _batch(policy: DiffusionPolicy, ds: object) -> tuple[torch.Tensor, ...]:
    g = torch.Generator().manual_seed(3)
    rows = torch.randperm(len(ds), generator=g)[:BATCH].numpy()  # type: ignore[arg-type]
    obs, act = ds.window(rows)  # type: ignore[attr-defined]
    noise = torch.randn(BATCH, policy.config.horizon, policy.action_dim, generator=g)
    steps = torch.randint(0, policy.config.num_train_timesteps, (BATCH,), generator=g)
    return torch.as_tensor(obs), torch.as_tensor(act), noise, steps


def _worker(rank: int, port: int, out: str) -> None:
    os.environ.update(RANK=str(rank), LOCAL_RANK=str(rank), WORLD_SIZE="2", MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port))
    torch.set_num_threads(1)
    import torch.distributed as dist
    from torch.nn.parallel import DistributedDataParallel

    from softact.policy.train import init_distributed

    info = init_distributed("cpu", backend="gloo")
    torch.manual_seed(0)
    policy, ds = build_policy(tiny_run(), episodes(3), {})
    ddp = DistributedDataParallel(policy)
    obs, act, noise, steps = _batch(policy, ds)
    half = slice(rank * BATCH // 2, (rank + 1) * BATCH // 2)
    ddp(obs[half], act[half], noise=noise[half], timesteps=steps[half]).backward()
    if info.rank == 0:
        torch.save({k: p.grad.clone() for k, p in policy.model.named_parameters()}, Path(out) / "ddp_grad.pt")
    train(tiny_run(epochs=2), episodes(3), Path(out) / "ddp_run", progress=False)
    dist.destroy_process_group()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_ddp_gloo_two_processes_match_single_process(tmp_path: Path) -> None:
    """2-process DDP: averaged gradient and a short train() run equal the one-process full-batch ones."""
    mp.spawn(_worker, args=(_free_port(), str(tmp_path)), nprocs=2, join=True)
    torch.manual_seed(0)
    policy, ds = build_policy(tiny_run(), episodes(3), {})
    obs, act, noise, steps = _batch(policy, ds)
    policy(obs, act, noise=noise, timesteps=steps).backward()
    ddp_grad = torch.load(tmp_path / "ddp_grad.pt", weights_only=True)
    for k, p in policy.model.named_parameters():
        torch.testing.assert_close(ddp_grad[k], p.grad, rtol=1e-4, atol=1e-6)
    single = train(tiny_run(epochs=2), episodes(3), tmp_path / "single", progress=False)
    import json

    ddp_metrics = json.loads((tmp_path / "ddp_run" / "metrics.json").read_text())
    assert ddp_metrics["world_size"] == 2 and ddp_metrics["steps"] == single.steps
    torch.testing.assert_close(torch.tensor(ddp_metrics["train_loss_per_epoch"]), torch.tensor(single.train_loss), rtol=1e-4, atol=1e-6)
    a = DiffusionPolicy.from_pretrained(tmp_path / "ddp_run").model.state_dict()
    b = DiffusionPolicy.from_pretrained(tmp_path / "single").model.state_dict()
    for k in a:
        torch.testing.assert_close(a[k], b[k], rtol=1e-4, atol=1e-5)
