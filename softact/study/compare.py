"""Open-loop comparison of retargeting methods on randomised hands (the first table of issue 7).

For every demo, method and seed: retarget with that seed, then replay the actuation open loop on
a hand whose stiffness, capsule length and base radius are perturbed with the same seed (the
model mismatch a real or FEM hand presents), and measure

- ``tracking_rmse``: RMS of ‖replayed fingertip − the method's own target‖ over frames and fingers, m;
- ``tracking_var``: variance over frames of the per-frame mean fingertip error, m²;
- ``reference_rmse``: RMS of ‖replayed fingertip − mapped human fingertip‖ (the demonstrated path), m.

Results are reported as mean ± std over seeds. This module replays on the quasi-static spine hand
(runs anywhere); the paper's setting, replay on the Newton FEM hand, is the study pipeline's
``replay = "fem"`` (``softact pipeline … --replay fem``, :mod:`softact.study.fem`).
"""

from __future__ import annotations

import dataclasses
import json
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from softact.config import config_to_dict, require
from softact.demo import load_demo
from softact.fileio import atomic_path, write_json_atomic, write_text_atomic
from softact.hands.spine import QuasiStaticSpineHand, SpineHandConfig
from softact.retarget import RetargetConfig
from softact.retarget.pipeline import tracking_hand
from softact.study.learned import KeypointRegressor
from softact.study.methods import METHODS, run_method

log = logging.getLogger(__name__)


@dataclass(kw_only=True, frozen=True)
class CompareConfig:
    """Settings of a method comparison."""

    methods: tuple[str, ...] = tuple(METHODS)
    """Methods to compare (names in :data:`softact.study.methods.METHODS`)."""
    seeds: int = 5
    """Seeds per demo and method (retarget sampling, replay-hand perturbation, regressor)."""
    stiffness_scale: float = 0.10
    """Half-range of the replay hand's relative joint-stiffness perturbation."""
    length_scale: float = 0.05
    """Half-range of the replay hand's relative capsule-length perturbation."""
    radius_scale: float = 0.05
    """Half-range of the replay hand's relative base-radius perturbation."""
    regressor_samples: int = 200000
    """Simulated (actuation, fingertip) pairs of the learned baseline (a tenth held out)."""
    regressor_neighbours: int = 32
    """Candidates per query of the learned baseline's lookup (its continuity prior picks among them)."""
    retarget: RetargetConfig = dataclasses.field(default_factory=RetargetConfig)
    """Base retargeting config (hand, Stage 1, Stage 2) shared by all methods."""

    def __post_init__(self) -> None:
        unknown = [m for m in self.methods if m not in METHODS]
        require(not unknown and len(self.methods) > 0, "methods", f"unknown {unknown}; choose from {sorted(METHODS)}")
        require(self.seeds >= 1, "seeds", f"must be >= 1, got {self.seeds}")
        for name in ("stiffness_scale", "length_scale", "radius_scale"):
            v = getattr(self, name)
            require(0 <= v < 1, name, f"must be in [0, 1), got {v}")
        require(self.regressor_samples >= 100, "regressor_samples", f"must be >= 100, got {self.regressor_samples}")
        require(self.regressor_neighbours >= 1, "regressor_neighbours", f"must be >= 1, got {self.regressor_neighbours}")


def perturbed_hand(base: SpineHandConfig, cfg: CompareConfig, rng: np.random.Generator) -> SpineHandConfig:
    """The replay hand: ``base`` with seeded relative perturbations of stiffness, length, radius."""
    u = rng.uniform(-1.0, 1.0, size=3)
    return dataclasses.replace(
        base, joint_stiffness=base.joint_stiffness * (1 + cfg.stiffness_scale * u[0]),
        capsule_length=base.capsule_length * (1 + cfg.length_scale * u[1]),
        base_radius=base.base_radius * (1 + cfg.radius_scale * u[2]),
    )


def replay_metrics(replayed: np.ndarray, target: np.ndarray, reference: np.ndarray) -> dict[str, float]:
    """Tracking metrics of replayed fingertips ``(T, N_f, 3)`` (see the module docstring)."""
    err = np.linalg.norm(replayed - target, axis=-1)  # (T, N_f)
    ref = np.linalg.norm(replayed - reference, axis=-1)
    return {
        "tracking_rmse": float(np.sqrt(np.mean(err**2))),
        "tracking_var": float(np.var(err.mean(axis=1))),
        "reference_rmse": float(np.sqrt(np.mean(ref**2))),
    }


