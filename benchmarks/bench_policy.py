"""Diffusion-policy speed: training samples/s at batch 256 and action-generation latency at batch 1.

Prints a table (median of repeats, device named) and writes the numbers as JSON (``--out``,
rewritten after every measurement, so a run stopped early keeps what it measured). Action
generation = one batch-1 sequence of H = 16 steps of Da = 42 actions from To = 2 observations of
Do = 69 (the 3-finger spine hand's layout), for DDPM-100 and DDIM-10. Variants:

- ``diffusers eager``: :meth:`DiffusionModel.conditional_sample` (``scheduler.step`` per step),
  fp32 with TF32 off; **the baseline** of every ratio (same sampler, same process).
- ``unrolled eager``: :class:`softact.policy.sampling.UnrolledSampler` (same arithmetic,
  precomputed coefficients), fp32.
- CUDA only, the whole unrolled loop captured once in a CUDA graph and replayed:
  ``graph fp32`` (TF32 off), ``graph TF32`` (TF32 matmuls and cuDNN convolutions),
  ``graph bf16 autocast`` (``torch.autocast`` inside the capture; the sampler arithmetic stays
  fp32), ``graph bf16 weights`` (a bf16 copy of the UNet; its input and output are cast, the
  sampler stays fp32).
- ``--compile``: the UNet compiled by inductor (``--compile-mode``, default ``default``: fused
  GroupNorm, Mish, FiLM and residual kernels; ``max-autotune-no-cudagraphs`` also autotunes the
  1×1 convolutions and FiLM matmuls, the kernel-5 convolutions stay cuDNN either way), the loop
  around it captured in one CUDA graph, TF32 and bf16 weights; on the CPU the compiled UNet is
  timed eagerly.
- ``--whole-loop-compile`` (CUDA, DDIM-10 only): ``torch.compile(mode="max-autotune",
  fullgraph=True)`` of the whole unrolled DDIM-10 loop (bf16 weights): one graph of 10 UNets,
  inductor's own CUDA graphs. DDPM-100 is not compiled whole (100 unrolled UNets).

- ``--triton CONFIGS`` (with ``--fast``, CUDA): :class:`softact.policy.triton_unet.TritonSampler`,
  the step as one fused Triton launch per convolution (split-K weight reads, GroupNorm / Mish /
  FiLM / residual / sampler update in the launch's last program), bf16 weights, in one CUDA graph;
  one row per configuration.
- ``--fast``: :class:`softact.policy.fast_sampler.FastSampler`, the UNet and sampler fused for
  inference (every block's FiLM step term tabulated per diffusion step, the observation term one
  matrix product per sequence, DDPM noise drawn once): eager fp32, and on CUDA in one CUDA graph
  with TF32 / bf16 weights, plus with ``--compile`` its per-step UNet compiled by inductor inside
  the graph. ``--no-plain-graphs`` keeps of the plain-UNet graph variants only ``graph bf16
  weights`` (and skips the plain compiled ones) to save GPU time.

For a deterministic sampler (DDIM) every CUDA variant also reports ``max_abs_diff`` of its
output against the fp32 unrolled eager output for the same noise (normalised action units).

``--warm-cache`` only compiles (no timing): run it once beforehand, e.g. while the GPU is busy
with something else, so that the timed run finds inductor's on-disk caches warm.

Usage:
    python benchmarks/bench_policy.py --device cpu --threads 1 --train-repeats 2 --latency-repeats 3
    python benchmarks/bench_policy.py --device cuda --compile --whole-loop-compile --out bench_policy_cuda.json
"""

from __future__ import annotations

import argparse
import copy
import json
import platform
import statistics
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch

OBS_DIM, ACTION_DIM, N_OBS, HORIZON = 69, 42, 2, 16


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def set_tf32(on: bool) -> None:
    """TF32 for fp32 matmuls and cuDNN convolutions (on Ampere and later)."""
    torch.backends.cuda.matmul.allow_tf32 = on
    torch.backends.cudnn.allow_tf32 = on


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


