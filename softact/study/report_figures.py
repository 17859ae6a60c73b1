"""The study report's bar charts (``report/figures/results_*.png``), drawn without touching pyplot's global backend."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from softact.fileio import atomic_path

FIGURES = ("results_tracking_rmse.png", "results_tracking_var.png", "results_contact.png", "results_fem_rmse.png")
"""File names of the report's figures: replay tracking RMSE, replay tracking variance, contact forces, FEM tracking RMSE."""


def _save(fig: Any, path: Path) -> None:
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=80)


def bars(ax: Any, summary: Sequence[dict[str, Any]], key: str, scale: float, ylabel: str, title: str) -> None:
    """Grouped bars (tasks on x, one bar per method) of ``scale × mean`` with ``scale × std`` error bars on ``ax``.

    Args:
        ax: A matplotlib axes.
        summary: Aggregated rows with ``task``, ``method`` and ``key: {"mean", "std"}``.
        key: The metric.
        scale: Unit factor (e.g. 1e3 for m → mm).
        ylabel: Axis label with the unit.
        title: Panel title.
    """
    tasks = list(dict.fromkeys(e["task"] for e in summary))
    methods = list(dict.fromkeys(e["method"] for e in summary))
    look = {(e["task"], e["method"]): e for e in summary}
    width = 0.8 / max(len(methods), 1)
    for k, m in enumerate(methods):
        vals = [look.get((t, m)) for t in tasks]
        ax.bar(np.arange(len(tasks)) + k * width, [scale * v[key]["mean"] if v else np.nan for v in vals], width,
               yerr=[scale * v[key]["std"] if v else 0.0 for v in vals], capsize=2, label=m)
    ax.set_xticks(np.arange(len(tasks)) + 0.4 - width / 2)
    ax.set_xticklabels([t.replace("_", " ") for t in tasks], fontsize=8)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=9)
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=7)


def plot_figures(folder: Path, tables: dict[str, list[dict[str, Any]]]) -> list[str]:
    """Write the report's PNGs into ``folder`` (atomically); return their file names."""
    from matplotlib.figure import Figure

    def single(name: str, summary: Sequence[dict[str, Any]], key: str, scale: float, ylabel: str, title: str) -> None:
        fig = Figure(figsize=(max(6.0, 1.8 * len({e["task"] for e in summary})), 3.4))
        bars(fig.subplots(), summary, key, scale, ylabel, title)
        _save(fig, folder / name)

    names = []
    if tables["replay"]:
        single(FIGURES[0], tables["replay"], "tracking_rmse", 1e3, "tracking RMSE (mm)",
               "open-loop replay on randomised quasi-static hands (mean ± std over seeds)")
        single(FIGURES[1], tables["replay"], "tracking_var", 1e6, "tracking variance (mm²)",
               "variance over frames of the mean fingertip error")
        fig = Figure(figsize=(12, 3.4))
        axes = fig.subplots(1, 2)
        bars(axes[0], tables["replay"], "force_rmse", 1.0, "contact-force error (N)", "replay: force error vs demo")
        bars(axes[1], tables["replay"], "geometric_hold_fraction", 1.0, "fraction of load frames",
             "replay: pads could hold with unbounded squeeze")
        _save(fig, folder / FIGURES[2])
        names += list(FIGURES[:3])
    if tables["fem"]:
        single(FIGURES[3], tables["fem"], "tracking_rmse", 1e3, "tracking RMSE (mm)", "open-loop replay in the FEM simulator")
        names.append(FIGURES[3])
    return names