def compare_methods(demos: list[str], cfg: CompareConfig, out: str | Path) -> dict[str, Any]:
    """Run every method on every demo for every seed; write ``metrics.json``, ``results.md``, a plot.

    Returns:
        ``{"rows": per (demo, method, seed) metrics, "summary": mean/std per (task, method)}``.
    """
    from tqdm import tqdm

    out = Path(out)
    rows: list[dict[str, Any]] = []
    loaded = [(p, load_demo(p)) for p in demos]
    jobs = [(p, d, s) for p, d in loaded for s in range(cfg.seeds)]
    regressors: dict[tuple[int, str], KeypointRegressor] = {}
    for path, demo, seed in tqdm(jobs, desc="compare", unit="demo-seed"):
        rcfg = dataclasses.replace(cfg.retarget, seed=seed)
        hand = QuasiStaticSpineHand(rcfg.hand)
        replay_hand = QuasiStaticSpineHand(perturbed_hand(rcfg.hand, cfg, np.random.default_rng([seed, 1])))
        for method in cfg.methods:
            reg = None
            if method == "learned":
                key = (seed, json.dumps(config_to_dict(rcfg.hand), sort_keys=True))
                if key not in regressors:
                    regressors[key] = KeypointRegressor(
                        samples=cfg.regressor_samples, neighbours=cfg.regressor_neighbours, random_state=seed
                    ).fit(tracking_hand(hand, rcfg.stage2.pad_radius))
                reg = regressors[key]
            res = run_method(method, demo, hand, rcfg, regressor=reg, demo_path=str(path))
            # Free space (no object model here): the point Stage 2 tracks, i.e. the pad centre.
            replayed = tracking_hand(replay_hand, rcfg.stage2.pad_radius).fingertip_positions(res.actuation)
            m = replay_metrics(replayed, res.fingertip_target, res.fingertip_reference)
            rows.append({"demo": Path(path).stem, "task": demo.task or Path(path).stem, "method": method, "seed": seed,
                         "mapping": res.finger_mapping.tolist(), "nominal_rmse": float(np.sqrt(np.mean(res.tracking_rmse**2))), **m})
    summary = summarise(rows)
    report = {"rows": rows, "summary": summary, "config": config_to_dict(cfg), "demos": [str(p) for p in demos]}
    write_json_atomic(out / "metrics.json", report)
    write_text_atomic(out / "results.md", results_table(summary, cfg))
    plot_summary(summary, out / "tracking_rmse.png")
    return report


def summarise(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Mean and std over seeds of every metric per (task, method), in row order."""
    keys: list[tuple[str, str]] = []
    for r in rows:
        if (r["task"], r["method"]) not in keys:
            keys.append((r["task"], r["method"]))
    out = []
    for task, method in keys:
        sel = [r for r in rows if r["task"] == task and r["method"] == method]
        entry: dict[str, Any] = {"task": task, "method": method, "seeds": len(sel)}
        for metric in ("tracking_rmse", "tracking_var", "reference_rmse", "nominal_rmse"):
            vals = np.array([r[metric] for r in sel])
            entry[metric] = {"mean": float(vals.mean()), "std": float(vals.std(ddof=1)) if vals.size > 1 else 0.0}
        out.append(entry)
    return out


def results_table(summary: list[dict[str, Any]], cfg: CompareConfig) -> str:
    """Markdown table (mm, mm²) with each method's change relative to ``kinematic`` where present."""
    base = {s["task"]: s for s in summary if s["method"] == "kinematic"}
    lines = [
        f"Open-loop replay on a randomised quasi-static hand, mean ± std over {cfg.seeds} seeds.",
        "",
        "| task | method | tracking RMSE (mm) | Δ vs kinematic | tracking variance (mm²) | Δ vs kinematic | deviation from demo path (mm) |",
        "|---|---|---|---|---|---|---|",
    ]
    for s in summary:
        rm, var, ref = s["tracking_rmse"], s["tracking_var"], s["reference_rmse"]
        b = base.get(s["task"])
        d_rm = f"{100 * (rm['mean'] / b['tracking_rmse']['mean'] - 1):+.0f}%" if b and s["method"] != "kinematic" else "—"
        d_var = f"{100 * (var['mean'] / b['tracking_var']['mean'] - 1):+.0f}%" if b and s["method"] != "kinematic" and b["tracking_var"]["mean"] > 0 else "—"
        lines.append(
            f"| {s['task']} | {s['method']} | {1e3 * rm['mean']:.2f} ± {1e3 * rm['std']:.2f} | {d_rm} | "
            f"{1e6 * var['mean']:.2f} ± {1e6 * var['std']:.2f} | {d_var} | {1e3 * ref['mean']:.2f} ± {1e3 * ref['std']:.2f} |"
        )
    return "\n".join(lines) + "\n"


def plot_summary(summary: list[dict[str, Any]], path: Path) -> None:
    """Grouped bar chart of tracking RMSE per task and method (error bars: std over seeds)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = list(dict.fromkeys(s["task"] for s in summary))
    methods = list(dict.fromkeys(s["method"] for s in summary))
    width = 0.8 / len(methods)
    fig, ax = plt.subplots(figsize=(max(6, 2.2 * len(tasks)), 4))
    for k, m in enumerate(methods):
        vals = [next((s for s in summary if s["task"] == t and s["method"] == m), None) for t in tasks]
        mean = [1e3 * v["tracking_rmse"]["mean"] if v else np.nan for v in vals]
        std = [1e3 * v["tracking_rmse"]["std"] if v else 0 for v in vals]
        ax.bar(np.arange(len(tasks)) + k * width, mean, width, yerr=std, capsize=3, label=m)
    ax.set_xticks(np.arange(len(tasks)) + 0.4 - width / 2)
    ax.set_xticklabels(tasks, rotation=10)
    ax.set_ylabel("tracking RMSE (mm)")
    ax.set_title("open-loop replay on a randomised hand")
    ax.legend(fontsize=8)
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
