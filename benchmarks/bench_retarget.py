"""Retargeting speed: Stage 1 and Stage 2 timings on the shipped demos and a ~5k-vertex hand.

Prints a table (median of repeats on this machine's CPU; wall clock and the process's CPU time,
which is what a quiet machine's wall clock would be when other jobs share the cores) with the
real-time factor, and ratios against two baselines run in the same process:

- Stage 1 loads: the direct reading of the heat-kernel formula, which runs Dijkstra on every
  frame's own surface (instead of one factored multi-source run on the reference frame). Its
  loads are also compared with ours, which measures the error of the reference-frame geodesic
  approximation.
- Stage 2 tracking: the generic tracker (``JacobianTracker.step`` frame by frame: a Python loop
  with NumPy linear algebra, as used for hands without compiled kinematics) against the fused
  compiled loop on the same targets; their results agree to round-off.

It also reports the one-off cost a fresh process pays on its first ``retarget`` call (loading the
compiled kernels from numba's cache), measured in a subprocess.

Usage: python benchmarks/bench_retarget.py [--repeats 5] [--demos demos/*.npz] [--no-large] [--baseline KEY=VALUE ...]
"""

from __future__ import annotations

import argparse
import glob
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from softact.config import load_config
from softact.demo import Demo, load_demo, save_demo
from softact.geometry import SurfaceGeodesics
from softact.hands import QuasiStaticSpineHand
from softact.retarget import RetargetConfig, RetargetTimings, retarget
from softact.retarget.stage2 import JacobianTracker
from softact.retarget.surface import HandSurface


def per_frame_loads(demo: Demo, surface: HandSurface, heat_decay: float) -> np.ndarray:
    """Baseline: h_v^t from Dijkstra on frame t's own surface, summed per finger region."""
    loads = np.zeros(5)
    for t in np.unique(demo.contact_frame):
        mask = demo.contact_frame == t
        geo = SurfaceGeodesics(demo.hand_vertices[t], demo.hand_faces)
        d = geo.distances(surface.contact_vertex[mask])
        h = np.linalg.norm(demo.contact_force[mask], axis=1) @ np.exp(-heat_decay * d)
        for r in range(5):
            loads[r] += h[surface.vertex_finger == r].sum()
    return loads


def generic_tracking_seconds(targets: np.ndarray, cfg: RetargetConfig) -> float:
    """Baseline: Stage 2 tracking through ``JacobianTracker.step`` one frame at a time."""
    tracker = JacobianTracker(QuasiStaticSpineHand(cfg.hand), cfg.stage2)
    t0 = time.perf_counter()
    for target in targets:
        tracker.step(target)
    return time.perf_counter() - t0


def first_call_seconds(path: str) -> float:
    """Wall time of the first ``retarget`` call in a fresh Python process (imports excluded)."""
    code = (
        "import time; from softact.demo import load_demo; from softact.retarget import retarget; "
        f"d = load_demo({path!r}); t = time.perf_counter(); retarget(d); print(time.perf_counter() - t)"
    )
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True)
    return float(out.stdout.strip().splitlines()[-1])


