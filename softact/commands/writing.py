"""``softact writing …``: rigid-hand tactile in-hand writing (train, eval, ablation, calibrate, sysid)."""

from __future__ import annotations

import argparse
import inspect
import json
import sys
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from softact.rigid.writing.training import WritingRunConfig


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``writing`` and its subcommands."""
    p = subparsers.add_parser("writing", help="rigid-hand tactile in-hand writing", description=__doc__)
    sub = p.add_subparsers(dest="writing_command", metavar="SUBCOMMAND")
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])

    def add_config(q: argparse.ArgumentParser, from_run_dir: bool = False) -> None:
        where = "the policy run dir's config.json when it has one, else defaults" if from_run_dir else "defaults"
        q.add_argument("--config", default=None, help=f"YAML preset (e.g. configs/writing_quick.yaml); otherwise {where}")
        q.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                       help="override a config field, e.g. --set ppo.total_timesteps=42000 (repeatable)")

    t = sub.add_parser("train", help="train the PPO finger policy")
    add_config(t)
    t.add_argument("--run-dir", required=True, help="output folder: config.json, checkpoint.pt, history.json, curve.png")
    t.add_argument("--resume", action="store_true",
                   help="continue from RUN_DIR/checkpoint.pt (must exist; config.json is merged, keeping e.g. a clone's bc section)")
    t.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    t.set_defaults(func=_train)

    b = sub.add_parser("bc", help="behaviour-clone the scripted controller into the PPO actor (warm start)")
    add_config(b)
    b.add_argument("--run-dir", required=True, help="output folder in the train format (fine-tune with: train --run-dir RUN_DIR --resume)")
    b.set_defaults(func=_bc)

    e = sub.add_parser("eval", help="evaluate a trained policy (or the hold policy) on a shape")
    add_config(e, from_run_dir=True)
    e.add_argument("--run-dir", default=None, help="training folder holding checkpoint.pt, or 'scripted' (omit for the hold policy)")
    from softact.rigid.writing.trajectories import SHAPES

    e.add_argument("--shape", default="circle", choices=SHAPES, help="target shape (default circle)")
    e.add_argument("--trials", type=int, default=5, help="parallel trials")
    e.add_argument("--seed", type=int, default=0, help="environment seed")
    e.add_argument("--json", action="store_true", help="print metrics as JSON")
    e.add_argument("--out", default=None, metavar="DIR",
                   help="also write metrics.json (per-trial and summary metrics) and config.json (config and arguments) here")
    e.set_defaults(func=_eval)

    a = sub.add_parser("ablation", help="Raw SP vs Compliant SP vs full method (appendix D)")
    add_config(a, from_run_dir=True)
    a.add_argument("--out", required=True, help="output folder for ablation.json and PNG plots")
    a.add_argument("--policy", default=None, help="training folder (or 'scripted') whose policy drives the full method")
    a.add_argument("--policy-compliant", default=None, help="training folder for Compliant SP (default: hold policy)")
    a.add_argument("--policy-raw", default=None, help="training folder for Raw SP (default: hold policy)")
    a.add_argument("--all-shapes", action="store_true", help="also lines, a heart, a figure-eight and a spiral")
    a.add_argument("--trials", type=int, default=5)
    a.add_argument("--steps", type=int, default=140)
    a.add_argument("--seed", type=int, default=0)
    a.add_argument("--json", action="store_true", help="print the summary as JSON")
    a.set_defaults(func=_ablation)

    c = sub.add_parser("calibrate", help="fit per-taxel force curves from a taxel,voltage,force CSV")
    c.add_argument("data", metavar="DATA.csv", help="CSV with header taxel,voltage,force (counts 0-18000, N)")
    c.add_argument("--out", default=None, help="calibration JSON to write (default: DATA.calibration.json); its settings go to OUT.config.json beside it")
    c.add_argument("--outlier-sigma", type=float, default=3.5, help="reject residuals beyond this many robust sigmas")
    c.add_argument("--json", action="store_true", help="print per-taxel results as JSON")
    c.set_defaults(func=_calibrate)

    for name in ("sysid", "fit-gains"):
        s = sub.add_parser(name, help="CMA-ES fit of per-joint Kp, Kd to a recorded trajectory" + (" (alias of sysid)" if name == "fit-gains" else ""))
        s.add_argument("recording", metavar="REAL.npz", help="t (T,) s, target (T,J) rad, measured (T,J) rad[, joint_names]")
        s.add_argument("--config", default=None, help="YAML with SysIdConfig fields")
        s.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                       help="override a SysIdConfig field, e.g. --set max_iterations=50 (repeatable)")
        s.add_argument("--out", default=None, help="write the fitted gains as JSON here, and the settings (SysIdConfig, seed included) as OUT.config.json beside it")
        s.add_argument("--json", action="store_true", help="print per joint kp, kd as JSON")
        s.set_defaults(func=_sysid)

    d = sub.add_parser("synth-data", help="write a synthetic calibration CSV and joint recording to try calibrate/sysid")
    d.add_argument("--out", required=True, help="folder for calibration.csv and joints.npz")
    d.add_argument("--seed", type=int, default=0)
    d.set_defaults(func=_synth)


def _run_config(args: argparse.Namespace) -> WritingRunConfig:
    from softact.config import load_config
    from softact.rigid.writing.training import WritingRunConfig

    return load_config(WritingRunConfig, args.config, args.overrides)


_RUN_SECTIONS = ("env", "ppo", "scripted", "bc")
"""Top-level sections of a run dir's ``config.json`` that are :class:`WritingRunConfig` fields."""


