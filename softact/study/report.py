"""The study's report: ``results.md`` (tables mean ± std, plots, command, versions), written by ``softact pipeline``.

Reads the per-stage ``metrics.json`` files of a run folder, aggregates them per (task, method)
and writes ``report/metrics.json``, ``report/results.md`` and ``report/figures/results_*.png``
(and the same ``results.md`` + figures into ``--docs DIR`` when given).
"""

from __future__ import annotations

import json
import logging
import os
import platform
from collections.abc import Sequence
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from softact.config import config_to_dict
from softact.fileio import write_json_atomic, write_text_atomic
from softact.study.diagnostics import TORQUE_SCALES, finger_stiffness, table_sensitivity, torque_limit_sensitivity
from softact.study.methods import METHODS
from softact.study.report_figures import FIGURES, plot_figures

if TYPE_CHECKING:
    from softact.study.pipeline import Pipeline

log = logging.getLogger(__name__)

PAPER_RMSE_REDUCTION = 0.55
"""SoftAct's claim: up to 55 % lower fingertip tracking RMSE than kinematic and learned baselines."""
PAPER_VARIANCE_REDUCTION = 0.69
"""SoftAct's claim: up to 69 % lower tracking variance."""

def _rows(paths: Sequence[Path]) -> list[dict[str, Any]]:
    out: list[dict[str, Any]] = []
    for p in paths:
        out += json.loads(p.read_text(encoding="utf-8"))["rows"]
    return out


def collect(pipe: Pipeline) -> dict[str, list[dict[str, Any]]]:
    """Every replay, policy-evaluation and FEM row of the run (the stages that have completed)."""
    cfg, out = pipe.cfg, pipe.out

    def done(kind: str, m: str, s: int) -> Path | None:
        d = out / kind / m / f"seed{s}"
        return d / "metrics.json" if (d / "DONE.json").is_file() else None

    replay = [p for m in cfg.methods for s in range(cfg.seeds) if (p := done("replay", m, s))]
    policy = [p for m in cfg.methods for s in range(cfg.policy_seeds) if (p := done("eval", m, s))]
    fem = [pipe.fem_dir(s) / "metrics.json" for s in range(cfg.seeds) if (pipe.fem_dir(s) / "DONE.json").is_file()]
    return {"replay": _rows(replay), "policy": _rows(policy), "fem": _rows(fem)}


def fem_summary(pipe: Pipeline) -> dict[str, Any]:
    """The completed FEM stages (one per seed) in one: ``info`` (device, worlds and frames over all of them, the
    mean per-step cost of one stage's worlds, replay seconds summed, the first stage's settings), and ``diverged``."""
    folders = {s: pipe.fem_dir(s) for s in range(pipe.cfg.seeds)}
    by_seed = {s: json.loads((f / "metrics.json").read_text(encoding="utf-8")) for s, f in folders.items() if (f / "DONE.json").is_file()}
    parts = list(by_seed.values())
    if not parts:
        return {}
    infos = [p["info"] for p in parts]
    info = {"device": ", ".join(sorted({i["device"] for i in infos})), "worlds": sum(i["worlds"] for i in infos),
            "worlds_per_stage": max(i["worlds"] for i in infos), "stages": len(infos), "frames": max(i["frames"] for i in infos),
            "ms_per_step": float(np.mean([i["ms_per_step"] for i in infos])), "replay_s": sum(i["replay_s"] for i in infos),
            "workers": max(len(i.get("workers", [])) for i in infos) or 1, "config": infos[0].get("config", {})}
    diverged = [d for p in parts for d in p.get("diverged", [])]
    return {"info": info, "diverged": diverged, "diverged_facts": diverged_facts(pipe, by_seed) if diverged else {}}


def diverged_facts(pipe: Pipeline, by_seed: dict[int, dict[str, Any]]) -> dict[str, Any]:
    """When the diverged FEM worlds failed (frame of the first non-finite check) and how hard they were driven: the
    largest |command| of each diverged trajectory against the largest of its tasks' trajectories that did not diverge, N·m."""
    from softact.retarget import load_result
    from softact.study.fem import FINITE_CHECK_EVERY

    worlds = [(m, d.stem) for m, d in pipe.fem_worlds()]
    frames, bad, good, limit = [], [], {}, float("nan")
    for seed, part in by_seed.items():
        info = part["info"]
        at = {int(k): int(f) for k, f in info.get("diverged_at_frame", {}).items()}
        for k in info.get("diverged", []):
            if k in at:
                frames.append(at[k])
        lost = {(d["method"], d["demo"]) for d in part.get("diverged", [])}
        for m, demo in worlds:
            r = load_result(pipe.retarget_file(m, seed, demo))
            peak = float(np.abs(r.actuation).max())
            limit = float(r.hand.get("torque_limit", limit))
            if (m, demo) in lost:
                bad.append(peak)
            else:
                good.setdefault(demo, []).append(peak)
    lost_demos = {d["demo"] for p in by_seed.values() for d in p.get("diverged", [])}
    kept = [x for demo in lost_demos for x in good.get(demo, [])]
    settle = all(p["info"].get("checked_after_settle", False) for p in by_seed.values())
    return {"frames": frames, "command_diverged": [min(bad), max(bad)], "command_kept_max": max(kept) if kept else None,
            "checked_after_settle": settle,
            "check_every": FINITE_CHECK_EVERY, "torque_limit": limit}


def aggregate(rows: Sequence[dict[str, Any]], keys: Sequence[str]) -> list[dict[str, Any]]:
    """Mean, std (ddof 1) and count of each metric in ``keys`` per (task, method); task-major, both in first-seen order."""
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r["task"], r["method"]), []).append(r)
    out = []
    for (task, method), sel in groups.items():
        entry: dict[str, Any] = {"task": task, "method": method, "n": len(sel)}
        for k in keys:
            v = np.array([float(r[k]) for r in sel], dtype=float)
            entry[k] = {"mean": float(v.mean()), "std": float(v.std(ddof=1)) if v.size > 1 else 0.0}
        out.append(entry)
    tasks = list(dict.fromkeys(r["task"] for r in rows))
    methods = list(dict.fromkeys(r["method"] for r in rows))
    return sorted(out, key=lambda e: (tasks.index(e["task"]), methods.index(e["method"])))


def _fmt(e: dict[str, Any] | None, key: str, scale: float = 1.0, digits: int = 2) -> str:
    if e is None:
        return "—"
    return f"{scale * e[key]['mean']:.{digits}f} ± {scale * e[key]['std']:.{digits}f}"


def _delta(e: dict[str, Any], base: dict[str, Any] | None, key: str) -> str:
    if base is None or e["method"] == base["method"] or base[key]["mean"] <= 0:
        return "—"
    return f"{100 * (e[key]['mean'] / base[key]['mean'] - 1):+.0f} %"


