"""``softact grasp``: rigid-hand grasp adaptation (GMM/GMR with reliability).

Subcommands:
    ``softact grasp eval --object small_can [--model M.npz] --out DIR`` — develop (or load) a model and
    run one perturbation trial, writing metrics JSON and the config.
    ``softact grasp study [--quick] [--config F.yaml] --out DIR`` — the refinement / reuse /
    corrupted-finger study (resumable), writing tables.md, results.json and PNG plots.
    ``softact grasp hold [--object small_can] [--solver steel] [--friction 1.0]`` — the friction
    check: squeeze, then load the object with its weight and a sweep; prints how far it moved.
"""

from __future__ import annotations

import argparse
import sys
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from softact.rigid.grasp.study import StudyConfig


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``grasp`` command and its subcommands."""
    p = subparsers.add_parser("grasp", help="rigid-hand grasp adaptation learned from corrections (GMM/GMR)")
    sub = p.add_subparsers(dest="grasp_command", metavar="SUBCOMMAND")
    ev = sub.add_parser("eval", help="develop (or load) a model for one object and run a perturbation trial")
    ev.add_argument("--object", default="small_can", help="small_can, big_can, box or ruler")
    ev.add_argument("--model", default=None, help="a stored model (.npz from a study's models/ folder); default: develop Ω2 from scratch")
    ev.add_argument("--phase", default="Omega2", help="which developed model to evaluate when --model is not given (Omega0 … Omega2)")
    ev.add_argument("--config", default=None, help="YAML with StudyConfig values (its learning: section is used)")
    ev.add_argument("--quick", action="store_true", help="short trials (the values of configs/grasp_quick.yaml)")
    ev.add_argument("--plain", action="store_true", help="ignore reliability (α = 1)")
    ev.add_argument("--corrupt-finger", type=int, default=None, help="replace this fingertip's taxels by noise (0 thumb, 1 index, 2 middle)")
    ev.add_argument("--seed", type=int, default=0)
    ev.add_argument("--out", required=True, help="output folder")
    ev.add_argument("overrides", nargs="*", help="KEY=VALUE config overrides, e.g. learning.eval_duration=5")
    ev.add_argument("--set", dest="set_overrides", action="append", default=[], metavar="KEY=VALUE",
                    help="a config override, as the positional ones (repeatable; the form every command takes)")
    ev.set_defaults(func=_eval)
    st = sub.add_parser("study", help="refinement, reuse and corrupted-finger study (Tables 1–2, Fig. 12 shapes)")
    st.add_argument("--config", default=None, help="YAML with StudyConfig values")
    st.add_argument("--quick", action="store_true", help="short trials (configs/grasp_quick.yaml values)")
    st.add_argument("--workers", type=int, default=1, help="processes for the independent developments")
    st.add_argument("--out", required=True, help="output folder (resumes what is already there)")
    st.add_argument("--docs", default=None, help="also write the tables into this markdown file between the study markers")
    st.add_argument("overrides", nargs="*", help="KEY=VALUE config overrides")
    st.add_argument("--set", dest="set_overrides", action="append", default=[], metavar="KEY=VALUE",
                    help="a config override, as the positional ones (repeatable)")
    st.set_defaults(func=_study)
    ho = sub.add_parser("hold", help="friction check: does the squeezed object stay under its weight and a sweep?")
    ho.add_argument("--object", default="small_can", help="small_can, big_can, box or ruler")
    ho.add_argument("--solver", default="steel", help="Newton solver (steel, mujoco, featherstone, xpbd) or numpy (the NumPy stand-in)")
    ho.add_argument("--friction", type=float, default=1.0, help="Coulomb friction coefficient of the pads")
    ho.add_argument("--dt", type=float, default=None, help="Newton substep, s (default: the NewtonSimConfig default)")
    ho.add_argument("--no-pads", action="store_true", help="fingertip spheres rigid on the distal links (no soft pads)")
    ho.add_argument("--out", default=None, help="also write result.json (SI: m, m/s; see docs/grasp.md) and config.json into this folder")
    ho.add_argument("--json", action="store_true", help="print the result as JSON in SI units (m, m/s) instead of the table in mm")
    ho.set_defaults(func=_hold)
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])


def _load(args: argparse.Namespace) -> StudyConfig:
    from softact.config import load_config
    from softact.rigid.grasp.study import QUICK_OVERRIDES, StudyConfig

    quick = list(QUICK_OVERRIDES) if args.quick else []
    return load_config(StudyConfig, args.config, quick + list(args.overrides) + list(args.set_overrides))


def _eval(args: argparse.Namespace) -> int:
    from pathlib import Path

    from softact.config import config_to_dict
    from softact.fileio import write_json_atomic
    from softact.rigid.grasp.learning import GraspLab
    from softact.rigid.grasp.objects import get_object
    from softact.errors import InputError
    from softact.rigid.grasp.study import PHASES, load_model

    cfg = _load(args)
    # Every input is checked before the simulator is built or a model developed (minutes on Newton).
    if args.corrupt_finger is not None and args.corrupt_finger not in (0, 1, 2):
        raise InputError(f"--corrupt-finger: expected 0 (thumb), 1 (index) or 2 (middle), got {args.corrupt_finger}")
    if args.model is None and args.phase not in PHASES:
        raise InputError(f"--phase: expected one of {PHASES}, got {args.phase!r}")
    obj = get_object(args.object)
    model = load_model(Path(args.model)) if args.model is not None else None
    lab = GraspLab(obj, cfg.learning, args.seed)
    if model is None:
        model = lab.develop(rounds=int(args.phase[5]))[args.phase]
    metrics = lab.evaluate(model, augmented=not args.plain, corrupt_finger=args.corrupt_finger)
    out = Path(args.out)
    write_json_atomic(out / "config.json", {"study": config_to_dict(cfg), "object": args.object, "model": args.model, "phase": args.phase, "plain": args.plain, "corrupt_finger": args.corrupt_finger, "seed": args.seed})
    write_json_atomic(out / "metrics.json", metrics)
    print(format_metrics(metrics))
    print(f"wrote {out / 'metrics.json'} (units as above) and {out / 'config.json'}", file=sys.stderr)
    return 0


METRIC_UNITS = {
    "rom_thumb_opposition": ("deg", "range of motion of the thumb opposition joint"),
    **{f"rom_{g}": ("deg", f"range of motion, {g}: sum of its two flexion joints' ranges") for g in ("thumb", "index", "middle")},
    "time_in_fc": ("%", "time in force closure (all samples)"),
    "contact_error": ("sensor units", "mean ‖s − ŝ‖₁ over the fingertips"),
    "shakiness": ("deg/s", "mean |θ̇| − |θ̇ smoothed over 0.4 s|"),
    "kept": ("fraction", "samples within the model (λ ≥ exp(−½β²))"),
    "dropped": ("0/1", "whether the object was dropped (1 in the JSON)"),
}
"""Unit and meaning of each key of :func:`~softact.rigid.grasp.learning.trace_metrics` (the keys of
``grasp eval``'s ``metrics.json``, whose values are in these units: the paper's, not SI). Only the
printout uses it; the library returns plain numbers (units in docs/grasp.md)."""


def format_metrics(metrics: dict[str, float]) -> str:
    """Human-readable lines of ``grasp eval`` metrics: name, value, unit and meaning (:data:`METRIC_UNITS`)."""
    lines = []
    for key, value in metrics.items():
        unit, meaning = METRIC_UNITS.get(key, ("", ""))
        if key == "dropped":
            lines.append(f"{key:>22s}  {'yes' if value else 'no':>8s}  {'':12s}  {meaning}")
        elif key == "time_in_fc":
            lines.append(f"{key:>22s}  {value:8.1f}  {unit:12s}  {meaning}")
        else:
            lines.append(f"{key:>22s}  {value:8.3f}  {unit:12s}  {meaning}")
    return "\n".join(lines)


def format_hold(result: dict, *, friction: float, tolerance: float) -> str:
    """Human-readable lines of a :class:`~softact.rigid.grasp.hold.HoldResult` (SI dict) in mm, mm/s and sensor units."""
    s = ", ".join(f"{v:.1f}" for v in result["s_loaded"])
    rows = [
        ("sag", f"{result['sag'] * 1e3:.2f} mm", "downward displacement during the load (negative: upward)"),
        ("creep rate", f"{result['creep_rate'] * 1e3:.2f} mm/s", "downward speed over the last half of the load"),
        ("drift", f"{result['drift'] * 1e3:.2f} mm", "largest distance from where the object was when loaded"),
        ("mean s", f"{s}", "fingertip pressures (thumb, index, middle), sensor units"),
        ("dropped", "yes" if result["dropped"] else "no", "reported by the simulator"),
        ("held", "yes" if result["held"] else "no", f"sag below {tolerance * 1e3:g} mm and not dropped (μ = {friction:g})"),
    ]
    return "\n".join(f"{name:>11s}  {value:>18s}  {meaning}" for name, value, meaning in rows)


def _study(args: argparse.Namespace) -> int:
    from pathlib import Path

    from softact.rigid.grasp.study import Study, check_docs_markers, write_docs_tables

    cfg = _load(args)
    if args.docs:
        check_docs_markers(Path(args.docs))  # before the study, which can take hours, not after it
    results = Study(cfg, args.out, progress=True, workers=args.workers).run()
    if args.docs:
        write_docs_tables(Path(args.docs), Path(args.out), results)
    print((Path(args.out) / "tables.md").read_text(encoding="utf-8"))
    return 0


def _hold(args: argparse.Namespace) -> int:
    import dataclasses
    import json
    from pathlib import Path

    from softact.errors import InputError
    from softact.fileio import write_json_atomic
    from softact.rigid.grasp.hold import HOLD_TOLERANCE, hold_trial
    from softact.rigid.grasp.newton_sim import SOLVERS, NewtonSimConfig
    from softact.rigid.grasp.objects import get_object
    from softact.rigid.grasp.sim import PenaltyGraspSim, SimConfig

    obj = get_object(args.object)
    sim_cfg = SimConfig(friction=args.friction, gravity=(0.0, 0.0, 0.0))
    config: dict = {"object": args.object, "solver": args.solver, "sim": dataclasses.asdict(sim_cfg)}
    if args.solver == "numpy":
        sim = PenaltyGraspSim(sim_cfg)
    elif args.solver in SOLVERS:
        from softact.rigid.grasp.newton_sim import NewtonGraspSim

        kw: dict = {"solver": args.solver, "compliant_pads": not args.no_pads}
        if args.dt is not None:
            kw["dt"] = args.dt
        ncfg = NewtonSimConfig(**kw)
        config["newton"] = dataclasses.asdict(ncfg)
        sim = NewtonGraspSim(sim_cfg, newton_config=ncfg)
    else:
        raise InputError(f"--solver: expected numpy or one of {SOLVERS}, got {args.solver!r}")
    tolerance = HOLD_TOLERANCE
    result = dataclasses.asdict(hold_trial(sim, obj, tolerance=tolerance))
    if args.out:
        write_json_atomic(Path(args.out) / "config.json", config)
        write_json_atomic(Path(args.out) / "result.json", result)
    if args.json:
        print(json.dumps(result))
    else:
        print(f"hold trial: {args.object}, solver {args.solver}, μ = {args.friction:g}")
        print(format_hold(result, friction=args.friction, tolerance=tolerance))
    return 0
