"""Human-readable summary and plots of a retargeting result."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from softact.demo import FINGER_NAMES
from softact.fileio import atomic_path
from softact.retarget.result import RetargetResult


def summary(result: RetargetResult) -> str:
    """Loads, allocation, mapping and per-finger tracking RMSE as a text table."""
    lines = [f"method: {result.method}   frames: {result.num_frames} at {result.fps:g} fps   task: {result.task or '-'}"]
    lines.append("human finger   load F_r   robot fingers n_r")
    for r, name in enumerate(FINGER_NAMES):
        lines.append(f"  {name:<10} {result.finger_loads[r]:10.3f}   {int(result.finger_allocation[r]):d}")
    lines.append("robot finger   tracks       RMSE (mm)   max |δ| (mm)")
    delta = np.linalg.norm(result.refinement, axis=-1).max(axis=0) * 1e3
    for i, r in enumerate(result.finger_mapping):
        lines.append(f"  {i:<12d} {FINGER_NAMES[int(r)]:<12} {result.tracking_rmse[i] * 1e3:9.3f}   {delta[i]:9.3f}")
    lines.append(f"alignment scale: {result.alignment_scale:.3f}")
    return "\n".join(lines)


def plot_tracking(result: RetargetResult, path: str | os.PathLike[str]) -> Path:
    """Write a PNG: 3-D target vs achieved fingertip paths (EE frame) and error over time.

    Renders on its own Agg canvas (no pyplot, no change of the process's matplotlib backend).
    """
    import matplotlib
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from mpl_toolkits.mplot3d import Axes3D  # noqa: F401  (registers the "3d" projection)

    t = np.arange(result.num_frames) / result.fps
    fig = Figure(figsize=(12, 5))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    colors = matplotlib.colormaps["tab10"](np.arange(result.finger_mapping.shape[0]) % 10)
    for i, r in enumerate(result.finger_mapping):
        ref = result.fingertip_reference[:, i] * 1e3
        tgt = result.fingertip_target[:, i] * 1e3
        act = result.fingertip_actual[:, i] * 1e3
        label = f"finger {i} ← {FINGER_NAMES[int(r)]}"
        ax.plot(*ref.T, ":", color=colors[i], alpha=0.6)
        ax.plot(*tgt.T, "--", color=colors[i], label=f"{label} target")
        ax.plot(*act.T, "-", color=colors[i], lw=2, label=f"{label} achieved")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_zlabel("z (mm)")
    ax.set_title(f"{result.method}: fingertips in the EE frame\n(dotted: kinematic reference)")
    ax.legend(fontsize=7, loc="upper left")
    ax2 = fig.add_subplot(1, 2, 2)
    err = np.linalg.norm(result.fingertip_target - result.fingertip_actual, axis=-1) * 1e3
    for i, r in enumerate(result.finger_mapping):
        ax2.plot(t, err[:, i], color=colors[i], label=f"finger {i} (RMSE {result.tracking_rmse[i] * 1e3:.2f} mm)")
        ax2.plot(t, np.linalg.norm(result.refinement[:, i], axis=-1) * 1e3, ":", color=colors[i])
    ax2.set_xlabel("time (s)")
    ax2.set_ylabel("mm")
    ax2.set_title("tracking error (solid) and contact refinement |δ| (dotted)")
    ax2.legend(fontsize=8)
    ax2.grid(alpha=0.3)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
    return Path(path)
