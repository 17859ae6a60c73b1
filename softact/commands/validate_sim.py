"""``softact validate-sim``: physics checks of the soft-hand simulator against analytic answers."""

from __future__ import annotations

import argparse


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
