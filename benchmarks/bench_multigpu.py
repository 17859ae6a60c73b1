"""Multi-GPU scaling: DDP diffusion training and world-sharded simulation (issue 8).

For each device count ``n`` in ``--gpus``:

- **Training**: ``torchrun --standalone --nproc_per_node=n -m softact.cli train-diffusion`` on the
  same data with the same *global* batch and step count (each rank takes ``batch / n``), reading
  ``samples_per_s`` and the per-epoch losses from the run's ``metrics.json``. Scaling efficiency
  is ``sps(n) / (n · sps(1))``; the loss curves are compared with the 1-device run (DDP sees the
  same samples as one process with the same global batch, so they should agree to round-off).
- **Simulation**: :class:`softact.sim.sharded.ShardedHandSim` with ``--worlds`` worlds split over
  ``cuda:0 … cuda:n-1``; hand-steps per second over ``--sim-steps`` steps after a warm-up.

The 1-device rows are the baselines of the ratios (same command, same machine). ``--device cpu``
runs the same procedure with gloo processes and CPU shards, as a smoke test on a CPU machine
(its numbers say nothing about GPUs). Writes ``OUT/multigpu.json`` and prints a Markdown table.

Usage::

    python benchmarks/bench_multigpu.py --gpus 1 2 --data policies/spine3-small/episodes --out runs/multigpu
    python benchmarks/bench_multigpu.py --device cpu --gpus 1 2 --steps 4 --batch 8 --worlds 2 --sim-steps 2 \\
        --data policies/spine3-small/episodes --out runs/multigpu-cpu
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from softact.fileio import write_json_atomic  # noqa: E402

log = logging.getLogger("bench_multigpu")


def train_row(n: int, args: argparse.Namespace, out: Path) -> dict:
    """One DDP training run on ``n`` processes; returns its throughput and losses."""
    run_dir = out / f"train_{n}"
    cmd = [
        sys.executable, "-m", "torch.distributed.run", "--standalone", f"--nproc_per_node={n}", "-m", "softact.cli",
        "train-diffusion", "--data", *args.data, "--out", str(run_dir), "--overwrite", "--config", args.config,
        "--set", f"train.batch_size={args.batch}", "--set", f"train.max_steps={args.steps}",
        "--set", f"train.device={'cuda' if args.device == 'cuda' else 'cpu'}", "--set", "augment.copies=0",
        "--set", "train.val_fraction=0.0",
    ]
    env = dict(os.environ, OMP_NUM_THREADS="1")
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True)
    (out / f"train_{n}.log").write_text(proc.stdout + proc.stderr)
    if proc.returncode != 0:
        raise RuntimeError(f"training on {n} device(s) failed (exit {proc.returncode}); see {out / f'train_{n}.log'}")
    metrics = json.loads((run_dir / "metrics.json").read_text())
    return {
        "devices": n, "samples_per_s": metrics["samples_per_s"], "wall_s": time.perf_counter() - t0,
        "steps": metrics["steps"], "loss": metrics["train_loss_per_epoch"], "world_size": metrics["world_size"],
    }


def sim_row(n: int, args: argparse.Namespace) -> dict:
    """Hand-steps/s of ``--worlds`` worlds sharded over ``n`` devices."""
    import warp as wp

    from softact.config import load_config
    from softact.sim.config import HandSimConfig
    from softact.sim.sharded import ShardedHandSim

    cfg = load_config(HandSimConfig, args.sim_config)
    devices = [f"cuda:{i}" for i in range(n)] if args.device == "cuda" else ["cpu"] * n
    sim = ShardedHandSim(cfg, args.worlds, devices)
    rng = np.random.default_rng(0)
    lim = cfg.finger.torque_limit
    sim.set_actuation(rng.uniform(-0.5 * lim, 0.5 * lim, size=(args.worlds, cfg.num_fingers, cfg.actuation_dim)))
    sim.step(args.warmup)  # includes graph capture
    times = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        sim.step(args.sim_steps)
        times.append(time.perf_counter() - t0)
    med = float(np.median(times))
    finite = sim.is_finite()
    del sim
    wp.synchronize()
    return {"devices": n, "worlds": args.worlds, "ms_per_step": 1e3 * med / args.sim_steps,
            "hand_steps_per_s": args.worlds * args.sim_steps / med, "finite": finite}


def main() -> None:
    """Run every row and print the tables."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--gpus", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--device", choices=["cuda", "cpu"], default="cuda")
    ap.add_argument("--data", nargs="+", default=["policies/spine3-small/episodes"])
    ap.add_argument("--config", default="configs/diffusion.yaml")
    ap.add_argument("--batch", type=int, default=256, help="global batch (split across ranks)")
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--sim-config", default="configs/sim.yaml")
    ap.add_argument("--worlds", type=int, default=4096)
    ap.add_argument("--sim-steps", type=int, default=50)
    ap.add_argument("--warmup", type=int, default=5)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--skip-train", action="store_true")
    ap.add_argument("--skip-sim", action="store_true")
    ap.add_argument("--out", default="runs/multigpu")
    args = ap.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(name)s: %(message)s")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.device == "cuda":
        import torch

        have = torch.cuda.device_count()
        if max(args.gpus) > have:
            raise SystemExit(f"--gpus asks for {max(args.gpus)} CUDA devices, this machine has {have}")
        names = [torch.cuda.get_device_name(i) for i in range(have)]
    else:
        names = ["cpu"]
    report: dict = {"devices": names, "args": vars(args), "train": [], "sim": []}
    for n in args.gpus:
        if not args.skip_train:
            report["train"].append(train_row(n, args, out))
            write_json_atomic(out / "multigpu.json", report)
        if not args.skip_sim:
            report["sim"].append(sim_row(n, args))
            write_json_atomic(out / "multigpu.json", report)
    print(f"devices: {', '.join(names)}")
    if report["train"]:
        base = report["train"][0]
        print(f"\ntraining, global batch {args.batch}, {args.steps} steps ({args.config})\n")
        print("| devices | samples/s | speed-up | efficiency | max |Δ loss| vs first row |")
        print("|---:|---:|---:|---:|---:|")
        for r in report["train"]:
            sp = r["samples_per_s"] / base["samples_per_s"]
            k = min(len(r["loss"]), len(base["loss"]))
            dl = float(np.max(np.abs(np.subtract(r["loss"][:k], base["loss"][:k])))) if k else float("nan")
            print(f"| {r['devices']} | {r['samples_per_s']:.0f} | {sp:.2f}× | {sp * base['devices'] / r['devices']:.0%} | {dl:.2e} |")
    if report["sim"]:
        base = report["sim"][0]
        print(f"\nsimulation, {args.worlds} worlds ({args.sim_config})\n")
        print("| devices | ms / step | hand-steps/s | speed-up | finite |")
        print("|---:|---:|---:|---:|---|")
        for r in report["sim"]:
            print(f"| {r['devices']} | {r['ms_per_step']:.2f} | {r['hand_steps_per_s']:.0f} | "
                  f"{r['hand_steps_per_s'] / base['hand_steps_per_s']:.2f}× | {r['finite']} |")


if __name__ == "__main__":
    main()