def build(device: torch.device, down_dims: tuple[int, ...], embed: int) -> tuple[Any, Any]:
    """A policy config and its DiffusionModel on ``device``."""
    from softact.policy.config import DiffusionPolicyConfig
    from softact.policy.model import DiffusionModel

    cfg = DiffusionPolicyConfig(down_dims=down_dims, diffusion_step_embed_dim=embed, n_obs_steps=N_OBS, horizon=HORIZON)
    torch.manual_seed(0)
    return cfg, DiffusionModel(cfg, OBS_DIM, ACTION_DIM).to(device)


def bench_training(model: Any, device: torch.device, batch: int, repeats: int, autocast: bool) -> dict[str, Any]:
    """One optimiser step = loss, backward, clip, AdamW, EMA; samples/s from the median step."""
    from diffusers.training_utils import EMAModel

    model = copy.deepcopy(model).train()
    params = list(model.parameters())
    opt = torch.optim.AdamW(params, lr=1e-4, betas=(0.95, 0.999), weight_decay=1e-6)
    ema = EMAModel(params, decay=0.999, use_ema_warmup=True, power=0.75, foreach=True)  # as softact.policy.train does
    obs = torch.randn(batch, N_OBS, OBS_DIM, device=device)
    act = torch.randn(batch, HORIZON, ACTION_DIM, device=device).clamp(-1, 1)

    def step() -> None:
        with torch.autocast(device.type, dtype=torch.bfloat16, enabled=autocast):
            loss = model.compute_loss(obs, act)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(params, 1.0)
        opt.step()
        ema.step(params)

    med = statistics.median(timeit(step, device, repeats, warmup=2))
    return {"batch": batch, "step_s_median": med, "samples_per_s": batch / med, "repeats": repeats}