def _policy_run_config(args: argparse.Namespace, specs: list[str | None]) -> tuple[WritingRunConfig, str | None]:
    """The config that evaluates the policies ``specs``: ``--config`` if given, else the first run dir's ``config.json``.

    Without ``--config``, the first of ``specs`` that is a run dir (not None or ``scripted``) and
    holds ``config.json`` supplies the defaults (its ``env``, ``ppo``, ``scripted`` and ``bc``
    sections; other top-level keys are ignored), so a checkpoint trained on the Newton backend or
    with another wrist is evaluated on the task it was trained on; ``--set`` overrides apply on top.
    Which file was used goes to stderr.

    Returns:
        ``(config, config file used or None for the defaults)``.

    Raises:
        ConfigError: The run dir's ``config.json`` is not valid JSON or has fields this version does
            not know (file and field named).
    """
    from pathlib import Path

    from softact.config import config_from_dict, merge_values, parse_overrides
    from softact.errors import ConfigError
    from softact.rigid.writing.training import WritingRunConfig

    if args.config is not None:
        return _run_config(args), args.config
    for spec in specs:
        if spec is None or spec == "scripted":
            continue
        path = Path(spec) / "config.json"
        if not path.is_file():
            continue
        try:
            doc = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise ConfigError(f"{path}: cannot read the run dir's config ({exc}); pass --config") from exc
        if not isinstance(doc, dict):
            raise ConfigError(f"{path}: expected a JSON object with sections {list(_RUN_SECTIONS)}; pass --config")
        data = {k: v for k, v in doc.items() if k in _RUN_SECTIONS}
        source = str(path)
        extra = parse_overrides(args.overrides)
        if extra:
            data = merge_values(data, extra)
            source += " + overrides"
        print(f"config: {path} (the run dir's; no --config given)", file=sys.stderr)
        return config_from_dict(WritingRunConfig, data, source=source), str(path)
    return _run_config(args), None


def _train(args: argparse.Namespace) -> int:
    from softact.rigid.writing.training import train_writing

    cfg = _run_config(args)
    res = train_writing(cfg, args.run_dir, resume=args.resume, progress=not args.no_progress)
    last = [h for h in res.history if h["episode_return"] == h["episode_return"]]
    ret = last[-1]["episode_return"] if last else float("nan")
    print(f"trained to {res.global_step} steps; last mean episodic return {ret:.3f}; outputs in {args.run_dir}")
    return 0


def _bc(args: argparse.Namespace) -> int:
    from softact.rigid.writing.training import bc_writing

    res = bc_writing(_run_config(args), args.run_dir)
    last = res.rounds[-1]
    print(f"cloned the scripted controller from {res.transitions} transitions; last-round MSE {last['round_data_mse']:.4f} "
          f"(action variance {last['action_var']:.4f}); outputs in {args.run_dir}")
    return 0


def _eval(args: argparse.Namespace) -> int:
    from softact.rigid.writing.training import load_policy, rollout

    cfg, config_file = _policy_run_config(args, [args.run_dir])
    agent = load_policy(args.run_dir, cfg)
    r = rollout(cfg.env, agent, shape=args.shape, trials=args.trials, seed=args.seed)
    m = r.metrics()
    if args.out:
        from pathlib import Path

        from softact.config import config_to_dict
        from softact.fileio import write_json_atomic

        out = Path(args.out)
        write_json_atomic(out / "config.json", {
            "command": "writing eval", "config_file": config_file, "overrides": list(args.overrides),
            "run_dir": args.run_dir, "shape": args.shape, "trials": args.trials, "seed": args.seed,
            "config": config_to_dict(cfg),
        })
        write_json_atomic(out / "metrics.json", m)
    if args.json:
        print(json.dumps(m, indent=2))
    else:
        for k, v in m["summary"].items():
            print(f"{k:32s} {v:10.4f}")
    if args.out:
        print(f"wrote {Path(args.out) / 'metrics.json'} and {Path(args.out) / 'config.json'}", file=sys.stderr)
    return 0


