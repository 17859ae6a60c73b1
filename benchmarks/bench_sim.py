"""Hand-steps per second of the soft-hand simulator (4-finger hand, 1 ms steps).

One *hand-step* is one 1 ms step of one world (a 4-finger hand: soft bodies, spines, couplings,
ground; collision once per step; Warp graph capture). For each world count the script builds the
model once, then for each solver variant (``--substeps`` × ``--tile-solve``) creates the solver,
captures the step, runs ``--warmup`` steps with random held actuation, and times ``--repeats``
blocks of ``--steps`` steps (median reported). The first row of the run is the baseline of the
ratio column. Rows are written to ``--out`` as they finish, so a run cut short keeps its rows.

Usage::

    python benchmarks/bench_sim.py --device cpu --worlds 1 4
    python benchmarks/bench_sim.py --device cuda:0 --cell 0.008 --substeps 3 --worlds 1 64 1024 4096 --out runs/bench
    python benchmarks/bench_sim.py --device cuda:0 --cell 0.008 --worlds 4096 --substeps 1 2 3 5 --tile-solve on off
"""

from __future__ import annotations

import argparse
import dataclasses
import gc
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


def time_sim(sim, device: str, steps: int, repeats: int, warmup: int, seed: int) -> dict:
    """Time ``sim`` (random held actuation) and return the timing part of a row."""
    import warp as wp

    cfg = sim.config
    rng = np.random.default_rng(seed)
    lim = cfg.finger.torque_limit
    sim.set_actuation(rng.uniform(-lim, lim, size=(sim.num_worlds, cfg.num_fingers, cfg.actuation_dim)) * 0.5)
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
    return {
        "warmup_s": warm_s,
        "ms_per_step": 1e3 * med / steps,
        "hand_steps_per_s": sim.num_worlds * steps / med,
        "realtime_factor": sim.num_worlds * steps * cfg.solver.dt / med,
        "finite": sim.is_finite(),
        "times_s": times,
    }


