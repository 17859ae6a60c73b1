"""Retargeting speed: Stage 1 and Stage 2 timings on the shipped demos and a ~5k-vertex hand.

Prints a table (median of repeats on this machine's CPU) with the real-time factor, and a
ratio against a baseline run in the same process: the direct reading of the heat-kernel formula,
which runs Dijkstra on every frame's own surface (instead of one factored multi-source run on the
reference frame). The baseline's loads are also compared with ours, which measures the error of
the reference-frame geodesic approximation.

Usage: python benchmarks/bench_retarget.py [--repeats 5] [--demos demos/*.npz] [--no-large]
"""

from __future__ import annotations

import argparse
import glob
import platform
import statistics
import time
from pathlib import Path

import numpy as np

from softact.demo import Demo, load_demo
from softact.geometry import SurfaceGeodesics
from softact.retarget import RetargetConfig, RetargetTimings, retarget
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


def bench(name: str, demo: Demo, repeats: int, cfg: RetargetConfig) -> dict[str, float | str | int]:
    """Median timings of `retarget` and of the per-frame baseline for one demo."""
    timings: list[RetargetTimings] = []
    result = None
    for _ in range(repeats):
        result = retarget(demo, config=cfg, timings=timings)
    assert result is not None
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
        "realtime_x": demo.duration / total, "baseline_loads_ms": 1e3 * statistics.median(base_times),
        "speedup_loads": statistics.median(base_times) / max(statistics.median(t.stage1 for t in timings), 1e-12),
        "load_rel_diff": rel, "rmse_mm": float(np.mean(result.tracking_rmse) * 1e3),
    }


def main() -> None:
    """Run the benchmark and print the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--demos", nargs="*", default=sorted(glob.glob("demos/*.npz")))
    ap.add_argument("--no-large", action="store_true", help="skip the synthesised ~5k-vertex hand")
    args = ap.parse_args()
    cfg = RetargetConfig()
    rows = []
    for path in args.demos:
        if path.endswith(".retarget.npz"):
            continue
        rows.append(bench(Path(path).stem, load_demo(path), args.repeats, cfg))
    if not args.no_large:
        import dataclasses

        from softact.synth import TEMPLATE_HAND, make_demo, make_hand

        hand = make_hand(dataclasses.replace(TEMPLATE_HAND, num_vertices=5000))
        demo = make_demo("power_grasp_cylinder", hand=hand, fps=60.0, duration=5.0, seed=0)
        rows.append(bench("power_grasp_5k_300f", demo, args.repeats, cfg))
    print(f"device: CPU ({platform.processor() or platform.machine()}, {__import__('os').cpu_count()} cores), "
          f"median of {args.repeats} repeats")
    cols = ["demo", "V", "T", "K", "stage1_ms", "stage2_ms_per_frame", "total_ms", "realtime_x",
            "baseline_loads_ms", "speedup_loads", "load_rel_diff", "rmse_mm"]
    print("| " + " | ".join(cols) + " |")
    print("|" + "---|" * len(cols))
    for r in rows:
        print("| " + " | ".join(f"{r[c]:.3g}" if isinstance(r[c], float) else str(r[c]) for c in cols) + " |")


if __name__ == "__main__":
    main()
