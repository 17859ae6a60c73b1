"""``softact validate-sim``: physics checks of the soft-hand simulator against analytic answers."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``validate-sim`` command."""
    p = subparsers.add_parser(
        "validate-sim",
        help="check the FEM simulator against analytic solutions",
        description="Physics validation of the Newton/VBD soft-hand simulator.",
    )
    sub = p.add_subparsers(dest="check", metavar="CHECK", required=True)
    c = sub.add_parser(
        "cantilever",
        help="tip deflection of a clamped beam under gravity vs Euler-Bernoulli qL^4/(8EI)",
        description="Simulate a beam clamped at x=0 sagging under gravity until static and compare its tip "
        "deflection with Euler-Bernoulli qL^4/(8EI). Linear tets at nu=0.48 lock, so expect ratios below 1 "
        "that approach 1 as --cell shrinks (finer cells also need more --substeps/--iterations).",
    )
    c.add_argument("--length", type=float, default=0.06, help="beam length L along x, m (default 0.06)")
    c.add_argument("--width", type=float, default=0.01, help="beam width W along y, m (default 0.01)")
    c.add_argument("--height", type=float, default=0.01, help="beam height H along z, m (default 0.01)")
    c.add_argument("--cell", type=float, default=0.005, help="tet grid cell size, m (default 0.005)")
    c.add_argument("--youngs-modulus", type=float, default=127e3, help="E, Pa (default 127e3)")
    c.add_argument("--poisson-ratio", type=float, default=0.48, help="nu (default 0.48)")
    c.add_argument("--density", type=float, default=1000.0, help="kg/m^3 (default 1000)")
    c.add_argument("--dt", type=float, default=1e-3, help="step, s (default 1e-3)")
    c.add_argument("--substeps", type=int, default=5, help="VBD substeps per step (default 5)")
    c.add_argument("--iterations", type=int, default=10, help="VBD iterations per substep (default 10)")
    c.add_argument("--max-duration", type=float, default=2.0, help="longest simulated settling time, s (default 2)")
    c.add_argument("--device", default=None, help="Warp device, e.g. cpu or cuda:0 (default: Warp's default)")
    c.add_argument("--json", action="store_true", help="print the result as JSON")
    c.set_defaults(func=_cantilever)
    f = sub.add_parser(
        "finger",
        help="one finger's torque-driven bend and own-weight sag, per substep count",
        description="Settle one finger (gravity off) under tau_x on every joint and compare the fingertip "
        "displacement with the bare quasi-static spine; settle it horizontal under its own weight and report the "
        "tip's sag. Repeated for each --substeps value, to check that the solver settings are converged for the "
        "mesh (compare against the largest substep count).",
    )
    _add_finger_args(f)
    f.add_argument("--substeps", type=int, nargs="+", default=None, help="VBD substeps per step (several: a sweep)")
    f.add_argument("--iterations", type=int, default=None, help="VBD iterations per substep (default: the config's)")
    f.add_argument("--bend-torque", type=float, default=0.01,
                   help="tau_x on every joint, N·m (default 0.01; above finger.torque_limit the limit is raised to it)")
    f.add_argument("--device", default=None, help="Warp device, e.g. cpu or cuda:0 (default: Warp's default)")
    f.add_argument("--json", action="store_true", help="print the results as a JSON list")
    f.set_defaults(func=_finger)
    k = sub.add_parser(
        "stiffness",
        help="fit the quasi-static spine's joint stiffness to the FEM finger (planning-model calibration)",
        description="Settle one FEM finger (gravity off) under equal torques on every joint (flexion, side and both "
        "axes, per --torques magnitude) and fit the joint stiffness of the quasi-static spine model whose "
        "fingertips match best. Retargeting on the fitted stiffness (--set hand.joint_stiffness=K) plans for the "
        "finger the soft body stiffens. --out writes the fitted hand as a RetargetConfig YAML fragment and the fit "
        "as JSON beside it.",
    )
    _add_finger_args(k)
    k.add_argument("--torques", type=float, nargs="+", default=None,
                   help="torque magnitudes on every joint, N·m (default 0.02 0.04 0.06 0.08)")
    k.add_argument("--out", default=None, help="write the calibrated hand here (YAML, 'hand:' of RetargetConfig)")
    k.add_argument("--device", default=None, help="Warp device, e.g. cpu or cuda:0 (default: Warp's default)")
    k.add_argument("--json", action="store_true", help="print the fit as JSON")
    k.set_defaults(func=_stiffness)


def _add_finger_args(p: argparse.ArgumentParser) -> None:
    """The finger options of the ``finger`` and ``stiffness`` checks (read by :func:`_hand_and_finger`)."""
    p.add_argument("--config", default=None, help="HandSimConfig YAML whose finger, material and solver are used")
    p.add_argument("--cell", type=float, default=None, help="finger mesh cell, m (default: the config's)")
    p.add_argument("--mesh", default=None, help="finger mesh file (.obj/.npz) instead of the built-in rounded cylinder")