class Bf16Unet(torch.nn.Module):
    """A bf16 copy of a UNet behind an fp32 interface (input and condition cast in, output cast out)."""

    def __init__(self, unet: torch.nn.Module) -> None:
        super().__init__()
        self.unet = copy.deepcopy(unet).to(torch.bfloat16)

    def forward(self, x: torch.Tensor, t: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        """fp32 ``x (B, H, D)``, ``cond (B, C)`` → fp32 prediction."""
        return self.unet(x.to(torch.bfloat16), t, cond.to(torch.bfloat16)).float()


class Autocast(torch.nn.Module):
    """Runs a UNet under ``torch.autocast(bfloat16)``; output cast back to fp32."""

    def __init__(self, unet: torch.nn.Module, device_type: str) -> None:
        super().__init__()
        self.unet, self.device_type = unet, device_type

    def forward(self, x: torch.Tensor, t: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        """Same interface as the UNet."""
        with torch.autocast(self.device_type, dtype=torch.bfloat16):
            return self.unet(x, t, cond).float()


def capture_loop(unet: Callable[..., torch.Tensor], sampler: Any, cond: torch.Tensor, noise: torch.Tensor) -> tuple[Callable[[torch.Tensor], torch.Tensor], float]:
    """Capture ``sampler.sample`` (the whole loop) in one CUDA graph.

    Returns:
        ``run(noise) -> output`` (copies the noise in, replays, returns the static output) and the
        seconds spent warming up and capturing (includes any compilation).
    """
    t0 = time.perf_counter()
    device = noise.device
    ts = [torch.tensor(t, device=device) for t in sampler.timesteps]
    static_x, static_cond = noise.clone(), cond.clone()
    stream = torch.cuda.Stream(device)
    stream.wait_stream(torch.cuda.current_stream(device))
    with torch.cuda.stream(stream):
        for _ in range(3):
            sampler.sample(unet, static_cond, static_x, timestep_tensors=ts)
    torch.cuda.current_stream(device).wait_stream(stream)
    graph = torch.cuda.CUDAGraph()
    with torch.cuda.graph(graph):
        static_out = sampler.sample(unet, static_cond, static_x, timestep_tensors=ts)
    torch.cuda.synchronize(device)

    def run(x: torch.Tensor) -> torch.Tensor:
        static_x.copy_(x)
        graph.replay()
        return static_out

    return run, time.perf_counter() - t0


def bench_latency(cfg: Any, model: Any, device: torch.device, repeats: int, *, compile_unet: bool, compile_mode: str,
                  whole_loop: bool, warm_only: bool, report: Callable[[dict[str, Any]], None], fast: bool = False,
                  plain_graphs: bool = True, gemm_modes: tuple[str, ...] = (), conv_fast: bool = True,
                  profile_dir: Path | None = None, profiles: list[dict[str, Any]] | None = None,
                  triton_configs: tuple[str, ...] = ()) -> None:
    """Batch-1 action-generation latency of every variant, DDIM-10 and DDPM-100 (see the module docstring).

    Order: the cheap variants of both samplers first, then the compiled ones, then the whole-loop
    compile, so a run stopped by a time limit loses only the most expensive measurements.
    """
    from softact.policy.model import make_inference_scheduler
    from softact.policy.sampling import UnrolledSampler

    model.eval()
    cuda = device.type == "cuda"
    gen = torch.Generator(device=device).manual_seed(0)
    obs = torch.randn(1, N_OBS, OBS_DIM, device=device, generator=gen)
    cond = model.global_cond(obs)
    shape = (1, HORIZON, ACTION_DIM)
    noise = torch.randn(shape, device=device, generator=gen)
    unet = model.unet
    bf16 = Bf16Unet(unet).eval() if cuda else None
    runs: list[dict[str, Any]] = []
    set_tf32(False)
    for kind, steps in (("ddim", 10), ("ddpm", 100)):
        sampler = UnrolledSampler(make_inference_scheduler(cfg, kind, steps), cfg.prediction_type, cfg.clip_sample, cfg.clip_sample_range)
        ts = [torch.tensor(t, device=device) for t in sampler.timesteps]
        with torch.no_grad():
            ref = sampler.sample(unet, cond, noise.clone(), timestep_tensors=ts) if kind == "ddim" else None
        runs.append({"kind": kind, "steps": steps, "label": f"{kind.upper()}-{steps}", "sampler": sampler, "ts": ts, "ref": ref, "base": None})

    def row(run: dict[str, Any], variant: str, seconds: list[float], out: torch.Tensor | None = None, **extra: Any) -> None:
        med = statistics.median(seconds)
        if run["base"] is None:
            run["base"] = med
        r: dict[str, Any] = {"sampler": run["label"], "variant": variant, "latency_ms": 1e3 * med, "ratio": run["base"] / med, **extra}
        if run["ref"] is not None and out is not None:
            r["max_abs_diff"] = float((out.float() - run["ref"]).abs().max())
        report(r)

    def graph_row(run: dict[str, Any], variant: str, fn: Callable[..., torch.Tensor], tf32: bool) -> None:
        set_tf32(tf32)
        cap, setup = capture_loop(fn, run["sampler"], cond, noise)
        out = cap(noise).clone()
        if not warm_only:
            row(run, variant, timeit(lambda: cap(torch.randn(shape, device=device)), device, repeats), out, setup_s=setup)
        set_tf32(False)

    with torch.no_grad():
        if not warm_only:
            for run in runs:
                sampler, ts = run["sampler"], run["ts"]
                model.set_sampler(run["kind"], run["steps"])
                row(run, "diffusers eager (baseline)", timeit(lambda: model.conditional_sample(obs), device, repeats))
                out = sampler.sample(unet, cond, noise.clone(), timestep_tensors=ts)
                row(run, "unrolled eager", timeit(lambda: sampler.sample(unet, cond, torch.randn(shape, device=device), timestep_tensors=ts),
                                                  device, repeats), out)
                if cuda:
                    plain = (("graph fp32", unet, False), ("graph TF32", unet, True),
                             ("graph bf16 autocast", Autocast(unet, "cuda"), False), ("graph bf16 weights", bf16, False))
                    for variant, fn, tf32 in plain if plain_graphs else plain[-1:]:
                        graph_row(run, variant, fn, tf32)
        if fast:
            for run in runs:
                bench_fast(run, unet, cond, noise, device, repeats, compile_mode=compile_mode if compile_unet else None,
                           warm_only=warm_only, row=row, gemm_modes=gemm_modes if cuda else (), conv_fast=conv_fast,
                           triton_configs=triton_configs if cuda else ())
        if cuda and profile_dir is not None and profiles is not None:
            for run in runs:
                for spec in triton_configs[:1]:
                    p = {"sampler": run["label"], **profile_triton(unet, run["sampler"], cond, noise, spec, profile_dir)}
                    profiles.append(p)
                    print(f"profile {p['sampler']} fused Triton ({spec}): {p['kernels_per_step']:.1f} kernels/step, "
                          f"{p['gpu_us_per_step']:.1f} us GPU time/step", flush=True)
                for mode in gemm_modes:
                    p = {"sampler": run["label"], **profile_gemm(unet, run["sampler"], cond, noise, mode, profile_dir)}
                    profiles.append(p)
                    print(f"profile {p['sampler']} GEMM layout compiled ({mode}): {p['kernels_per_step']:.1f} kernels/step, "
                          f"{p['gpu_us_per_step']:.1f} us GPU time/step", flush=True)
        if compile_unet and plain_graphs:
            mode = compile_mode if cuda else "default"
            t0 = time.perf_counter()
            compiled = {"fp32": torch.compile(unet, mode=mode, fullgraph=True)}
            if cuda:
                compiled["bf16"] = torch.compile(bf16, mode=mode, fullgraph=True)
            for run in runs:
                if cuda:
                    graph_row(run, f"compiled UNet ({mode}) + graph, TF32", compiled["fp32"], True)
                    graph_row(run, f"compiled UNet ({mode}) + graph, bf16 weights", compiled["bf16"], False)
                elif not warm_only:
                    sampler, ts, fn = run["sampler"], run["ts"], compiled["fp32"]
                    out = sampler.sample(fn, cond, noise.clone(), timestep_tensors=ts)
                    row(run, "compiled UNet, eager loop", timeit(lambda: sampler.sample(fn, cond, torch.randn(shape, device=device), timestep_tensors=ts),
                                                                 device, repeats, warmup=3), out)
            print(f"compiled variants done in {time.perf_counter() - t0:.0f} s (compilation included)", flush=True)
        if cuda and whole_loop:
            run = runs[0]  # DDIM-10 only: DDPM-100 would unroll 100 UNets into one graph
            sampler, ts = run["sampler"], run["ts"]
            t0 = time.perf_counter()
            loop = torch.compile(lambda x: sampler.sample(bf16, cond, x, timestep_tensors=ts), mode="max-autotune", fullgraph=True)
            for _ in range(3):
                out = loop(noise.clone()).clone()
            _sync(device)
            setup = time.perf_counter() - t0
            if not warm_only:
                row(run, "torch.compile(max-autotune) whole loop, bf16 weights",
                    timeit(lambda: loop(torch.randn(shape, device=device)), device, repeats, warmup=3), out, setup_s=setup)
    set_tf32(False)


def bench_fast(run: dict[str, Any], unet: torch.nn.Module, cond: torch.Tensor, noise: torch.Tensor, device: torch.device,
               repeats: int, *, compile_mode: str | None, warm_only: bool, row: Callable[..., None],
               gemm_modes: tuple[str, ...] = (), conv_fast: bool = True, triton_configs: tuple[str, ...] = ()) -> None:
    """Variants of :class:`softact.policy.fast_sampler.FastSampler` (FiLM step terms tabulated, one noise draw).

    CPU: eager fp32 (conv and GEMM layouts). CUDA: eager fp32, then the whole loop in one CUDA
    graph with TF32 and with bf16 weights, and with ``compile_mode`` also the per-step UNet
    compiled by inductor inside the graph (bf16 weights, then TF32); then the GEMM layout
    (:class:`softact.policy.gemm_unet.GemmUnet`) in one graph, eager and with its whole step
    (UNet + sampler update) compiled in every mode of ``gemm_modes``, bf16 weights; before those,
    :class:`softact.policy.triton_unet.TritonSampler` (fused Triton kernels) in one graph for every
    configuration of ``triton_configs``.
    """
    from softact.policy.fast_sampler import CudaGraphSampler, FastSampler

    sampler, shape = run["sampler"], tuple(noise.shape)
    layouts = (("conv", "fused FiLM"), ("gemm", "GEMM layout")) if conv_fast else (("gemm", "GEMM layout"),)
    for layout, name in layouts:
        fp32 = FastSampler(unet, sampler, layout=layout)
        out = fp32.sample(cond, noise.clone())
        if not warm_only:
            row(run, f"{name}, eager fp32", timeit(lambda: fp32.sample(cond, torch.randn(shape, device=device)), device, repeats), out)
    if device.type != "cuda":
        return
    variants: list[tuple[str, torch.dtype, bool, str, str | None]] = []
    if conv_fast:
        variants += [("fused FiLM + graph, TF32", torch.float32, True, "conv", None),
                     ("fused FiLM + graph, bf16 weights", torch.bfloat16, False, "conv", None)]
        if compile_mode is not None:
            variants += [(f"fused FiLM, compiled ({compile_mode}) + graph, bf16 weights", torch.bfloat16, False, "conv", compile_mode)]
    for spec in triton_configs:
        bench_triton(run, unet, cond, noise, device, repeats, spec, warm_only=warm_only, row=row)
    variants += [("GEMM layout + graph, bf16 weights", torch.bfloat16, False, "gemm", None)]
    variants += [(f"GEMM layout, compiled step ({m}) + graph, bf16 weights", torch.bfloat16, False, "gemm", m) for m in gemm_modes]
    for variant, dtype, tf32, layout, mode in variants:
        set_tf32(tf32)
        t0 = time.perf_counter()
        fs = FastSampler(unet, sampler, dtype=dtype, layout=layout)
        if mode is not None and layout == "gemm":
            fs.compile(mode)
        elif mode is not None:
            fs.denoise = torch.compile(fs.denoise, mode=mode, fullgraph=True, dynamic=False)  # type: ignore[method-assign]
        graph = CudaGraphSampler(fs, shape[0], shape[1])
        setup = time.perf_counter() - t0
        out = graph(cond, noise).clone()
        if not warm_only:
            row(run, variant, timeit(lambda: graph(cond, torch.randn(shape, device=device)), device, repeats), out, setup_s=setup)
        set_tf32(False)


def parse_triton_config(spec: str) -> dict[str, Any]:
    """``'auto'`` or colon-separated ``key=value`` TritonSampler options → keywords.

    Keys: ``p`` target programs per launch, ``w`` warps, ``pdl`` and ``fence`` (0/1), ``t`` most
    weight elements per program; e.g. ``pdl=0:fence=1``.
    """
    names = {"p": ("target_programs", int), "w": ("num_warps", int), "pdl": ("pdl", lambda v: bool(int(v))),
             "fence": ("fence", lambda v: bool(int(v))), "t": ("max_tile", int)}
    kw: dict[str, Any] = {}
    for part in ([] if spec == "auto" else spec.split(":")):
        key, _, value = part.partition("=")
        if key not in names or not value:
            raise SystemExit(f"--triton: expected 'auto' or key=value pairs joined by ':' with keys {sorted(names)}, got {spec!r}")
        name, conv = names[key]
        try:
            kw[name] = conv(value)
        except ValueError as exc:
            raise SystemExit(f"--triton: {key}={value!r} in {spec!r} is not an integer") from exc
    return kw


def bench_triton(run: dict[str, Any], unet: torch.nn.Module, cond: torch.Tensor, noise: torch.Tensor, device: torch.device,
                 repeats: int, spec: str, *, warm_only: bool, row: Callable[..., None]) -> None:
    """:class:`softact.policy.triton_unet.TritonSampler` (bf16 weights) in one CUDA graph, configuration ``spec``."""
    from triton.compiler.errors import CompilationError
    from triton.runtime.errors import OutOfResources

    from softact.errors import InputError
    from softact.policy.fast_sampler import CudaGraphSampler
    from softact.policy.triton_unet import TritonSampler

    shape = tuple(noise.shape)
    options = parse_triton_config(spec)  # a malformed spec stops the bench (SystemExit), before the try
    t0 = time.perf_counter()
    try:
        ts = TritonSampler(unet, run["sampler"], dtype=torch.bfloat16, **options)
        graph = CudaGraphSampler(ts, shape[0], shape[1])
    except (InputError, CompilationError, OutOfResources, RuntimeError) as exc:
        # a configuration this Triton / driver / card cannot run: record it, go on with the next
        print(f"{run['label']:<9} fused Triton kernels ({spec}): FAILED: {type(exc).__name__}: {exc}", flush=True)
        return
    setup = time.perf_counter() - t0
    out = graph(cond, noise).clone()
    launches = len(ts._plan(shape[0], shape[1])[0])
    if not warm_only:
        row(run, f"fused Triton kernels ({spec}) + graph, bf16 weights", timeit(lambda: graph(cond, torch.randn(shape, device=device)), device, repeats),
            out, setup_s=setup, launches_per_step=launches)


def profile_sampler(sample: Callable[[], object], n_steps: int, table_path: Path) -> dict[str, Any]:
    """Kernels and GPU time per denoising step of ``sample()`` (3 warm-up calls, then one under
    ``torch.profiler``, no graph); writes the kernel table (sorted by GPU time) to ``table_path``."""
    from torch.profiler import ProfilerActivity, profile

    for _ in range(3):
        sample()
    torch.cuda.synchronize()
    with profile(activities=[ProfilerActivity.CUDA]) as prof:
        sample()
        torch.cuda.synchronize()
    events = [e for e in prof.key_averages() if e.device_type.name == "CUDA"]
    table_path.parent.mkdir(parents=True, exist_ok=True)
    table_path.write_text(prof.key_averages().table(sort_by="self_cuda_time_total", row_limit=60) + "\n", encoding="utf-8")
    return {"steps": n_steps, "kernels_per_step": sum(e.count for e in events) / n_steps,
            "gpu_us_per_step": sum(e.self_device_time_total for e in events) / n_steps}


def profile_triton(unet: torch.nn.Module, sampler: Any, cond: torch.Tensor, noise: torch.Tensor, spec: str, out_dir: Path) -> dict[str, Any]:
    """:func:`profile_sampler` of the Triton sampler (bf16 weights); table to ``out_dir/profile_triton_<kind>.txt``."""
    from softact.policy.triton_unet import TritonSampler

    ts = TritonSampler(unet, sampler, dtype=torch.bfloat16, **parse_triton_config(spec))
    return {"mode": f"triton {spec}",
            **profile_sampler(lambda: ts.sample(cond, noise.clone()), len(sampler.steps), out_dir / f"profile_triton_{sampler.kind}.txt")}


def profile_gemm(unet: torch.nn.Module, sampler: Any, cond: torch.Tensor, noise: torch.Tensor, mode: str, out_dir: Path) -> dict[str, Any]:
    """:func:`profile_sampler` of the compiled GEMM-layout sampler (bf16 weights, step compiled in
    ``mode``); table to ``out_dir/profile_gemm_<mode>.txt``."""
    from softact.policy.fast_sampler import FastSampler

    fs = FastSampler(unet, sampler, dtype=torch.bfloat16, layout="gemm").compile(mode)
    return {"mode": mode, **profile_sampler(lambda: fs.sample(cond, noise.clone()), len(sampler.steps), out_dir / f"profile_gemm_{mode}.txt")}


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
    ap.add_argument("--compile", action="store_true", help="also time an inductor-compiled UNet (in a CUDA graph on GPU)")
    ap.add_argument("--compile-mode", default="default",
                    help="torch.compile mode of the UNet on CUDA (default: inductor fusion, no autotuning; "
                         "'max-autotune-no-cudagraphs' autotunes the 1x1 convolutions and FiLM matmuls, ~45 s more per dtype)")
    ap.add_argument("--whole-loop-compile", action="store_true", help="also time torch.compile(max-autotune) of the whole DDIM-10 loop")
    ap.add_argument("--warm-cache", action="store_true", help="only compile (fills inductor's caches), time nothing")
    ap.add_argument("--skip-train", action="store_true")
    ap.add_argument("--fast", action="store_true", help="also time softact.policy.fast_sampler (FiLM tabulated; graphs and --compile on CUDA)")
    ap.add_argument("--no-plain-graphs", action="store_true",
                    help="CUDA: of the plain-UNet graph variants time only 'graph bf16 weights' (saves GPU time)")
    ap.add_argument("--gemm-modes", default="default",
                    help="with --fast on CUDA: comma-separated torch.compile modes for the GEMM-layout step ('' for none)")
    ap.add_argument("--no-conv-fast", action="store_true", help="with --fast: time only the GEMM layout of the fused sampler")
    ap.add_argument("--triton", default="",
                    help="with --fast on CUDA: comma-separated TritonSampler configurations, 'auto' or key=value pairs joined by ':' "
                         "(p target programs per launch, w warps, pdl 0/1, fence 0/1, t max weight elements per program)")
    ap.add_argument("--profile", action="store_true",
                    help="CUDA: profile the compiled GEMM-layout sampler (kernels and GPU time per step) next to --out")
    ap.add_argument("--out", help="write results as JSON here")
    args = ap.parse_args()
    for spec in args.triton.split(","):  # a malformed --triton stops here, not after the other benchmarks
        if spec:
            parse_triton_config(spec)
    if args.threads:
        torch.set_num_threads(args.threads)
    device = torch.device("cuda" if args.device == "auto" and torch.cuda.is_available() else ("cpu" if args.device == "auto" else args.device))
    if device.type == "cuda":
        torch.backends.cudnn.benchmark = True
    # Every FastSampler.compile of every sampler and mode (timing and --profile) is one more dynamo
    # entry for the same step code: keep the default limit of 8 from sending the last ones to eager.
    torch._dynamo.config.recompile_limit = max(torch._dynamo.config.recompile_limit, 64)
    set_tf32(False)
    name = torch.cuda.get_device_name(device) if device.type == "cuda" else f"CPU ({platform.processor() or platform.machine()}, {torch.get_num_threads()} threads)"
    dims = tuple(int(x) for x in args.down_dims.split(","))
    cfg, model = build(device, dims, args.embed)
    n_params = sum(p.numel() for p in model.parameters())
    result: dict[str, Any] = {"device": name, "torch": torch.__version__, "down_dims": dims, "embed": args.embed, "parameters": n_params,
                              "training": [], "latency": [], "profiles": []}

    def save() -> None:
        if args.out:
            Path(args.out).parent.mkdir(parents=True, exist_ok=True)
            tmp = Path(args.out).with_suffix(".tmp")
            tmp.write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
            tmp.replace(args.out)

    print(f"device: {name}; torch {torch.__version__}; UNet down_dims={dims}, {n_params / 1e6:.1f} M parameters; "
          f"Do={OBS_DIM}, Da={ACTION_DIM}, To={N_OBS}, H={HORIZON}", flush=True)
    if not args.skip_train and not args.warm_cache:
        for label, tf32, autocast in (("fp32", False, False), ("TF32", True, False), ("bf16 autocast", False, True)):
            if device.type != "cuda" and label != "fp32":
                continue
            set_tf32(tf32)
            tr = {"precision": label, **bench_training(model, device, args.train_batch, args.train_repeats, autocast)}
            result["training"].append(tr)
            save()
            print(f"training {label}: batch {tr['batch']}: {1e3 * tr['step_s_median']:.1f} ms/step (median of {tr['repeats']}), "
                  f"{tr['samples_per_s']:.0f} samples/s", flush=True)
        set_tf32(False)

    def report(r: dict[str, Any]) -> None:
        result["latency"].append(r)
        save()
        extra = f"  max|Δ| {r['max_abs_diff']:.1e}" if "max_abs_diff" in r else ""
        extra += f"  (setup {r['setup_s']:.1f} s)" if "setup_s" in r else ""
        print(f"{r['sampler']:<9} {r['variant']:<54} {r['latency_ms']:>10.2f} ms {r['ratio']:>7.2f}x{extra}", flush=True)

    bench_latency(cfg, model, device, args.latency_repeats, compile_unet=args.compile, compile_mode=args.compile_mode,
                  whole_loop=args.whole_loop_compile, warm_only=args.warm_cache, report=report, fast=args.fast,
                  plain_graphs=not args.no_plain_graphs, gemm_modes=tuple(m for m in args.gemm_modes.split(",") if m),
                  conv_fast=not args.no_conv_fast, profile_dir=Path(args.out).parent if args.profile and args.out else None,
                  profiles=result["profiles"], triton_configs=tuple(c for c in args.triton.split(",") if c))
    save()


if __name__ == "__main__":
    main()
