"""Evaluation plots and the rollout animation (matplotlib, Agg backend, atomic writes)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from softact.fileio import atomic_path


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: Path) -> None:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=100)
    _plt().close(fig)


def plot_tracking_errors(path: Path, rollouts: Sequence[Any], tolerance: float, label: str, max_rollouts: int = 4, *,
                         per_episode: Sequence[dict[str, Any]] | None = None, success_fraction: float | None = None) -> None:
    """Per-finger distance to the contact target over time (mm) against the success criterion.

    Solid: each finger's ``|tip − target|``. Dashed, in the finger's colour: its success
    threshold, the retargeted trajectory's own miss plus ``tolerance``
    (:func:`softact.policy.evaluate.retargeted_miss`), which is what success is judged against.
    Dotted grey: the absolute ``tolerance`` (only for ``absolute_on_target_fraction``). Fingers
    without Stage-1 load are drawn faint (not judged). The hold phase is shaded; with
    ``per_episode`` metrics each title states the on-target fraction and the verdict.

    Args:
        path: Output PNG.
        rollouts: Rollouts (the first ``max_rollouts`` are drawn).
        tolerance: ``EvalConfig.success_tolerance``, m.
        label: Controller name for the titles.
        max_rollouts: Panels at most.
        per_episode: The rollouts' metrics (same order), for the titles.
        success_fraction: ``EvalConfig.success_fraction``, for the titles.
    """
    from softact.policy.evaluate import hold_phase, loaded_fingers, retargeted_miss

    plt = _plt()
    shown = list(rollouts[:max_rollouts])
    fig, axes = plt.subplots(len(shown), 1, figsize=(7.5, 2.5 * len(shown)), squeeze=False, sharex=False)
    tol_mm = 1e3 * tolerance
    for i, (ax, r) in enumerate(zip(axes[:, 0], shown)):
        ep = r.episode
        t = np.arange(ep.num_frames) / ep.fps
        err = 1e3 * np.linalg.norm(r.fingertips - ep.fingertip_target, axis=-1)
        threshold = 1e3 * retargeted_miss(ep) + tol_mm
        judged = set(loaded_fingers(ep).tolist())
        hold, _ = hold_phase(ep)
        if not hold.all():
            ax.fill_between(t, 0, 1, where=hold, transform=ax.get_xaxis_transform(), color="0.9", label="hold phase")
        for f in range(err.shape[1]):
            alpha = 1.0 if f in judged else 0.35
            ax.plot(t, err[:, f], color=f"C{f}", alpha=alpha, label=f"finger {f}" + ("" if f in judged else " (no load: not judged)"))
            ax.plot(t, threshold[:, f], ls="--", color=f"C{f}", lw=0.9, alpha=alpha,
                    label=f"success threshold per finger (dashed) = retargeted miss + {tol_mm:.1f} mm" if f == 0 else None)
        ax.axhline(tol_mm, ls=":", c="0.4", lw=0.8, label=f"absolute tolerance {tol_mm:.1f} mm (not the success rule)")
        ax.set_ylabel("|tip − target| (mm)")
        title = f"{label}: {Path(ep.name).name} (seed {r.seed})"
        if per_episode is not None and i < len(per_episode):
            m = per_episode[i]
            need = f" (needs ≥ {success_fraction:.0%})" if success_fraction is not None else ""
            title += (f" — {'success' if m['success'] else 'failure'}: on target {m['on_target_fraction']:.0%} of hold{need}, "
                      f"within absolute tolerance {m['absolute_on_target_fraction']:.0%}")
        ax.set_title(title, fontsize=8)
    axes[-1, 0].set_xlabel("time (s)")
    axes[0, 0].legend(fontsize=6.5, ncol=2)
    fig.tight_layout()
    _save(fig, path)


def plot_rmse(path: Path, per_episode: Sequence[dict[str, Any]], label: str) -> None:
    """RMSE against the demo reference (``fingertip_reference``) and the contact target for every rollout (mm), successes marked."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(max(6.5, 0.35 * len(per_episode) + 2), 4.2))
    x = np.arange(len(per_episode))
    ref = [1e3 * m["rmse_reference"] for m in per_episode]
    tgt = [1e3 * m["rmse_target"] for m in per_episode]
    ax.bar(x - 0.2, ref, 0.4, label="vs demo reference (mapped human fingertips, before Stage 2 refinement)")
    ax.bar(x + 0.2, tgt, 0.4, label="vs contact target (Stage 2 refined, tracked)")
    for i, m in enumerate(per_episode):
        ax.text(i, max(ref[i], tgt[i]), "✓" if m["success"] else "✗", ha="center", va="bottom", fontsize=8)
    ax.set_xticks(x)
    ax.set_xlabel("rollout")
    ax.set_ylabel("fingertip RMSE (mm)")
    ax.set_title(f"{label}: success {np.mean([m['success'] for m in per_episode]):.0%}")
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.2))
    fig.tight_layout()
    _save(fig, path)


def plot_fingertips(path: Path, r: Any, label: str) -> None:
    """3-D fingertip paths of one rollout against the demo reference (unrefined) and the contact target (EE frame, mm)."""
    plt = _plt()
    fig = plt.figure(figsize=(5.5, 5))
    ax = fig.add_subplot(projection="3d")
    ep = r.episode
    for f in range(ep.num_fingers):
        for arr, style, name in ((ep.fingertip_reference, ":", "demo reference (mapped, unrefined)"), (ep.fingertip_target, "--", "contact target (refined)"),
                                 (r.fingertips, "-", label)):
            p = 1e3 * arr[:, f]
            ax.plot(p[:, 0], p[:, 1], p[:, 2], style, color=f"C{f}", label=f"{name}" if f == 0 else None)
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_zlabel("z (mm)")
    ax.set_title(f"{label}: {Path(ep.name).name}", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    _save(fig, path)


def animate_rollout(path: Path, r: Any, label: str, max_frames: int = 60) -> None:
    """GIF of the fingertips (dots) following their targets (crosses), base circle drawn, EE frame."""
    from matplotlib.animation import FuncAnimation, PillowWriter

    plt = _plt()
    ep = r.episode
    frames = np.unique(np.linspace(0, ep.num_frames - 1, min(max_frames, ep.num_frames)).astype(int))
    fig = plt.figure(figsize=(4.5, 4.5))
    ax = fig.add_subplot(projection="3d")
    allp = 1e3 * np.concatenate([r.fingertips.reshape(-1, 3), ep.fingertip_target.reshape(-1, 3)])
    lo, hi = allp.min(0) - 5, allp.max(0) + 5
    tips = ax.scatter([], [], [], c="C0", s=30, label=label)
    tgts = ax.scatter([], [], [], c="C3", marker="x", s=30, label="target")
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_zlabel("z (mm)")
    ax.legend(fontsize=8, loc="upper left")
    title = ax.set_title("")

    def update(i: int) -> tuple[Any, ...]:
        p, q = 1e3 * r.fingertips[i], 1e3 * ep.fingertip_target[i]
        tips._offsets3d = (p[:, 0], p[:, 1], p[:, 2])
        tgts._offsets3d = (q[:, 0], q[:, 1], q[:, 2])
        title.set_text(f"t = {i / ep.fps:.2f} s")
        return tips, tgts, title

    anim = FuncAnimation(fig, update, frames=frames, blit=False)
    with atomic_path(path) as tmp:
        anim.save(tmp, writer=PillowWriter(fps=10))
    plt.close(fig)