def _cantilever(args: argparse.Namespace) -> int:
    import json

    from softact.errors import ConfigError, InputError
    from softact.sim.warp_setup import init_warp
    from softact.sim.cantilever import simulate_cantilever
    from softact.sim.config import MaterialConfig, SolverConfig

    init_warp()
    try:
        material = MaterialConfig(youngs_modulus=args.youngs_modulus, poisson_ratio=args.poisson_ratio, density=args.density)
        solver = SolverConfig(dt=args.dt, substeps=args.substeps, iterations=args.iterations)
    except ConfigError as exc:
        raise InputError(f"validate-sim cantilever: {exc}") from exc
    r = simulate_cantilever(args.length, args.width, args.height, args.cell, material=material, solver=solver,
                            max_duration=args.max_duration, device=args.device)
    if args.json:
        print(json.dumps(r.to_dict(), indent=2))
    else:
        print(f"beam {r.length * 1e3:g} x {r.width * 1e3:g} x {r.height * 1e3:g} mm, cells {r.cells}, "
              f"{r.num_nodes} nodes, {r.num_tets} tets, {r.substeps} substeps x {r.iterations} iterations per {r.dt * 1e3:g} ms")
        print(f"simulated tip deflection : {r.tip_deflection * 1e3:.3f} mm"
              f"{'' if r.settled else '  (NOT settled within --max-duration)'}")
        print(f"Euler-Bernoulli qL^4/8EI : {r.euler_bernoulli * 1e3:.3f} mm")
        print(f"ratio sim / EB           : {r.ratio:.3f}")
    return 0


def _hand_and_finger(args: argparse.Namespace, check: str) -> tuple[Any, Any]:
    """The ``--config`` hand and its finger with ``--cell`` / ``--mesh`` applied (``InputError`` naming the check)."""
    import dataclasses

    from softact.config import load_config
    from softact.errors import ConfigError, InputError
    from softact.sim.config import HandSimConfig

    try:
        cfg = load_config(HandSimConfig, args.config)
        finger = cfg.finger
        if args.cell is not None:
            finger = dataclasses.replace(finger, cell=args.cell)
        if args.mesh is not None:
            finger = dataclasses.replace(finger, mesh=args.mesh)
    except ConfigError as exc:
        raise InputError(f"validate-sim {check}: {exc}") from exc
    return cfg, finger


def _finger(args: argparse.Namespace) -> int:
    import dataclasses
    import json
    import math

    from softact.errors import ConfigError, InputError
    from softact.sim.finger_check import check_finger
    from softact.sim.warp_setup import init_warp

    if not (math.isfinite(args.bend_torque) and args.bend_torque != 0):
        raise InputError(f"--bend-torque: expected a non-zero finite torque, N·m, got {args.bend_torque}")
    init_warp()
    cfg, finger = _hand_and_finger(args, "finger")
    try:
        solver = cfg.solver
        if args.iterations is not None:
            solver = dataclasses.replace(solver, iterations=args.iterations)
        substeps = args.substeps or [solver.substeps]
        solvers = [dataclasses.replace(solver, substeps=s) for s in substeps]
    except ConfigError as exc:
        raise InputError(f"validate-sim finger: {exc}") from exc
    results = [check_finger(finger, s, bend_torque=args.bend_torque, device=args.device).to_dict() for s in solvers]
    if args.json:
        print(json.dumps(results, indent=2))
        return 0
    r0 = results[0]
    print(f"finger {r0['mesh'] or 'built-in'}, cell {r0['cell'] * 1e3:g} mm: {r0['num_nodes']} nodes, {r0['num_tets']} tets, "
          f"soft body {r0['soft_mass'] * 1e3:.2f} g; bend torque {r0['bend_torque'] * 1e3:g} mN·m on every joint")
    print("substeps x iterations | bend mm | quasi-static mm | ratio | sag mm")
    for r in results:
        print(f"{r['substeps']:>8d} x {r['iterations']:<10d} | {r['bend'] * 1e3:7.3f} | {r['bend_quasi_static'] * 1e3:15.3f} | "
              f"{r['bend_ratio']:.3f} | {r['sag'] * 1e3:.3f}")
    return 0


def _stiffness(args: argparse.Namespace) -> int:
    import json

    from softact.sim.calibrate import AXES, fit_joint_stiffness, write_calibrated_hand
    from softact.sim.warp_setup import init_warp

    init_warp()
    cfg, finger = _hand_and_finger(args, "stiffness")
    kwargs = {} if args.torques is None else {"torques": tuple(args.torques)}
    fit = fit_joint_stiffness(finger, cfg.solver, device=args.device, **kwargs)
    if args.out:
        write_calibrated_hand(args.out, fit, finger, num_fingers=cfg.num_fingers, base_radius=cfg.base_radius,
                              source={"command": "validate-sim stiffness", "config": args.config, "cell": finger.cell,
                                      "mesh": finger.mesh, "device": args.device})
    if args.json:
        print(json.dumps(fit.to_dict(), indent=2))
        return 0
    print(f"finger {finger.mesh or 'built-in'}, cell {finger.cell * 1e3:g} mm, joints {fit.joint_stiffness:g} N·m/rad")
    print("torque N·m | axes | FEM bend mm | quasi-static bend mm")
    for i, m in enumerate(fit.torques):
        for j, axis in enumerate(AXES):
            p = i * len(AXES) + j
            print(f"{m:10.3f} | {axis:>4} | {fit.bend_fem[p] * 1e3:11.2f} | {fit.bend_quasi_static[p] * 1e3:20.2f}")
    print("secant stiffness per torque (N·m/rad): " + ", ".join(f"{m:g}: {s:.4f}" for m, s in zip(fit.torques, fit.secant_stiffness)))
    print(f"effective joint stiffness: {fit.effective_stiffness:.4f} N·m/rad; RMS fingertip error "
          f"{fit.rms_error_physical * 1e3:.2f} mm at {fit.joint_stiffness:g} -> {fit.rms_error_fitted * 1e3:.2f} mm fitted")
    print(f"plan with it: softact retarget DEMO --set hand.joint_stiffness={fit.effective_stiffness:.4f}"
          + (f"  (or --config {args.out})" if args.out else ""))
    if args.out:
        print(f"wrote {args.out} and {Path(args.out).with_suffix('.json')}")
    return 0
