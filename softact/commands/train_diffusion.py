"""``softact train-diffusion --data … --out DIR``: train a diffusion policy on retargeted episodes."""

from __future__ import annotations

import argparse

EPILOG = """\
useful --set keys (defaults are the built-in ones = configs/diffusion.yaml; a --config file may change them):
  train.epochs=N       passes over the training windows (default 3000)
  train.max_steps=N    stop after N optimiser steps in total, also mid-epoch (default none: run all
                       epochs); the LR schedule still spans train.epochs unless train.schedule_steps is set
  train.batch_size=N   global batch, windows per optimiser step, split across DDP processes (default 256)
  train.device=NAME    auto (CUDA when present, else CPU), cpu, cuda or cuda:N (default auto)
  train.seed=N         seed of the split, initialisation, window order and diffusion noise (default 0)
e.g. a quick smoke run: --set train.max_steps=20 --set train.device=cpu
all keys: DiffusionTrainConfig in softact/policy/config.py, docs/policy.md"""


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``train-diffusion`` subcommand."""
    p = sub.add_parser(
        "train-diffusion", help="train a diffusion policy on softact-retarget/1 files",
        description="Train a ConditionalUnet1D DDPM policy (windows of 16, 2 observation and 8 action steps). "
        "Runs on CUDA when present, else CPU; under torchrun it uses DistributedDataParallel.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--data", nargs="+", required=True, metavar="PATH", help="softact-retarget/1 .npz files or folders of them")
    p.add_argument("--out", required=True, help="run directory, e.g. policies/NAME (the trained policy is written here)")
    p.add_argument("--config", help="YAML with DiffusionTrainConfig values (default: built-in defaults = configs/diffusion.yaml)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override one config field, e.g. --set train.epochs=100 (repeatable)")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--resume", action="store_true", help="continue from OUT/checkpoint (same config)")
    mode.add_argument("--overwrite", action="store_true",
                      help="start a fresh run even if OUT already holds a policy or checkpoint, replacing it "
                           "(without --resume or --overwrite such an OUT is refused)")
    p.add_argument("--threads", type=int, default=None, help="torch CPU threads (default: torch's choice; on a shared CPU, 1 is often fastest)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Train and report where the policy was written."""
    if args.threads is not None:
        import torch

        torch.set_num_threads(max(1, args.threads))
    from softact.policy.cli import run_train

    lines = run_train(data=args.data, out=args.out, config=args.config, overrides=args.overrides, resume=args.resume,
                      overwrite=args.overwrite)
    for line in lines:
        print(line)
    return 0