def _ablation(args: argparse.Namespace) -> int:
    from softact.rigid.writing.ablation import run_ablation
    from softact.rigid.writing.trajectories import SHAPES
    from softact.rigid.writing.training import load_policy

    cfg, _ = _policy_run_config(args, [args.policy, args.policy_compliant, args.policy_raw])
    policies = {"full": load_policy(args.policy, cfg), "compliant_sp": load_policy(args.policy_compliant, cfg), "raw_sp": load_policy(args.policy_raw, cfg)}
    shapes = SHAPES if args.all_shapes else ("circle",)
    doc = run_ablation(cfg.env, policies, args.out, shapes=shapes, trials=args.trials, steps=args.steps, seed=args.seed)
    summary = {s: {v: doc["results"][s][v]["summary"] for v in doc["results"][s]} for s in doc["results"]}
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(f"{'shape':13s} {'variant':13s} {'contact':>8s} {'force N':>8s} {'err mm':>8s} {'est |Δf| N':>10s}")
        for s, per in summary.items():
            for v, m in per.items():
                print(f"{s:13s} {v:13s} {m['contact_fraction']:8.3f} {m['mean_tip_force_n']:8.3f} {m['rms_tracking_error_mm']:8.3f} {m['estimator_force_error_n']:10.3f}")
        print(f"plots and ablation.json in {args.out}")
    return 0


def _calibrate(args: argparse.Namespace) -> int:
    from pathlib import Path

    from softact.rigid.writing.calibration import fit_taxel, fits_to_json, read_calibration_csv, save_calibration

    from softact.errors import InputError

    data = read_calibration_csv(args.data)
    try:
        # Every taxel is fitted and checked before anything is written.
        fits = [fit_taxel(v, f, taxel=tid, outlier_sigma=args.outlier_sigma) for tid, (v, f) in data.items()]
    except InputError as exc:
        raise InputError(f"{args.data}: {exc}; nothing written") from exc
    out = Path(args.out) if args.out else Path(args.data).with_suffix(".calibration.json")
    save_calibration(out, fits)
    settings = _write_settings(out, {
        "command": "writing calibrate", "data": str(args.data), "out": str(out), "outlier_sigma": args.outlier_sigma,
        "max_rounds": inspect.signature(fit_taxel).parameters["max_rounds"].default,
        "fit": "scipy.optimize.least_squares(method='lm'), three starts; dead zone and c = 0 fits",
    })
    if args.json:
        print(json.dumps(fits_to_json(fits), indent=2))
    else:
        print(f"{'taxel':>5s} {'a':>8s} {'b':>8s} {'c':>8s} {'err %':>7s} | {'a (no dz)':>9s} {'b (no dz)':>9s} {'err %':>7s} {'outliers':>8s}")
        for t in fits:
            print(f"{t.taxel:5d} {t.a:8.4f} {t.b:8.4f} {t.c:8.4f} {t.error_pct:7.2f} | {t.a_nodz:9.4f} {t.b_nodz:9.4f} {t.error_pct_nodz:7.2f} {t.num_outliers:8d}")
        import numpy as np

        print(f"mean error: {np.mean([t.error_pct for t in fits]):.2f} % with dead zone, {np.mean([t.error_pct_nodz for t in fits]):.2f} % without")
        print(f"wrote {out} and {settings}", file=sys.stderr)
    return 0


def _settings_path(out: Path) -> Path:
    """``OUT.config.json`` beside an output file ``OUT.json`` (``cal.json`` → ``cal.config.json``)."""
    return out.with_name(out.stem + ".config.json" if out.suffix == ".json" else out.name + ".config.json")


def _write_settings(out: Path, doc: dict[str, object]) -> Path:
    """Write the settings of a run that produced ``out`` atomically beside it; returns the path."""
    from softact.fileio import write_json_atomic

    path = _settings_path(out)
    write_json_atomic(path, doc)
    return path


def _sysid(args: argparse.Namespace) -> int:
    from softact.config import load_config
    from softact.fileio import write_json_atomic
    from softact.rigid.writing.sysid import SysIdConfig, fit_gains, load_recording

    cfg = load_config(SysIdConfig, args.config, args.overrides)
    rec = load_recording(args.recording)
    fits = fit_gains(rec, cfg)
    doc = {"joints": {f.name: {"kp": f.kp, "kd": f.kd, "rms_error_rad": f.rms_error, "iterations": f.iterations} for f in fits}}
    if args.out:
        from pathlib import Path

        from softact.config import config_to_dict

        write_json_atomic(args.out, doc)
        settings = _write_settings(Path(args.out), {
            "command": f"writing {args.writing_command}", "recording": str(args.recording), "out": str(args.out),
            "config_file": args.config, "overrides": list(args.overrides), "config": config_to_dict(cfg),
        })
        print(f"wrote {args.out} and {settings}", file=sys.stderr)
    if args.json:
        print(json.dumps(doc, indent=2))
    else:
        print(f"{'joint':10s} {'Kp N·m/rad':>11s} {'Kd N·m·s/rad':>13s} {'RMS rad':>9s} {'iters':>6s}")
        for f in fits:
            print(f"{f.name:10s} {f.kp:11.3f} {f.kd:13.3f} {f.rms_error:9.5f} {f.iterations:6d}")
    return 0


def _synth(args: argparse.Namespace) -> int:
    from pathlib import Path

    from softact.rigid.writing.synthetic import write_synthetic_data

    write_synthetic_data(args.out, seed=args.seed)
    out = Path(args.out)
    print(f"wrote {out / 'calibration.csv'} (8 taxels), {out / 'joints.npz'} (gains of Table C2, 1 mrad noise) and "
          f"{out / 'synth_config.json'} (the true parameters)")
    return 0