def bench(name: str, demo: Demo, repeats: int, cfg: RetargetConfig) -> dict[str, float | str | int]:
    """Median timings of `retarget` and of the baselines for one demo."""
    timings: list[RetargetTimings] = []
    cpu: list[float] = []
    for _ in range(3):  # warm-up: kernels loaded, caches and allocator hot (the first call is timed separately)
        result = retarget(demo, config=cfg)
    for _ in range(repeats):
        c0 = time.process_time()
        result = retarget(demo, config=cfg, timings=timings)
        cpu.append(time.process_time() - c0)
    generic = statistics.median(generic_tracking_seconds(result.fingertip_target, cfg) for _ in range(max(1, repeats // 2)))
    surface = HandSurface.from_demo(demo)
    base_times = []
    for _ in range(max(1, repeats // 2)):
        t0 = time.perf_counter()
        base = per_frame_loads(demo, surface, cfg.stage1.heat_decay)
        base_times.append(time.perf_counter() - t0)
    s1 = statistics.median(t.surface + t.stage1 for t in timings)
    s2 = statistics.median(t.stage2 for t in timings)
    total = statistics.median(t.total for t in timings)
    loads = result.finger_loads
    rel = float(np.max(np.abs(loads - base)) / max(np.max(base), 1e-12))
    return {
        "demo": name, "V": demo.num_vertices, "T": demo.num_frames, "K": int(demo.contact_frame.size),
        "stage1_ms": 1e3 * s1, "stage2_ms_per_frame": 1e3 * s2 / demo.num_frames, "total_ms": 1e3 * total,
        "realtime_x": demo.duration / total, "cpu_ms": 1e3 * statistics.median(cpu),
        "realtime_x_cpu": demo.duration / statistics.median(cpu),
        "generic_stage2_ms_per_frame": 1e3 * generic / demo.num_frames, "speedup_stage2": generic / s2,
        "baseline_loads_ms": 1e3 * statistics.median(base_times),
        "speedup_loads": statistics.median(base_times) / max(statistics.median(t.stage1 for t in timings), 1e-12),
        "load_rel_diff": rel, "rmse_mm": float(np.mean(result.tracking_rmse) * 1e3),
    }


def with_baseline(row: dict[str, float | str | int], demo: Demo, repeats: int,
                  base_cfg: RetargetConfig | None) -> dict[str, float | str | int]:
    """``row`` plus the baseline config's total, Stage 2 cost, ratio and RMSE (unchanged when there is no baseline)."""
    if base_cfg is None:
        return row
    b = bench(str(row["demo"]), demo, repeats, base_cfg)
    return {**row, "baseline_total_ms": b["total_ms"], "baseline_stage2_ms_per_frame": b["stage2_ms_per_frame"],
            "total_vs_baseline": float(row["total_ms"]) / float(b["total_ms"]), "baseline_rmse_mm": b["rmse_mm"]}


def main() -> None:
    """Run the benchmark and print the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--demos", nargs="*", default=sorted(glob.glob("demos/*.npz")))
    ap.add_argument("--no-large", action="store_true", help="skip the synthesised ~5k-vertex hand")
    ap.add_argument("--baseline", dest="baseline", action="append", default=[], metavar="KEY=VALUE",
                    help="also time every demo with these RetargetConfig overrides (repeatable), e.g. "
                         "--baseline stage2.stall_fallback=hold; adds the baseline's total and the ratio")
    args = ap.parse_args()
    cfg = RetargetConfig()
    base_cfg = load_config(RetargetConfig, None, args.baseline) if args.baseline else None
    load0 = f"{os.getloadavg()[0]:.2f}"
    rows = []
    for path in args.demos:
        if path.endswith(".retarget.npz"):
            continue
        rows.append(with_baseline(bench(Path(path).stem, load_demo(path), args.repeats, cfg), load_demo(path), args.repeats, base_cfg))
    if not args.no_large:
        import dataclasses

        from softact.synth import TEMPLATE_HAND, make_demo, make_hand

        hand = make_hand(dataclasses.replace(TEMPLATE_HAND, num_vertices=5000))
        demo = make_demo("power_grasp_cylinder", hand=hand, fps=60.0, duration=5.0, seed=0)
        with tempfile.TemporaryDirectory() as tmp:  # through the file format, as a user's demo arrives
            save_demo(demo, Path(tmp) / "power_grasp_5k.npz")
            demo = load_demo(Path(tmp) / "power_grasp_5k.npz")
        rows.append(with_baseline(bench("power_grasp_5k_300f", demo, args.repeats, cfg), demo, args.repeats, base_cfg))
    print(f"device: CPU ({platform.processor() or platform.machine()}, {os.cpu_count()} cores), "
          f"median of {args.repeats} repeats")
    print(f"load average before/after: {load0} / {os.getloadavg()[0]:.2f}")
    if args.demos:
        print(f"first retarget call in a fresh process ({Path(args.demos[0]).stem}): {first_call_seconds(args.demos[0]):.3f} s")
    cols = ["demo", "V", "T", "K", "stage1_ms", "stage2_ms_per_frame", "total_ms", "realtime_x", "cpu_ms",
            "realtime_x_cpu", "generic_stage2_ms_per_frame", "speedup_stage2", "baseline_loads_ms", "speedup_loads",
            "load_rel_diff", "rmse_mm"]
    if base_cfg is not None:
        print(f"baseline: {', '.join(args.baseline)} (timed right after each demo, same process)")
        cols += ["baseline_total_ms", "baseline_stage2_ms_per_frame", "total_vs_baseline", "baseline_rmse_mm"]
    print("| " + " | ".join(cols) + " |")
    print("|" + "---|" * len(cols))
    for r in rows:
        print("| " + " | ".join(f"{r[c]:.3g}" if isinstance(r[c], float) else str(r[c]) for c in cols) + " |")


if __name__ == "__main__":
    main()
