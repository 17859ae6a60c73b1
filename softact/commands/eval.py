"""``softact eval --policy DIR``: closed-loop evaluation of a policy (or a baseline) on the hand model."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``eval`` subcommand."""
    p = sub.add_parser(
        "eval", help="evaluate a diffusion policy or a baseline on the soft-hand model",
        description="Receding-horizon rollouts (predict 16, execute 8) against retargeted reference episodes; "
        "reports task success and fingertip RMSE (mean and variance), writes metrics.json and plots.",
    )
    p.add_argument("--policy", help="policy directory (config.json, model.safetensors, normalizer.safetensors)")
    p.add_argument("--data", nargs="+", default=[], metavar="PATH",
                   help="reference softact-retarget/1 files or folders (default: the episodes recorded with the policy)")
    p.add_argument("--task", help="only episodes of this task")
    p.add_argument("--episodes", type=int, default=10, help="number of rollouts (references are cycled), default 10")
    p.add_argument("--out", help="output folder (default: eval/<policy name>[-<baseline>])")
    p.add_argument("--baseline", choices=("replay", "kinematic"),
                   help="evaluate open-loop replay of the retargeted trajectory, or the kinematic retargeting baseline")
    p.add_argument("--sampler", choices=("ddpm", "ddim"), help="override the policy's sampler")
    p.add_argument("--steps", type=int, help="override the number of denoising steps (e.g. 10 with ddim)")
    p.add_argument("--fast-sampler", nargs="?", const="conv", choices=("conv", "gemm", "triton"), default=None,
                   help="sample with softact.policy.fast_sampler (FiLM step terms tabulated; one CUDA graph per batch size "
                        "on a GPU); 'gemm' runs every convolution as one matrix product (softact.policy.gemm_unet); "
                        "'triton' (CUDA) one fused Triton kernel per convolution, bf16 weights (softact.policy.triton_unet)")
    p.add_argument("--seed", type=int, default=0, help="seed of initial-state noise and sampling")
    p.add_argument("--tolerance", type=float, default=0.005, help="success tolerance, m (default 0.005): a finger is on target when it is at most this much "
                        "farther from its contact target than the retargeted trajectory itself was")
    p.add_argument("--hand", choices=("quasi-static", "sim"), default="quasi-static", help="hand model to run on")
    p.add_argument("--device", default="auto", help="torch device for the policy: auto, cpu, cuda")
    p.add_argument("--no-animation", action="store_true", help="skip rollout.gif")
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1: batch-1 sampling is overhead-bound, more threads rarely help)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Evaluate and print the summary."""
    if args.threads is not None:
        import torch

        torch.set_num_threads(max(1, args.threads))
    from softact.policy.cli import run_eval

    lines = run_eval(
        policy_dir=args.policy, data=args.data, task=args.task, episodes=args.episodes, out=args.out, baseline=args.baseline,
        sampler=args.sampler, steps=args.steps, seed=args.seed, hand_kind=args.hand, tolerance=args.tolerance,
        device=args.device, animate=not args.no_animation, fast_sampler=args.fast_sampler,
    )
    for line in lines:
        print(line)
    return 0