def _lookup(summary: Sequence[dict[str, Any]]) -> dict[tuple[str, str], dict[str, Any]]:
    return {(e["task"], e["method"]): e for e in summary}


def versions(fem: bool) -> dict[str, str]:
    """Versions of Python and the packages the study uses."""
    out = {"python": platform.python_version()}
    pkgs = ["softact", "numpy", "scipy", "scikit-learn", "torch", "diffusers"] + (["warp-lang", "newton"] if fem else [])
    for name in pkgs:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def machine() -> str:
    """CPU model and core count (plus the torch thread count)."""
    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text(encoding="utf-8").splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import torch

    return f"{model}, {os.cpu_count()} cores, torch threads {torch.get_num_threads()}"


def stage_times(pipe: Pipeline) -> dict[str, dict[str, float]]:
    """Wall and CPU seconds per stage kind, summed over the run folder's completed stages (from the markers),
    with the sums needed for a wall-time-weighted mean of the 1-minute load average."""
    out: dict[str, dict[str, float]] = {}
    for marker in sorted(pipe.out.glob("**/DONE.json")):
        kind = marker.relative_to(pipe.out).parts[0]
        done = json.loads(marker.read_text(encoding="utf-8"))
        entry = out.setdefault(kind, {"wall": 0.0, "cpu": 0.0, "load_x_wall": 0.0, "load_wall": 0.0, "no_children": 0})
        entry["no_children"] += "children_cpu_seconds" not in done
        wall = float(done.get("seconds", 0.0))
        entry["wall"] += wall
        entry["cpu"] += float(done.get("cpu_seconds", 0.0))
        if done.get("load_average") is not None:
            entry["load_x_wall"] += wall * float(done["load_average"])
            entry["load_wall"] += wall
    return out


def paper_comparison(replay: Sequence[dict[str, Any]], key: str) -> dict[str, dict[str, Any]]:
    """SoftAct's relative change of ``key`` against each baseline: per task, best (most negative) and mean."""
    look = _lookup(replay)
    tasks = list(dict.fromkeys(e["task"] for e in replay))
    out = {}
    for base in ("kinematic", "learned"):
        per = {t: look[(t, "softact")][key]["mean"] / look[(t, base)][key]["mean"] - 1 for t in tasks
               if (t, "softact") in look and (t, base) in look and look[(t, base)][key]["mean"] > 0}
        if per:
            out[base] = {"per_task": per, "best": min(per.values()), "mean": float(np.mean(list(per.values()))),
                         "better": sum(v < 0 for v in per.values()), "tasks": len(per)}
    return out


REPLAY_KEYS = ("tracking_rmse", "tracking_var", "reference_rmse", "success", "hold_fraction", "geometric_hold_fraction",
               "contact_fingers_mean", "normal_force_median", "one_sided_fraction", "force_rmse", "force_relative", "force_rmse_magnitude")
POLICY_KEYS = ("rmse_target", "rmse_reference", "success", "hold_fraction", "geometric_hold_fraction", "force_rmse", "force_relative")
FEM_KEYS = ("tracking_rmse", "tracking_var", "reference_rmse", "quasi_static_rmse")


def write_report(pipe: Pipeline, seconds: float) -> Path:
    """Aggregate the run's metrics and write the report (and the docs copy); returns ``report/results.md``."""
    rows = collect(pipe)
    tables = {"replay": aggregate(rows["replay"], REPLAY_KEYS), "policy": aggregate(rows["policy"], POLICY_KEYS),
              "fem": aggregate(rows["fem"], FEM_KEYS)}
    folder = pipe.out / "report"
    fem_file = fem_summary(pipe)
    fem_info = fem_file.get("info")
    facts = {"versions": versions(bool(rows["fem"])), "machine": machine(), "stage_seconds": stage_times(pipe),
             "run_seconds": seconds, "command": pipe.command, "fem": fem_info,
             "fem_diverged": fem_file.get("diverged", []), "fem_diverged_facts": fem_file.get("diverged_facts", {}),
             "rmse_vs_baselines": paper_comparison(tables["replay"], "tracking_rmse") if tables["replay"] else {},
             "variance_vs_baselines": paper_comparison(tables["replay"], "tracking_var") if tables["replay"] else {},
             "fem_rmse_vs_baselines": paper_comparison(tables["fem"], "tracking_rmse") if tables["fem"] else {},
             "fem_variance_vs_baselines": paper_comparison(tables["fem"], "tracking_var") if tables["fem"] else {},
             "torque_sensitivity": torque_limit_sensitivity(pipe)}
    write_json_atomic(folder / "metrics.json", {"tables": tables, "rows": rows, "facts": facts, "config": config_to_dict(pipe.cfg)})
    targets = [folder] + ([pipe.docs] if pipe.docs is not None else [])
    for target in targets:
        figs = plot_figures(target / "figures", tables)
        write_text_atomic(target / "results.md", render(pipe, tables, facts, figs))
    log.info("report written to %s", folder / "results.md")
    return folder / "results.md"


