"""Diffusion-policy speed: training samples/s at batch 256 and action-generation latency at batch 1.

Prints a table (median of repeats, device named) and writes the numbers as JSON (``--out``).
Variants of batch-1 action generation (H = 16 steps of Da = 42 actions from To = 2 observations
of Do = 65, the 3-finger spine hand's layout):

- ``diffusers eager``: :meth:`DiffusionModel.conditional_sample` (``scheduler.step`` per step); the baseline.
- ``unrolled eager``: :class:`softact.policy.sampling.UnrolledSampler` (same arithmetic, precomputed coefficients).
- ``unrolled CUDA graph`` (CUDA only): the whole denoising loop captured once and replayed.
- ``unrolled torch.compile`` (``--compile``): the UNet compiled (mode ``max-autotune-no-cudagraphs`` off GPU).

Ratios are against ``diffusers eager`` of the same sampler in the same process.

Usage:
    python benchmarks/bench_policy.py --device cpu --train-repeats 3
    python benchmarks/bench_policy.py --device cuda --out bench_policy_cuda.json
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import torch


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def timeit(fn: Callable[[], object], device: torch.device, repeats: int, warmup: int = 2) -> list[float]:
    """Wall-clock seconds of ``repeats`` calls (after ``warmup`` calls), synchronising the device."""
    for _ in range(warmup):
        fn()
    _sync(device)
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        _sync(device)
        out.append(time.perf_counter() - t0)
    return out


def build(device: torch.device, down_dims: tuple[int, ...], embed: int, obs_dim: int, action_dim: int) -> tuple[object, object]:
    """A policy config and its DiffusionModel on ``device``."""
    from softact.policy.config import DiffusionPolicyConfig
    from softact.policy.model import DiffusionModel

    cfg = DiffusionPolicyConfig(down_dims=down_dims, diffusion_step_embed_dim=embed)
    torch.manual_seed(0)
    return cfg, DiffusionModel(cfg, obs_dim, action_dim).to(device)


def bench_training(model: object, device: torch.device, batch: int, repeats: int, obs_dim: int, action_dim: int) -> dict[str, float]:
    """One optimiser step = loss, backward, clip, AdamW, EMA; samples/s from the median step."""
    from diffusers.training_utils import EMAModel

    params = list(model.parameters())  # type: ignore[attr-defined]
    opt = torch.optim.AdamW(params, lr=1e-4, betas=(0.95, 0.999), weight_decay=1e-6)
    ema = EMAModel(params, decay=0.999, use_ema_warmup=True, power=0.75)
    obs = torch.randn(batch, 2, obs_dim, device=device)
    act = torch.randn(batch, 16, action_dim, device=device).clamp(-1, 1)

    def step() -> None:
        loss = model.compute_loss(obs, act)  # type: ignore[attr-defined]
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(params, 1.0)
        opt.step()
        ema.step(params)

    times = timeit(step, device, repeats, warmup=2)
    med = statistics.median(times)
    return {"batch": batch, "step_s_median": med, "samples_per_s": batch / med, "repeats": repeats}


def graph_latency(unet: torch.nn.Module, sampler: object, cond: torch.Tensor, shape: tuple[int, ...], device: torch.device,
                  repeats: int, dtype: torch.dtype = torch.float32) -> tuple[float, float | None]:
    """Capture the unrolled loop in one CUDA graph; median replay latency (s) and, for a deterministic
    sampler, the max |graph − eager| of one replay."""
    ts = [torch.tensor(t, device=device) for t in sampler.timesteps]  # type: ignore[attr-defined]
    static_x = torch.randn(shape, device=device, dtype=dtype)
    static_cond = cond.to(dtype).clone()
    stream = torch.cuda.Stream(device)
    stream.wait_stream(torch.cuda.current_stream(device))
    with torch.cuda.stream(stream):
        for _ in range(2):
            sampler.sample(unet, static_cond, static_x, timestep_tensors=ts)  # type: ignore[attr-defined]
    torch.cuda.current_stream(device).wait_stream(stream)
    graph = torch.cuda.CUDAGraph()
    with torch.cuda.graph(graph):
        static_out = sampler.sample(unet, static_cond, static_x, timestep_tensors=ts)  # type: ignore[attr-defined]
    check = None
    if sampler.kind == "ddim":  # type: ignore[attr-defined]
        static_x.copy_(torch.randn(shape, device=device, dtype=dtype))
        graph.replay()
        ref = sampler.sample(unet, static_cond, static_x, timestep_tensors=ts)  # type: ignore[attr-defined]
        check = float((static_out - ref).abs().max())

    def replay() -> None:
        static_x.copy_(torch.randn(shape, device=device, dtype=dtype))
        graph.replay()

    return statistics.median(timeit(replay, device, repeats)), check


def bench_latency(cfg: object, model: object, device: torch.device, repeats: int, obs_dim: int, compile_unet: bool,
                  bf16: bool = False) -> list[dict[str, object]]:
    """Batch-1 action-generation latency of every variant, DDPM-100 and DDIM-10."""
    from softact.policy.model import make_inference_scheduler
    from softact.policy.sampling import UnrolledSampler

    model.eval()  # type: ignore[attr-defined]
    rows: list[dict[str, object]] = []
    obs = torch.randn(1, 2, obs_dim, device=device)
    cond = model.global_cond(obs)  # type: ignore[attr-defined]
    shape = (1, 16, model.action_dim)  # type: ignore[attr-defined]
    unet = model.unet  # type: ignore[attr-defined]
    for kind, steps in (("ddpm", 100), ("ddim", 10)):
        label = f"{kind.upper()}-{steps}"
        model.set_sampler(kind, steps)  # type: ignore[attr-defined]
        sched = make_inference_scheduler(cfg, kind, steps)  # type: ignore[arg-type]
        sampler = UnrolledSampler(sched, "epsilon", True, 1.0)
        ts = [torch.tensor(t, device=device) for t in sampler.timesteps]
        with torch.no_grad():
            base = timeit(lambda: model.conditional_sample(obs), device, repeats)  # type: ignore[attr-defined]
            base_med = statistics.median(base)
            rows.append({"sampler": label, "variant": "diffusers eager", "latency_ms": 1e3 * base_med, "ratio": 1.0})
            unrolled = timeit(lambda: sampler.sample(unet, cond, torch.randn(shape, device=device), timestep_tensors=ts), device, repeats)
            rows.append({"sampler": label, "variant": "unrolled eager", "latency_ms": 1e3 * statistics.median(unrolled),
                         "ratio": base_med / statistics.median(unrolled)})
            if device.type == "cuda":
                g, check = graph_latency(unet, sampler, cond, shape, device, repeats)
                rows.append({"sampler": label, "variant": "unrolled CUDA graph", "latency_ms": 1e3 * g,
                             "ratio": base_med / g, "max_abs_diff_vs_eager": check})
                if bf16:
                    import copy

                    unet16 = copy.deepcopy(unet).to(torch.bfloat16)
                    g16, check16 = graph_latency(unet16, sampler, cond, shape, device, repeats, torch.bfloat16)
                    rows.append({"sampler": label, "variant": "unrolled CUDA graph, bf16 weights", "latency_ms": 1e3 * g16,
                                 "ratio": base_med / g16, "max_abs_diff_vs_eager": check16})
            if compile_unet:
                mode = "reduce-overhead" if device.type == "cuda" else "default"
                cunet = torch.compile(unet, mode=mode, fullgraph=True)
                c = timeit(lambda: sampler.sample(cunet, cond, torch.randn(shape, device=device), timestep_tensors=ts), device, repeats, warmup=3)
                rows.append({"sampler": label, "variant": f"unrolled torch.compile ({mode})", "latency_ms": 1e3 * statistics.median(c),
                             "ratio": base_med / statistics.median(c)})
    return rows


def main() -> None:
    """Parse arguments, run the benchmarks, print the table and write JSON."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--device", default="auto", help="auto, cpu or cuda")
    ap.add_argument("--down-dims", default="256,512,1024", help="UNet widths (default: the paper's)")
    ap.add_argument("--embed", type=int, default=256, help="diffusion step embedding width")
    ap.add_argument("--train-batch", type=int, default=256)
    ap.add_argument("--train-repeats", type=int, default=5)
    ap.add_argument("--latency-repeats", type=int, default=20)
    ap.add_argument("--threads", type=int, default=None, help="torch CPU threads")
    ap.add_argument("--compile", action="store_true", help="also time a torch.compile'd UNet")
    ap.add_argument("--skip-train", action="store_true")
    ap.add_argument("--bf16", action="store_true", help="also time the CUDA graph with bfloat16 weights")
    ap.add_argument("--out", help="write results as JSON here")
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    device = torch.device("cuda" if args.device == "auto" and torch.cuda.is_available() else ("cpu" if args.device == "auto" else args.device))
    if device.type == "cuda":
        torch.backends.cudnn.benchmark = True
        torch.backends.cuda.matmul.allow_tf32 = True  # Hopper tensor cores for fp32 matmuls (cuDNN convs use TF32 by default)
    name = torch.cuda.get_device_name(device) if device.type == "cuda" else f"CPU ({platform.processor() or platform.machine()}, {torch.get_num_threads()} threads)"
    dims = tuple(int(x) for x in args.down_dims.split(","))
    obs_dim, action_dim = 65, 42
    cfg, model = build(device, dims, args.embed, obs_dim, action_dim)
    n_params = sum(p.numel() for p in model.parameters())  # type: ignore[attr-defined]
    result: dict[str, object] = {"device": name, "torch": torch.__version__, "down_dims": dims, "parameters": n_params}
    print(f"device: {name}; torch {torch.__version__}; UNet down_dims={dims}, {n_params / 1e6:.1f} M parameters; Do={obs_dim}, Da={action_dim}, To=2, H=16")
    if not args.skip_train:
        tr = bench_training(model, device, args.train_batch, args.train_repeats, obs_dim, action_dim)
        result["training"] = tr
        print(f"training: batch {tr['batch']}: {1e3 * tr['step_s_median']:.1f} ms/step (median of {tr['repeats']}), {tr['samples_per_s']:.0f} samples/s")
    rows = bench_latency(cfg, model, device, args.latency_repeats, obs_dim, args.compile, args.bf16)
    result["latency"] = rows
    print(f"\n{'sampler':<10} {'variant':<36} {'latency (ms)':>13} {'speed-up':>9}")
    for r in rows:
        extra = f"  (graph vs eager max |Δ| {r['max_abs_diff_vs_eager']:.1e})" if r.get("max_abs_diff_vs_eager") is not None else ""
        print(f"{r['sampler']:<10} {r['variant']:<36} {r['latency_ms']:>13.2f} {r['ratio']:>8.2f}x{extra}")
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
