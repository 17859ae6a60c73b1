"""The ablation of the paper's appendix D: Raw SP, Compliant SP and the full method.

Each variant runs ``trials`` parallel trials of a shape (circle by default, 140 policy steps) and
reports the pen-tip contact force over time (over the trials not yet dropped), the fraction of steps in contact, the trajectory
error, and plots the drawn trajectories side by side (like the paper's Fig. D1).
"""

from __future__ import annotations

import dataclasses
import logging
import os
from pathlib import Path
from typing import Any

import numpy as np

from softact.fileio import atomic_path, write_json_atomic
from softact.rigid.writing.env import WritingEnvConfig
from softact.rigid.writing.scripted import ScriptedController
from softact.rigid.writing.training import Policy, Rollout, rollout

log = logging.getLogger(__name__)

VARIANTS = (("raw_sp", "Raw SP"), ("compliant_sp", "Compliant SP"), ("full", "Full (ours)"))


def run_ablation(
    env_cfg: WritingEnvConfig,
    policies: dict[str, Policy],
    out_dir: str | os.PathLike[str],
    *,
    shapes: tuple[str, ...] = ("circle",),
    trials: int = 5,
    steps: int = 140,
    seed: int = 0,
) -> dict[str, Any]:
    """Run every variant on every shape, write ``ablation.json`` and PNG plots to ``out_dir``.

    Args:
        env_cfg: Task (its ``variant`` is overridden per variant; ``episode_steps`` = ``steps``).
        policies: Variant name → policy (PPO agent or :class:`ScriptedController`), None for the
            hold policy (zero finger action).
        out_dir: Output folder. shapes: Shapes to draw. trials: Trials per variant.
        steps: Policy steps per trial. seed: Environment seed (same for every variant).

    Returns:
        The JSON document written (metrics per shape and variant).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    doc: dict[str, Any] = {"trials": trials, "steps": steps, "seed": seed, "policies": {}, "results": {}}
    for shape in shapes:
        runs: dict[str, Rollout] = {}
        doc["results"][shape] = {}
        for name, _label in VARIANTS:
            cfg = dataclasses.replace(env_cfg, variant=name, episode_steps=steps)
            agent = policies.get(name)
            doc["policies"][name] = ("hold (zero finger action)" if agent is None else
                                     "scripted controller" if isinstance(agent, ScriptedController) else "trained PPO policy")
            r = rollout(cfg, agent, shape=shape, trials=trials, seed=seed)
            runs[name] = r
            doc["results"][shape][name] = r.metrics()
            doc["results"][shape][name]["tip_force_over_time_n"] = [None if not np.isfinite(x) else float(x) for x in alive_force_over_time(r)[0]]
            log.info("%s / %s: %s", shape, name, doc["results"][shape][name]["summary"])
        _plot(runs, shape, out, env_cfg.control_dt, env_cfg.wrist.force_target)
    write_json_atomic(out / "ablation.json", doc)
    return doc


def alive_force_over_time(r: Rollout) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean, minimum and maximum ``(T,)`` true tip force over the trials still alive at each step, N.

    After a drop the environment auto-resets that scene into a new episode; its forces are not the
    dropped trial's and are left out (``Rollout.alive``). Steps with no trial alive are NaN (None in
    ``ablation.json``).
    """
    f = np.where(r.alive, r.tip_force, np.nan)
    any_alive = r.alive.any(axis=1)
    safe = np.where(any_alive[:, None], f, 0.0)  # rows without a live trial: no all-NaN slices
    mean = np.where(any_alive, np.nanmean(safe, axis=1), np.nan)
    lo = np.where(any_alive, np.nanmin(safe, axis=1), np.nan)
    hi = np.where(any_alive, np.nanmax(safe, axis=1), np.nan)
    return mean, lo, hi


def _plot(runs: dict[str, Rollout], shape: str, out: Path, dt: float, f_th: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(VARIANTS), figsize=(4 * len(VARIANTS), 4), sharex=True, sharey=True)
    for ax, (name, label) in zip(axes, VARIANTS):
        r = runs[name]
        origin = r.target[0, :, :]
        for e in range(r.tip.shape[1]):
            colour = f"C{e % 10}"
            tgt = (r.target[:, e] - origin[e]) * 1000  # each trial has its own size
            ax.plot(tgt[:, 0], tgt[:, 1], "--", color=colour, lw=0.8, alpha=0.7, label="targets" if e == 0 else None)
            drawn = (r.tip_force[:, e] > 0.05) & r.alive[:, e]
            xy = (r.tip[:, e, :2] - origin[e]) * 1000
            pts = np.where(drawn[:, None], xy, np.nan)
            ax.plot(pts[:, 0], pts[:, 1], color=colour, lw=1.5)
        ax.set_title(label)
        ax.set_aspect("equal")
        ax.set_xlabel("x (mm)")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("y (mm)")
    axes[0].legend(loc="best", fontsize=8)
    fig.suptitle(f"{shape}: pen-tip trace while in contact (> 0.05 N, solid) and each trial's target (dashed)")
    fig.tight_layout()
    with atomic_path(out / f"trajectories_{shape}.png") as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(7, 3.5))
    for name, label in VARIANTS:
        mean, lo, hi = alive_force_over_time(runs[name])
        t = dt * np.arange(1, mean.shape[0] + 1)
        ax.plot(t, mean, label=label)
        ax.fill_between(t, lo, hi, alpha=0.15)
    ax.axhline(f_th, color="k", ls=":", lw=1, label=f"f_th = {f_th} N")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("pen-tip normal force (N)")
    ax.set_title(f"{shape}: contact force (mean and range over the trials not yet dropped)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    with atomic_path(out / f"force_{shape}.png") as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
