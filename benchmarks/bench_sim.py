"""Hand-steps per second of the soft-hand simulator (4-finger hand, 1 ms steps, validated settings).

One *hand-step* is one 1 ms step of one world (a 4-finger hand: soft bodies, spines, couplings,
ground; 5 VBD substeps × 10 iterations; collision once per step; Warp graph capture). For each
world count the script builds the model, captures the step, runs ``--warmup`` steps with random
held actuation, then times ``--repeats`` blocks of ``--steps`` steps and reports the median.
The 1-world row of the same device is the baseline of the ratio column.

Usage::

    python benchmarks/bench_sim.py --device cpu --worlds 1 4
    python benchmarks/bench_sim.py --device cuda:0 --worlds 1 64 1024 4096 --out runs/bench_sim
"""

from __future__ import annotations

import argparse
import logging
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from softact.config import config_to_dict  # noqa: E402
from softact.fileio import write_json_atomic, write_text_atomic  # noqa: E402
from softact.sim.config import HandSimConfig  # noqa: E402

log = logging.getLogger("bench_sim")


def bench(cfg: HandSimConfig, worlds: int, device: str, steps: int, repeats: int, warmup: int, seed: int) -> dict:
    """Build ``worlds`` hands on ``device`` and time stepping; returns one table row."""
    import warp as wp

    from softact.sim.simulator import HandSimBuilder

    t0 = time.perf_counter()
    sim = HandSimBuilder(cfg, num_worlds=worlds).finalize(device=device)
    build_s = time.perf_counter() - t0
    rng = np.random.default_rng(seed)
    lim = cfg.finger.torque_limit
    sim.set_actuation(rng.uniform(-lim, lim, size=(worlds, cfg.num_fingers, cfg.actuation_dim)) * 0.5)
    t0 = time.perf_counter()
    sim.step(warmup)
    wp.synchronize_device(device)
    warm_s = time.perf_counter() - t0
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        sim.step(steps)
        wp.synchronize_device(device)
        times.append(time.perf_counter() - t0)
    med = statistics.median(times)
    finite = sim.is_finite()
    m = sim.model
    return {
        "worlds": worlds,
        "device": str(device),
        "particles": m.particle_count,
        "tets": m.tet_count,
        "bodies": m.body_count,
        "build_s": build_s,
        "warmup_s": warm_s,
        "ms_per_step": 1e3 * med / steps,
        "hand_steps_per_s": worlds * steps / med,
        "realtime_factor": worlds * steps * cfg.solver.dt / med,
        "finite": finite,
        "times_s": times,
    }


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print the table."""
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--device", default="cpu", help="Warp device (cpu, cuda:0)")
    p.add_argument("--worlds", type=int, nargs="+", default=[1, 4], help="world counts to time")
    p.add_argument("--fingers", type=int, default=4, help="fingers per hand (default 4)")
    p.add_argument("--steps", type=int, default=20, help="steps per timed block")
    p.add_argument("--repeats", type=int, default=5, help="timed blocks (median reported)")
    p.add_argument("--warmup", type=int, default=5, help="steps before timing (includes graph capture)")
    p.add_argument("--substeps", type=int, default=None, help="override VBD substeps")
    p.add_argument("--no-graph", action="store_true", help="disable Warp graph capture")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=None, help="folder for results.json and table.md")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    from softact.sim.warp_setup import init_warp

    init_warp()
    import warp as wp

    solver = {"graph_capture": not args.no_graph}
    if args.substeps:
        solver["substeps"] = args.substeps
    from softact.config import config_from_dict

    cfg = config_from_dict(HandSimConfig, {"num_fingers": args.fingers, "solver": solver}, source="bench_sim")
    dev = wp.get_device(args.device)
    dev_name = f"{dev.alias} ({dev.name})" if dev.is_cuda else f"cpu ({platform.processor() or platform.machine()}, {os.cpu_count()} cores)"
    rows = []
    for w in args.worlds:
        row = bench(cfg, w, args.device, args.steps, args.repeats, args.warmup, args.seed)
        log.info("%5d worlds: %.2f ms/step, %.0f hand-steps/s (build %.1f s, warm-up %.1f s)", w, row["ms_per_step"],
                 row["hand_steps_per_s"], row["build_s"], row["warmup_s"])
        sys.stderr.flush()
        rows.append(row)
        if args.out:  # keep partial results if a later, larger run dies or times out
            args.out.mkdir(parents=True, exist_ok=True)
            write_json_atomic(args.out / "results.json", {"device": dev_name, "config": config_to_dict(cfg), "rows": rows})
    base = rows[0]["hand_steps_per_s"]
    lines = [
        f"device: {dev_name}; {args.fingers}-finger hand, dt {cfg.solver.dt * 1e3:g} ms, "
        f"{cfg.solver.substeps} substeps x {cfg.solver.iterations} iterations, graph capture {not args.no_graph}; "
        f"median of {args.repeats} x {args.steps} steps",
        "",
        "| worlds | particles | tets | ms / step | hand-steps/s | x real time | vs first row | finite |",
        "|---:|---:|---:|---:|---:|---:|---:|:---:|",
    ]
    for r in rows:
        lines.append(f"| {r['worlds']} | {r['particles']} | {r['tets']} | {r['ms_per_step']:.2f} | "
                     f"{r['hand_steps_per_s']:.0f} | {r['realtime_factor']:.1f} | {r['hand_steps_per_s'] / base:.1f} | "
                     f"{'yes' if r['finite'] else 'NO'} |")
    table = "\n".join(lines)
    print(table)
    if args.out:
        args.out.mkdir(parents=True, exist_ok=True)
        write_json_atomic(args.out / "results.json", {"device": dev_name, "config": config_to_dict(cfg), "rows": rows})
        write_text_atomic(args.out / "table.md", table + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