def run(cfg: HandSimConfig, worlds: list[int], substeps: list[int], tile: list[bool | None], device: str, steps: int,
        repeats: int, warmup: int, seed: int, on_row=None) -> list[dict]:
    """All rows: for each world count one model, for each (substeps, tile solve) one solver."""
    from softact.sim.simulator import HandSim, HandSimBuilder

    rows = []
    for w in worlds:
        t0 = time.perf_counter()
        builder, layout = HandSimBuilder(cfg, num_worlds=w).build()
        model = builder.finalize(device=device)
        del builder
        build_s = time.perf_counter() - t0
        for s in substeps:
            for t in tile:
                vcfg = dataclasses.replace(cfg, solver=dataclasses.replace(cfg.solver, substeps=s, tile_solve=t))
                sim = HandSim(vcfg, model, layout, w)
                row = {"worlds": w, "substeps": s, "iterations": cfg.solver.iterations,
                       "tile_solve": sim.tile_solve,
                       "particles": model.particle_count, "tets": model.tet_count, "bodies": model.body_count,
                       "build_s": build_s}
                row.update(time_sim(sim, device, steps, repeats, warmup, seed))
                log.info("%5d worlds, %d x %d, tile %s: %.2f ms/step, %.0f hand-steps/s (build %.1f s, warm-up %.1f s)",
                         w, s, cfg.solver.iterations, t, row["ms_per_step"], row["hand_steps_per_s"], build_s,
                         row["warmup_s"])
                sys.stderr.flush()
                rows.append(row)
                if on_row is not None:
                    on_row(rows)
                del sim
                gc.collect()
        del model
        gc.collect()
    return rows


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print the table."""
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--device", default="cpu", help="Warp device (cpu, cuda:0)")
    p.add_argument("--worlds", type=int, nargs="+", default=[1, 4], help="world counts to time")
    p.add_argument("--fingers", type=int, default=4, help="fingers per hand (default 4)")
    p.add_argument("--cell", type=float, default=None, help="finger mesh cell, m (default: configs/sim.yaml's)")
    p.add_argument("--mesh", default=None, help="finger mesh file instead of the built-in rounded cylinder")
    p.add_argument("--substeps", type=int, nargs="+", default=None, help="VBD substeps (several: one row each)")
    p.add_argument("--iterations", type=int, default=None, help="VBD iterations per substep")
    p.add_argument("--tile-solve", choices=["auto", "on", "off"], nargs="+", default=["auto"],
                   help="VBD tiled particle solve (auto: on below 100,000 FEM nodes; several: one row each)")
    p.add_argument("--steps", type=int, default=20, help="steps per timed block")
    p.add_argument("--repeats", type=int, default=5, help="timed blocks (median reported)")
    p.add_argument("--warmup", type=int, default=5, help="steps before timing (includes graph capture)")
    p.add_argument("--no-graph", action="store_true", help="disable Warp graph capture")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--label", default="", help="free text written above the table")
    p.add_argument("--out", type=Path, default=None, help="folder for results.json and table.md")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    from softact.sim.warp_setup import init_warp

    init_warp()
    import warp as wp

    from softact.config import config_from_dict

    solver: dict = {"graph_capture": not args.no_graph}
    if args.iterations:
        solver["iterations"] = args.iterations
    finger: dict = {}
    if args.cell:
        finger["cell"] = args.cell
    if args.mesh:
        finger["mesh"] = args.mesh
    cfg = config_from_dict(HandSimConfig, {"num_fingers": args.fingers, "solver": solver, "finger": finger},
                           source="bench_sim")
    substeps = args.substeps or [cfg.solver.substeps]
    tile = [{"auto": None, "on": True, "off": False}[t] for t in args.tile_solve]
    dev = wp.get_device(args.device)
    dev_name = f"{dev.alias} ({dev.name})" if dev.is_cuda else f"cpu ({platform.processor() or platform.machine()}, {os.cpu_count()} cores)"
    meta = {"device": dev_name, "label": args.label, "config": config_to_dict(cfg), "argv": sys.argv[1:]}

    def save(rows: list[dict]) -> None:
        if args.out:  # keep partial results if a later, larger run dies or times out
            args.out.mkdir(parents=True, exist_ok=True)
            write_json_atomic(args.out / "results.json", {**meta, "rows": rows})

    rows = run(cfg, args.worlds, substeps, tile, args.device, args.steps, args.repeats, args.warmup, args.seed, save)
    base = rows[0]["hand_steps_per_s"]
    mesh = cfg.finger.mesh or f"built-in, cell {cfg.finger.cell * 1e3:g} mm"
    lines = [
        f"device: {dev_name}; {args.fingers}-finger hand, finger mesh {mesh}, dt {cfg.solver.dt * 1e3:g} ms, "
        f"graph capture {not args.no_graph}; median of {args.repeats} x {args.steps} steps" + (f"; {args.label}" if args.label else ""),
        "",
        "| worlds | FEM nodes | tets | substeps x iterations | tile solve | ms / step | hand-steps/s | x real time | vs first row | finite |",
        "|---:|---:|---:|:---:|:---:|---:|---:|---:|---:|:---:|",
    ]
    for r in rows:
        lines.append(f"| {r['worlds']} | {r['particles']:,} | {r['tets']:,} | {r['substeps']} x {r['iterations']} | "
                     f"{'on' if r['tile_solve'] else 'off'} | {r['ms_per_step']:.2f} | {r['hand_steps_per_s']:,.0f} | "
                     f"{r['realtime_factor']:.3g} | {r['hand_steps_per_s'] / base:.2f} | {'yes' if r['finite'] else 'NO'} |")
    table = "\n".join(lines)
    print(table)
    if args.out:
        save(rows)
        write_text_atomic(args.out / "table.md", table + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