def _table_tracking(replay: Sequence[dict[str, Any]]) -> list[str]:
    look = _lookup(replay)
    lines = ["| task | method | tracking RMSE (mm) | Δ vs kinematic | Δ vs learned | tracking variance (mm²) | Δ vs kinematic | Δ vs learned | deviation from demo path (mm) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for e in replay:
        kin, lrn = look.get((e["task"], "kinematic")), look.get((e["task"], "learned"))
        lines.append(f"| {e['task']} | {e['method']} | {_fmt(e, 'tracking_rmse', 1e3)} | {_delta(e, kin, 'tracking_rmse')} | "
                     f"{_delta(e, lrn, 'tracking_rmse')} | {_fmt(e, 'tracking_var', 1e6)} | {_delta(e, kin, 'tracking_var')} | "
                     f"{_delta(e, lrn, 'tracking_var')} | {_fmt(e, 'reference_rmse', 1e3)} |")
    return lines


def _table_success(replay: Sequence[dict[str, Any]], policy: Sequence[dict[str, Any]]) -> list[str]:
    pol = _lookup(policy)
    lines = [("| task | method | replay success | replay: frames held | replay: geometric hold | touching pads | pad normal force (N) | "
             "policy success | policy: frames held | policy RMSE vs target (mm) |"), "|---|---|---|---|---|---|---|---|---|---|"]
    for e in replay:
        p = pol.get((e["task"], e["method"]))
        ps = f"{round(p['success']['mean'] * p['n'])}/{p['n']}" if p else "—"
        lines.append(f"| {e['task']} | {e['method']} | {round(e['success']['mean'] * e['n'])}/{e['n']} | {_fmt(e, 'hold_fraction')} | "
                     f"{_fmt(e, 'geometric_hold_fraction')} | {_fmt(e, 'contact_fingers_mean', digits=1)} | "
                     f"{_fmt(e, 'normal_force_median')} | {ps} | {_fmt(p, 'hold_fraction')} | {_fmt(p, 'rmse_target', 1e3)} |")
    return lines


def _table_forces(replay: Sequence[dict[str, Any]], policy: Sequence[dict[str, Any]]) -> list[str]:
    pol = _lookup(policy)
    lines = ["| task | method | replay force error (N) | relative | magnitude part (N) | policy force error (N) | policy relative |",
             "|---|---|---|---|---|---|---|"]
    for e in replay:
        p = pol.get((e["task"], e["method"]))
        lines.append(f"| {e['task']} | {e['method']} | {_fmt(e, 'force_rmse')} | {_fmt(e, 'force_relative')} | "
                     f"{_fmt(e, 'force_rmse_magnitude')} | {_fmt(p, 'force_rmse')} | {_fmt(p, 'force_relative')} |")
    return lines


def _table_fem(fem: Sequence[dict[str, Any]]) -> list[str]:
    look = _lookup(fem)
    lines = ["| task | method | FEM tracking RMSE (mm) | Δ vs kinematic | FEM tracking variance (mm²) | Δ vs kinematic | FEM vs quasi-static fingertips (mm) |",
             "|---|---|---|---|---|---|---|"]
    for e in fem:
        kin = look.get((e["task"], "kinematic"))
        lines.append(f"| {e['task']} | {e['method']} | {_fmt(e, 'tracking_rmse', 1e3)} | {_delta(e, kin, 'tracking_rmse')} | "
                     f"{_fmt(e, 'tracking_var', 1e6)} | {_delta(e, kin, 'tracking_var')} | {_fmt(e, 'quasi_static_rmse', 1e3)} |")
    return lines


def _fem_planning_note(planning_k: float, fem_k: float | None) -> str:
    """The FEM paragraph's last clause: what the methods planned on, given the planning and FEM joint stiffnesses (N·m/rad)."""
    if fem_k is None or abs(fem_k - planning_k) <= 1e-12 * planning_k:
        return "which no retargeting method here corrects, since all of them plan on the quasi-static hand."
    return (f"which calibration corrects in part: every method plans on a quasi-static hand of {planning_k:g} N·m/rad joints "
            f"(fitted to the FEM finger, `softact validate-sim stiffness`), while the FEM hand keeps its physical "
            f"{fem_k:g} N·m/rad springs (`fem.joint_stiffness`), so the last column is the mismatch the calibration leaves.")


def _learned_fit(pipe: Pipeline) -> str:
    """How well the learned baseline inverts its own simulated training data (``regressor.json`` of its retarget stages)."""
    fits = [json.loads(f.read_text(encoding="utf-8")) for s in range(pipe.cfg.seeds)
            if (f := pipe.out / "retarget" / "learned" / f"seed{s}" / "regressor.json").is_file()]
    if not fits:
        return ""
    err = 1e3 * np.array([f["train_error"] for f in fits])
    spread = 1e3 * np.array([f["tip_spread"] for f in fits])
    span = max(abs(v) for v in fits[0]["sample_range"][1])
    text = (f"; fitted per seed on {fits[0]['samples']} simulated pairs of smooth spine torque profiles within "
            f"±{span:.2f} N·m, {fits[0]['neighbours']} candidates per query, continuity weight "
            f"{fits[0]['smoothness']:g} m²/(N·m)²; its held-out fingertip error on that data is {err.mean():.1f} mm "
            f"(seeds {err.min():.1f}–{err.max():.1f}), against {spread.mean():.0f} mm for predicting the mean fingertip")
    kin = [pipe.retarget_file("kinematic", s, d.stem) for s in range(pipe.cfg.seeds) for d in pipe.inputs]
    kin = [f for f in kin if f.is_file()]
    if kin:
        from softact.retarget import load_result

        need = float(np.percentile(np.concatenate([np.abs(load_result(f).actuation).ravel() for f in kin]), 95))
        text += f"; the kinematic method's tracked actuations reach {need:.2f} N·m (95th percentile of |τ|)"
        if need > span:
            text += (", outside the sampled range, so on the tasks this baseline misses far more than on its own data "
                     "and the comparisons against it below are against a baseline that cannot reach the targets")
        else:
            text += ", inside the sampled range"
    return text


def _task_lines(pipe: Pipeline) -> list[str]:
    from softact.study.contact import LOAD_AXIAL_TORQUE, LOAD_CARRIED

    lines = ["| task | object | carried frames | twist frames | lift at the end of the hold (cm) | rotation at the end of the hold (°) | hold phase ends |",
             "|---|---|---|---|---|---|---|"]
    for d in pipe.inputs:
        sc = d.scene
        o = sc.obj
        size = ", ".join(f"{k} {100 * v:.1f} cm" if isinstance(v, float) else f"{k} {v}" for k, v in o.params.items()
                         if k in ("radius", "height", "globe_radius", "base_radius", "base_height"))
        if o.kind == "box":
            size = f"side {200 * o.params['half_extents'][0]:.1f} cm"
        rot = sc.rotation
        ang = np.degrees(np.arccos(np.clip((np.trace(rot[0].T @ rot[sc.end_frame]) - 1) / 2, -1, 1)))
        lift = 100 * (sc.object_pose[sc.end_frame, 2] - sc.object_pose[0, 2])
        lines.append(f"| {d.demo.task} | {o.kind} ({size}), {1000 * o.mass:.0f} g | {int(np.sum(sc.load[: sc.end_frame + 1] == LOAD_CARRIED))} | "
                     f"{int(np.sum(sc.load[: sc.end_frame + 1] == LOAD_AXIAL_TORQUE))} | {lift:.1f} | {ang:.0f} | "
                     f"frame {sc.end_frame} of {sc.num_frames} |")
    return lines


def _torque_lines(pipe: Pipeline) -> list[str]:
    """The derivation of the study hand's torque limit from the demos (softact.study.strength)."""
    from softact.hands.spine import SpineHandConfig
    from softact.study.strength import derive_torque_limit

    hc = pipe.cfg.retarget.hand
    d = derive_torque_limit([x.demo for x in pipe.inputs], hc)
    default = SpineHandConfig().torque_limit
    lines = [
        (f"The spine hand's global default torque limit ({default:g} N·m per joint and bending axis, `SpineHandConfig`) has "
         "no physical basis; the study derives its own from the finger's numbers (`softact/study/strength.py`) and sets it "
         f"as `torque_limit` in the preset (`PipelineConfig.torque_limit`, used for every method, replay hand, dataset and "
         f"policy): **τ_max = k Θ / J + F_max L = {d['joint_stiffness']:g} × {d['curl']:.3f} / {d['joints']} + "
         f"{d['contact_force']:.3f} × {d['lever_arm']:.3f} = {d['posture']:.3f} + {d['force']:.3f} = {d['torque_limit']:.3f} N·m**; "
         f"this run uses {hc.torque_limit:g} N·m."),
        "",
        (f"- *Posture* k Θ / J: the joints are springs of k = {d['joint_stiffness']:g} N·m/rad; curling the finger by a total "
         f"angle Θ spread evenly over its J = {d['joints']} actuated joints (equal torques give equal angles, θ = τ / k) costs "
         "k Θ / J on each. Θ is the largest total flexion of a demonstrated human finger on a frame where it touches the "
         "object (sum of the angles between consecutive bones, knuckle bone first; an angle, so the same on the smaller "
         "robot hand)."),
        (f"- *Contact force* F_max L: a force F across the finger at its tip needs F L at the first joint, L = "
         f"{hc.num_capsules} capsules × {1e3 * hc.capsule_length:.0f} mm = {1e3 * d['lever_arm']:.0f} mm (the finger's length "
         "from its base; the first actuated joint is one capsule up, so its arm to the pad centre is shorter and L bounds it "
         "from above). F_max is the largest summed demonstrated contact force on one human finger in one frame (robot "
         "fingers sharing a human finger split it)."),
        "",
        "| task | largest contact curl Θ (rad) | k Θ / J (N·m) | largest finger force F (N) | F L (N·m) |",
        "|---|---|---|---|---|",
    ]
    for task, v in d["per_demo"].items():
        lines.append(f"| {task} | {v['curl']:.3f} | {d['joint_stiffness'] * v['curl'] / d['joints']:.3f} | "
                     f"{v['contact_force']:.3f} | {v['contact_force'] * d['lever_arm']:.3f} |")
    return lines


def _policy_lines(pipe: Pipeline) -> list[str]:
    lines = ["| method | policy seed | epochs | optimiser steps | final training loss | wall time (s) |", "|---|---|---|---|---|---|"]
    for m in pipe.cfg.methods:
        for s in range(pipe.cfg.policy_seeds):
            marker = pipe.out / "train" / m / f"seed{s}" / "DONE.json"
            if marker.is_file():
                done = json.loads(marker.read_text(encoding="utf-8"))
                r = done.get("result", {})
                loss = r.get("final_loss")
                lines.append(f"| {m} | {s} | {r.get('epochs')} | {r.get('steps')} | {loss:.4f} | {done.get('seconds', 0):.0f} |"
                             if loss is not None else f"| {m} | {s} | — | — | — | — |")
    return lines


def _nominal_lines(rep: list[dict[str, Any]]) -> list[str]:
    """Where the learned lookup out-tracks the Jacobian tracker on the planning hand itself: say so, with the numbers."""
    nominal = {m: 1e3 * float(np.mean([r["nominal_rmse"] for r in rep if r["method"] == m]))
               for m in ("softact", "kinematic", "learned") if any(r["method"] == m for r in rep)}
    if "learned" not in nominal or "kinematic" not in nominal or nominal["learned"] >= nominal["kinematic"]:
        return []
    soft = f" and SoftAct's by {nominal['softact']:.1f} mm" if "softact" in nominal else ""
    return [f"- **Why the learned baseline tracks better:** already on the nominal planning hand, before any replay, the "
            f"kinematic method's Jacobian tracker misses its own targets by {nominal['kinematic']:.1f} mm RMS (mean over "
            f"tasks and seeds){soft}, while the learned lookup, which bypasses the tracker, misses by "
            f"{nominal['learned']:.1f} mm: Stage 2's default tracking settings (`stage2.tracking_iterations`, `max_step`, "
            "`damping`) lag the reference (`docs/retargeting.md`)."]


def _paper_bullets(tables: dict[str, list[dict[str, Any]]], facts: dict[str, Any], rows: dict[str, Any], pipe: Pipeline) -> list[str]:
    out = []
    for key, label, claim in (("rmse_vs_baselines", "tracking RMSE", PAPER_RMSE_REDUCTION),
                              ("variance_vs_baselines", "tracking variance", PAPER_VARIANCE_REDUCTION),
                              ("fem_rmse_vs_baselines", "FEM tracking RMSE", PAPER_RMSE_REDUCTION),
                              ("fem_variance_vs_baselines", "FEM tracking variance", PAPER_VARIANCE_REDUCTION)):
        for base, c in facts.get(key, {}).items():
            best_task = min(c["per_task"], key=c["per_task"].get)
            out.append(f"- **{label[0].upper() + label[1:]}, SoftAct vs {base}:** lower on {c['better']} of {c['tasks']} tasks; best "
                       f"{100 * c['best']:+.0f} % ({best_task}), mean over tasks {100 * c['mean']:+.0f} %. The paper claims up to "
                       f"−{100 * claim:.0f} %.")
    out += _nominal_lines(rows["replay"])
    rep = rows["replay"]
    if rep:
        n_ok = sum(bool(r["success"]) for r in rep)
        pol = rows["policy"]
        p_ok = sum(bool(r["success"]) for r in pol)
        geo = np.mean([r["geometric_hold_fraction"] for r in rep])
        scales = [r["alignment_scale"] for r in rep]
        lo, hi = finger_stiffness(pipe)
        hc = pipe.cfg.retarget.hand
        lever = (hc.num_capsules - 1) * hc.capsule_length + hc.tip_offset - pipe.cfg.contact.tip_radius
        if n_ok == 0 and p_ok == 0:
            out.append(f"- **Task success.** None of the {len(rep)} open-loop replays and {len(pol)} policy rollouts passes the "
                       "success test, so the paper's claim that policies trained on SoftAct trajectories succeed more often "
                       "than on the baselines' cannot be checked here. The contact model shows why nothing holds:")
        else:
            per = ", ".join(f"{m} {sum(r['success'] for r in rep if r['method'] == m)}/{sum(r['method'] == m for r in rep)} replays, "
                            f"{sum(r['success'] for r in pol if r['method'] == m)}/{sum(r['method'] == m for r in pol)} rollouts"
                            for m in pipe.cfg.methods)
            def rate(rs: Sequence[dict[str, Any]], ms: Sequence[str]) -> str:
                sel = [r for r in rs if r["method"] in ms]
                return f"{sum(bool(r['success']) for r in sel)}/{len(sel)}"

            ours = [m for m in pipe.cfg.methods if m.startswith("softact")]
            base = [m for m in pipe.cfg.methods if m in ("kinematic", "learned")]
            versus = ""
            if "softact" in pipe.cfg.methods and base:
                sa_r, sa_p = (sum(bool(r["success"]) for r in x if r["method"] == "softact") for x in (rep, pol))
                best_r = max(sum(bool(r["success"]) for r in rep if r["method"] == b) for b in base)
                best_p = max(sum(bool(r["success"]) for r in pol if r["method"] == b) for b in base)
                verdict = ("more often than" if sa_p > best_p else "as often as" if sa_p == best_p else "less often than")
                versus = (f" Against the paper's claim that policies trained on SoftAct trajectories succeed more often than "
                          f"on the baselines': here SoftAct's policy rollouts succeed {verdict} the best baseline's ({sa_p} vs "
                          f"{best_p} of {sum(r['method'] == 'softact' for r in pol)}; open-loop replay {sa_r} vs {best_r}); all "
                          f"SoftAct variants together {rate(rep, ours)} replays and {rate(pol, ours)} rollouts, the baselines "
                          f"{rate(rep, base)} and {rate(pol, base)}.")
            out.append(f"- **Task success.** {n_ok} of {len(rep)} open-loop replays and {p_ok} of {len(pol)} policy rollouts pass "
                       f"the success test ({per}).{versus} Where trajectories fail, the contact model shows why:")
        per_m = {m: [r for r in rep if r["method"] == m] for m in pipe.cfg.methods}
        geo_m = ", ".join(f"{m} {100 * np.mean([r['geometric_hold_fraction'] for r in v]):.0f} %" for m, v in per_m.items() if v)
        side_m = ", ".join(f"{m} {100 * np.mean([r['one_sided_fraction'] for r in v]):.0f} %" for m, v in per_m.items() if v)
        out.append(f"  - *Contact geometry.* Averaged over all replays, the touching pads could hold the object with unbounded squeeze "
                   f"on {100 * geo:.0f} % of the load frames ({geo_m}). The human fingertip paths are scaled by the alignment "
                   f"scale s = {min(scales):.2f}–{max(scales):.2f} about their centroid to fit the smaller robot hand, which can "
                   "pull the mapped targets into the object; SoftAct's Stage 2 pulls each pad centre onto the demo's contacts in "
                   "world coordinates (unscaled: the object is the same size for both hands), the other methods follow the scaled "
                   "paths. Load frames with contact on which all touching pads' normals lie within 90° of each other (the pads "
                   f"press on one side of the object): {side_m}.")
        weights = {d.demo.task: d.scene.obj.mass * 9.81 for d in pipe.inputs}
        per_task = {}
        for e in tables["replay"]:
            per_task.setdefault(e["task"], []).append(e["normal_force_median"]["mean"])
        forces = ", ".join(f"{t}: {max(v):.2f} N vs {weights[t]:.2f} N" for t, v in per_task.items() if t in weights)
        out.append(f"  - *Grip force.* The spine finger is soft sideways: its pad's stiffness across the finger is {lo:.0f}–{hi:.0f} N/m "
                   f"(straight to curled by 90°; J K⁻¹ Jᵀ with {pipe.cfg.retarget.hand.joint_stiffness} N·m/rad joints), so a pad "
                   f"pushed a centimetre past the surface presses with {lo / 100:.2f}–{hi / 100:.2f} N; only pads pressed along "
                   "the finger axis (where the spine is stiff) reach newtons. "
                   f"Largest median summed pad force per task vs the object's weight: {forces}. Holding against gravity with "
                   f"μ = {pipe.cfg.contact.friction} needs a summed squeeze of at least weight / μ. A torque-controlled finger "
                   f"cannot simply push harder: its {hc.torque_limit:g} N·m torque limit bounds the sideways force of a straight "
                   f"finger to about {hc.torque_limit / lever:.2f} N (limit / {1e3 * lever:.0f} mm from the first joint to the pad "
                   "centre), less the torque that holds its posture.")
        sens = facts.get("torque_sensitivity") or []
        if sens:
            summary = "; ".join(
                f"× {sc:g} ({sc * hc.torque_limit:g} N·m): " + ", ".join(
                    f"{m} {sum(r['success'] for r in sens if r['scale'] == sc and r['method'] == m)}/"
                    f"{sum(1 for r in sens if r['scale'] == sc and r['method'] == m)}"
                    for m in dict.fromkeys(r["method"] for r in sens))
                for sc in dict.fromkeys(r["scale"] for r in sens))
            out.append(f"  - *Torque limit.* With the torque limit scaled (grip-force check above, successful demos of "
                       f"{len(pipe.inputs)}): {summary}.")
        if per_m.get("softact") and per_m.get("softact_force"):
            a, b = per_m["softact"], per_m["softact_force"]
            out.append("  - *Force feed-forward* (`softact_force`: τ += J_θᵀ F with the demo's squeeze, the closest force the torque "
                       f"limits allow): geometric hold {100 * np.mean([r['geometric_hold_fraction'] for r in b]):.0f} % vs "
                       f"{100 * np.mean([r['geometric_hold_fraction'] for r in a]):.0f} % without, median summed pad force "
                       f"{np.mean([r['normal_force_median'] for r in b]):.2f} N vs {np.mean([r['normal_force_median'] for r in a]):.2f} N, "
                       f"tracking RMSE {1e3 * np.mean([r['tracking_rmse'] for r in b]):.1f} mm vs "
                       f"{1e3 * np.mean([r['tracking_rmse'] for r in a]):.1f} mm (means over tasks and seeds)."
                       + (" In this frictionless quasi-static pad model a pad pushed sideways against a curved surface slides along it."
                          if pipe.cfg.contact.pad_friction == "frictionless" else ""))
    if rows["policy"]:
        losses = []
        for m in pipe.cfg.methods:
            for sd in range(pipe.cfg.policy_seeds):
                marker = pipe.out / "train" / m / f"seed{sd}" / "DONE.json"
                if marker.is_file():
                    r = json.loads(marker.read_text(encoding="utf-8")).get("result", {})
                    if r.get("final_loss") is not None:
                        losses.append((r["final_loss"], r["steps"]))
        pol_rmse = 1e3 * np.mean([r["rmse_target"] for r in rows["policy"]])
        rep_rmse = 1e3 * np.mean([r["tracking_rmse"] for r in rows["replay"]]) if rows["replay"] else float("nan")
        if losses:
            lo_s, hi_s = min(s for _, s in losses), max(s for _, s in losses)
            steps = f"{lo_s}" if lo_s == hi_s else f"{lo_s}–{hi_s}"
            out.append(f"- **Policies.** Each policy here trained for {steps} "
                       f"optimiser steps to a final diffusion loss of {min(x for x, _ in losses):.2g}–{max(x for x, _ in losses):.2g}; "
                       f"their rollouts miss the retargeted targets by {pol_rmse:.1f} mm RMS on average, against {rep_rmse:.1f} mm "
                       "for open-loop replay of the same trajectories. The paper trains 3000 epochs of a 256-512-1024 UNet "
                       "(the `full` preset); policy numbers from a CPU-sized run measure the pipeline more than the method.")
    if not rows["fem"]:
        out.append("- **FEM replay.** Not part of this report: `--replay fem` replays every trajectory in the Newton FEM "
                   "simulator (batched worlds, GPU); on a 2-core CPU one 1 ms step of one hand costs 0.1–0.3 s "
                   "(docs/simulation.md), so the tracking "
                   "numbers above come from the randomised quasi-static hand, not from the FEM hand as in the paper.")
    else:
        info = facts["fem"]
        seeds = sorted({int(r["seed"]) for r in rows["fem"]})
        fc = info.get("config", {})
        subset = (f"retargeting seed{'s' if len(seeds) > 1 else ''} {', '.join(map(str, seeds))} of {pipe.cfg.seeds} "
                  f"(`fem.seeds`; mean ± std in the FEM table is over these)" if len(seeds) < pipe.cfg.seeds else f"all {len(seeds)} retargeting seeds")
        out.append(f"- **FEM replay.** {info['worlds']} trajectories × {info['frames']} frames replayed on {info['device']} "
                   f"(one stage per seed of {info['worlds_per_stage']} worlds; {info['ms_per_step']:.1f} ms per 1 ms step for "
                   f"a stage's worlds{' split across ' + str(info['workers']) + ' CPU processes' if info['workers'] > 1 else ''}), "
                   f"{subset}; tet cells of "
                   f"{1e3 * fc.get('cell', float('nan')):.1f} mm, {fc.get('substeps')} VBD substeps per step. The FEM hand is "
                   "the soft finger around the same spine, with its own weight and dynamics, in free space (no object, so no "
                   "task success there): it measures how well each method's actuation, computed on the quasi-static hand, tracks "
                   "its targets on the soft hand; the last column of the FEM table is the RMS distance between the FEM "
                   "fingertips and the quasi-static hand's under the same actuation, both in free space — the model "
                   "mismatch itself (measured in docs/simulation.md, not in this run: the soft body stiffens the spine, "
                   "so the finger bends about 0.8× as far as the spine alone under the same torque; its weight and the "
                   "spine's 0.1 s lag add less), "
                   + _fem_planning_note(pipe.cfg.retarget.hand.joint_stiffness, fc.get("joint_stiffness")))
        div = facts.get("fem_diverged", [])
        if div:
            by: dict[tuple[str, str], list[int]] = {}
            for d in div:
                by.setdefault((d["method"], d["task"]), []).append(int(d["seed"]))
            out.append(f"  {len(div)} of {info['worlds']} FEM worlds diverged (non-finite state; left out of the FEM table): "
                       + "; ".join(f"{m} on {t}, seed{'s' if len(v) > 1 else ''} {', '.join(map(str, sorted(v)))}"
                                   for (m, t), v in sorted(by.items())) + ".")
            df = facts.get("fem_diverged_facts") or {}
            if df.get("frames"):
                lo, hi = df["command_diverged"]
                kept = df.get("command_kept_max")
                span = f"{min(df['frames'])}" if min(df["frames"]) == max(df["frames"]) else f"{min(df['frames'])}–{max(df['frames'])}"
                checks = ("after settling at the first frame (frame 0) and every " if df.get("checked_after_settle") else "every ")
                when = (f"  They were non-finite by frame {span} (checked {checks}"
                        f"{df['check_every']} frames). Their largest |command| is {lo:.2f}–{hi:.2f} N·m "
                        f"(the hand's limit is {df['torque_limit']:.2f} N·m per joint axis)")
                if kept is None:
                    out.append(when + "; no trajectory of the same task stayed finite.")
                elif lo > kept:
                    out.append(when + f", more than any trajectory of the same task that stayed finite (at most {kept:.2f} N·m).")
                else:
                    out.append(when + f"; trajectories of the same task that stayed finite reach {kept:.2f} N·m.")
    return out


def render(pipe: Pipeline, tables: dict[str, list[dict[str, Any]]], facts: dict[str, Any], figs: Sequence[str]) -> str:
    """The markdown of ``results.md``."""
    cfg = pipe.cfg
    rows = collect(pipe)
    dc = cfg.diffusion
    v = facts["versions"]
    times = facts["stage_seconds"]
    total = sum(t["wall"] for t in times.values())
    total_cpu = sum(t["cpu"] for t in times.values())
    load_wall = sum(t["load_wall"] for t in times.values())
    load = sum(t["load_x_wall"] for t in times.values()) / load_wall if load_wall > 0 else None
    cmd = facts["command"] or ""
    if "--preset quick" in cmd and ("--set" in cmd or "--replay fem" in cmd or "--config" in cmd):
        load_target = (" This run changes the quick preset (the `--set` / `--replay` options above), so its time is not "
                       "held against the preset's target (under 15 min on this 2-core CPU); that is timed by the command "
                       "without them.")
    elif "--preset quick" in cmd:
        met_wall, met_cpu = ("met" if x < 900 else "not met" for x in (total, total_cpu))
        load_target = (f" Target of the quick preset: under 15 min on this 2-core CPU — {met_wall} in wall time "
                       f"({total / 60:.1f} min), {met_cpu} in CPU time ({total_cpu / 60:.1f} min; the run is "
                       "single-threaded apart from short BLAS calls, so its CPU time is about the wall time it needs on an "
                       "otherwise idle machine).")
    else:
        load_target = ""
    fem_workers = (facts.get("fem") or {}).get("workers", 1)
    workers_text = (f" The fem stages' CPU time counts only the pipeline process, not the {fem_workers} worker processes that "
                    "replayed their worlds: their markers predate softact's count of child processes."
                    if fem_workers > 1 and times.get("fem", {}).get("no_children") else "")
    load_text = (f" The machine's 1-minute load average at the end of the stages, weighted by their wall time, was {load:.1f} "
                 f"on its {os.cpu_count()} cores (other jobs shared the CPU)." if load is not None else "")
    cc = cfg.contact
    lines = [
        "# Results: the SoftAct study in simulation (issue 7)",
        "",
        ("Generated by `softact pipeline` (`softact/study/report.py`); rerun the command below to regenerate this page "
        "and its figures (it skips every stage whose configuration, inputs and code are those of its completed run, "
        "and redoes the others and those downstream of them). The study: every retargeting method on every demo and seed → open-loop replay on a randomised "
        "hand (tracking, task success, contact forces) → a dataset of episodes → a diffusion policy per method → "
        "receding-horizon rollouts (task success, tracking)."),
        "",
        "## How it was made",
        "",
        "```",
        facts["command"] or "softact pipeline ...",
        "```",
        "",
        f"Machine: {facts['machine']}. Versions: " + ", ".join(f"{k} {val}" for k, val in v.items()) + ".",
        "",
        (f"Time of the stages (sum over the run folder's completion markers): **{total / 60:.1f} min wall, "
         f"{total_cpu / 60:.1f} min CPU** (wall / CPU per stage kind: "
         + ", ".join(f"{k} {t['wall']:.0f} / {t['cpu']:.0f} s" for k, t in times.items())
         + f"); this invocation took {facts['run_seconds'] / 60:.1f} min wall (less when it resumed completed stages). "
         "CPU time is that of the pipeline process (all its threads) and of the worker processes it waited for; "
         "wall time depends on what else the machine runs." + workers_text + load_text + load_target),
        "",
        (f"Settings: methods {', '.join(cfg.methods)}; {cfg.seeds} seeds for retargeting and replay; {cfg.policy_seeds} policy "
        f"seed(s) per method, each rolled out once per demo on {cfg.eval_hands} randomised hands; datasets of the "
        f"{len(pipe.inputs)} retargeted demos + {cfg.augment.copies} perturbed re-retargeted copies each; UNet down_dims "
        f"{list(dc.policy.down_dims)}, step embedding {dc.policy.diffusion_step_embed_dim}, prediction type "
        f"{dc.policy.prediction_type}, "
        + (f"{cfg.policy_steps} optimiser steps per policy" if cfg.policy_steps else
           f"{dc.train.epochs} epochs{f' (at most {dc.train.max_steps} steps)' if dc.train.max_steps else ''}")
        + f", batch {dc.train.batch_size}, lr {dc.train.lr:g}; the policies observe "
        + ("the contact-resolved fingertips in training as in the rollouts" if cfg.observe_contacts else
           "free-space fingertips in training, contact-resolved ones in the rollouts")
        + f"; evaluation sampler {cfg.eval_sampler}"
        f"{f'-{cfg.eval_steps}' if cfg.eval_steps else ''}; replay hands: joint stiffness ±{100 * cfg.stiffness_scale:.0f} %, "
        f"capsule length ±{100 * cfg.length_scale:.0f} %, base radius ±{100 * cfg.radius_scale:.0f} %. The full config is "
        "`config.json` in the run folder; each stage's own config is its `stage.json`."),
        "",
        "## Methods",
        "",
    ]
    lines += [f"- `{m}` — {METHODS[m]}{_learned_fit(pipe) if m == 'learned' else ''}" for m in cfg.methods]
    lines += ["", "## The hand's torque limit", ""] + _torque_lines(pipe)
    lines += [
        "",
        "## Tasks and their success tests",
        "",
        ("The FEM simulator costs 0.1–0.3 s per 1 ms step of one hand on a 2-core CPU (docs/simulation.md), so success is "
        "judged with a quasi-static contact "
        "model of the spine hand (`softact/study/contact.py`) against the task's object, whose pose follows the demo:"),
        "",
        (f"1. The fingertip is a sphere of radius {1e3 * cc.tip_radius:.0f} mm (the FEM finger's domed tip) on the last capsule; "
        "its centre is the point Stage 2 tracks (the human skeleton fingertip maps to it). It touches the object when the "
        "centre that the commanded actuation reaches in free space is closer than the radius to the surface; the penetration "
        "d, the object normal n and the nearest surface point follow from the object's signed distance. A pad cannot pass "
        "through the object: when that normal has flipped against the previous frame's contact (the free-space centre went "
        "through the object, as a force feed-forward can drive it through a small one), the contact is the first touch on the "
        "path from where the pad rested one frame before, with d the depth below the tangent plane there."),
        (f"2. The normal force N solves the blocked finger's equilibrium against the contact's tangent plane: the object's push "
        "N n adds J_θᵀ N n to the commanded torques, and the pad centre c(τ + J_θᵀ N n) must end N / k_pad below the touching "
        "position (bisection on N; for small depths N = d / (nᵀ C n + 1/k_pad), with C = J_θ K⁻¹ J_θᵀ the finger's Cartesian "
        f"compliance at the pad from the hand Jacobian and the {cfg.retarget.hand.joint_stiffness} N·m/rad joints, in series with a "
        f"{cc.pad_stiffness:.0f} N/m pad, the soft cap). The pad then rests at c(τ + J_θᵀ N n): the **contact-resolved fingertip** "
        "at which tracking is measured."
        + (" **Pad friction: Coulomb stick/slip** (`pad_friction: coulomb`, `coulomb_pad`): a pad that touches gets a stick "
           "point (object frame, where its centre first met the surface) and is an isotropic "
           f"{cc.pad_stiffness:.0f} N/m spring to it; the object's force f on the finger (normal and tangential) solves "
           "c(τ + J_θᵀ f) + f / k_pad = stick point (Newton). The pad **sticks** while ‖f_t‖ ≤ μ f_n; otherwise it **slides** "
           "with f = N (n + μ t̂) on the cone (kinetic) and its stick point moves along the surface; it is released when f_n "
           "would pull. So a pad pushed obliquely onto a curved surface stays where it touched instead of sliding off."
           if cc.pad_friction == "coulomb" else " Pad friction: none in the equilibrium (`pad_friction: frictionless`): a "
           "pad pushed obliquely slides along the surface.")),
        (f"3. A frame **holds** when forces inside friction cones (μ = {cc.friction}, {cc.pyramid_edges}-edge inscribed pyramids) "
        "with normal parts 0 … N_i can balance the required wrench: an LP maximising the wrench scale s (held: s ≥ 1). "
        "While the object is carried the wrench is gravity plus inertia (m(a − g), I α + ω × I ω, from the demo's object "
        "pose); while the bulb is twisted in its socket only the torque about its axis must balance (socket torque 0.02 N·m "
        "plus inertia)."),
        (f"4. A trajectory **succeeds** when it holds on ≥ {100 * cc.hold_fraction:.0f} % of the load frames up to the end of the "
        f"hold phase and the object's pose there is within {100 * cc.position_tolerance:.0f} cm and {cc.angle_tolerance_deg:.0f}° "
        f"of the demo's. The object pose is not simulated: it follows the demo while held and is dropped at the first run of "
        f"more than {cc.max_slip_frames} failing load frames (a carried object falls back to the table, a twisted bulb "
        "stays at its angle), so the pose test fails when a slip interrupts the lift, twist or reorientation."),
        *([(f"5. **Finger bodies** (`finger_bodies: true`, `softact/study/bodies.py`): the capsules of each spine (radius "
            f"{1e3 * cc.body_radius:.0f} mm around the segments between its joints; the fixed base capsule and the last one, "
            "which ends in the pad, excluded) touch the object where their closest point is nearer than the radius; each "
            "touching capsule adds a frictional contact with normal-force bound d / (nᵀ C_x n + 1/k_pad) (the compliance at "
            "that point of the capsule, at the commanded pose) to both LPs. A capsule whose axis has passed into the object "
            "(a pose the blocked finger cannot reach; the object follows the demo, not the hand) is not a contact. Finger "
            "bodies do not move the contact-resolved fingertips.")]
          if cc.finger_bodies else []),
        "",
        ("Tests with known answers (`tests/study/test_contact.py`): an antipodal pinch holds with the analytic margin, one "
        "pad or zero friction or pads all on top do not, the compliance equals an energy minimisation of the spine, a "
        "finger pressed along its axis gives depth × pad stiffness, the required wrench equals the demo's net contact force, "
        "and the drop model fails a 5-frame slip mid-lift but tolerates a 2-frame one; `tests/study/test_contact_resolution.py`: "
        "a touching pad commanded τ + J_θᵀ F presses with F·nᵀCn / (nᵀCn + 1/k_pad), a pad driven through a small sphere stays "
        "on its near side, and the policy plant reports the same contact-resolved fingertips as the trajectory evaluation; "
        "`tests/study/test_friction.py`: a pad pressed onto a plane tilted by θ sticks iff tan θ ≤ μ and slides otherwise with "
        "‖f_t‖ = μ f_n along the plane, a spine pad on a box face moving sideways is dragged along (sticks) until the cone is "
        "reached, then slides; `tests/study/test_strength.py`: the torque-limit formula against hand-computed numbers and "
        "the curl of a finger chain with known bends; `tests/study/test_bodies.py`: the closest point of a segment to a sphere "
        "against the analytic capsule–sphere distance, the compliance across a straight finger, and two fingers squeezing a "
        "sphere between their bodies hold it only with finger bodies on."),
        "",
    ]
    lines += _task_lines(pipe)
    lines += [
        "",
        ("Diagnostics in the tables: *frames held* = fraction of load frames with s ≥ 1; *geometric hold* = the same with "
        f"every touching pad allowed {cc.closure_force:.0f} N (is the contact geometry able to hold at all?); *touching pads* = "
        "mean number of pads in contact over load frames; *pad normal force* = median over load frames of the summed pad "
        "normal forces."),
        "",
        ("**Contact-force error** (`softact/study/forces.py`): per frame and robot finger, the model's pad force N n (force "
        "on the finger) against the demo's contact forces on the human finger that robot finger tracks (summed over that "
        "finger's contacts, split evenly among robot fingers sharing it; palm contacts and untracked fingers are not "
        "attributed); RMS of the vector difference over fingers and the frames up to the end of the hold phase where either "
        "force is non-zero, in N; *relative* divides by the RMS demo force (1 = no better than touching nothing)."),
        "",
        ("**Tracking metrics** (as in `softact compare-retarget`): tracking RMSE = RMS distance of the replayed, "
        "contact-resolved pad centre (where the pad rests against the object; in free space where it touches nothing) to the "
        "method's own target (SoftAct: the mapped human fingertip pulled onto the demo's contacts, each offset by the pad "
        "radius along the object normal; the others: the mapped human fingertip); tracking variance = variance over frames "
        "of the per-frame mean fingertip error; deviation from demo path = RMS distance to the mapped human fingertip. Policy "
        "rollouts observe and are scored on the same contact-resolved pad centres. Mean ± std over seeds (replay) or over "
        "rollouts (policy)."),
        "",
        "## Results",
        "",
        "### Fingertip tracking (open-loop replay on randomised quasi-static hands)",
        "",
    ]
    lines += _table_tracking(tables["replay"]) if tables["replay"] else ["(no replay stage in this run)"]
    for name in figs:
        if name in FIGURES[:2]:
            lines += ["", f"![{name}](figures/{name})"]
    lines += ["", "### Task success (replay and trained policy)", ""]
    lines += _table_success(tables["replay"], tables["policy"]) if tables["replay"] else ["(no replay stage in this run)"]
    lines += ["", "Policies (training through `softact.policy.train`):", ""] + _policy_lines(pipe)
    if tables["policy"]:
        cfg = pipe.cfg
        lines += ["", (f"Evaluation protocol: each method's policy of seed s is rolled out on the demos it was trained on, "
                       f"once per demo on each of {cfg.eval_hands} randomised replay hands (hand e of seed e, the same for every "
                       f"method), {cfg.policy_seeds * cfg.eval_hands} rollouts per task and method. It observes its own "
                       "actuation state and contact-resolved fingertips, and the demo's EE pose and object pose of the frame "
                       "(the arm is commanded externally; the object pose keeps following the demo after the contact model "
                       "drops it), so it is closed-loop in the fingers but paced by the demo's clock. There are no held-out "
                       "demos: the numbers measure how well a policy reproduces its training trajectories on perturbed hands. "
                       "The ± values treat the rollouts as independent; those of one policy share its weights, so the spread "
                       "between policy seeds (per-seed success in the run folder's `eval/<method>/seed<s>/metrics.json`) "
                       "is the honest measure of training variance.")]
    lines += ["", "### Contact-force error against the demonstration", ""]
    lines += _table_forces(tables["replay"], tables["policy"]) if tables["replay"] else ["(no replay stage in this run)"]
    if FIGURES[2] in figs:
        lines += ["", f"![contact forces and geometric hold](figures/{FIGURES[2]})"]
    lines += ["", "### Open-loop replay in the FEM simulator", ""]
    if tables["fem"]:
        lines += _table_fem(tables["fem"])
        if FIGURES[3] in figs:
            lines += ["", f"![FEM tracking RMSE](figures/{FIGURES[3]})"]
    else:
        lines.append("Not run here (`--replay fem`, see below).")
    if facts.get("torque_sensitivity"):
        hc = cfg.retarget.hand
        lines += ["", "### Grip-force check: the hand's torque limit", "",
                  (f"Not part of the study: every demo retargeted once (seed 0) on the nominal hand with its torque limit "
                   f"({hc.torque_limit:g} N·m per bending axis) scaled by {', '.join(f'{x:g}' for x in TORQUE_SCALES)}, open-loop, "
                   "judged by the same contact model (per task: success, frames held, geometric hold, median summed pad force)."), ""]
        lines += table_sensitivity(facts["torque_sensitivity"])
    lines += ["", "## Where our numbers differ from the paper", ""]
    lines += _paper_bullets(tables, facts, rows, pipe)
    lines.append("")
    return "\n".join(lines)
