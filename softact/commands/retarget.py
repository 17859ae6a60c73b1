"""``softact retarget DEMO``: force-aware retargeting of a demo onto the soft hand."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``retarget`` subcommand."""
    p = sub.add_parser("retarget", help="retarget a softact-demo/1 file onto the soft hand",
                       description="Two-stage force-aware retargeting (Stage 1 assignment, Stage 2 refinement + tracking).")
    p.add_argument("demo", help="softact-demo/1 .npz file")
    p.add_argument("-o", "--output", help="output .npz (default: next to the demo, <name>.retarget.npz)")
    p.add_argument("--method", choices=("softact", "kinematic"), help="override the config's method")
    p.add_argument("--config", help="YAML with RetargetConfig values (e.g. configs/retarget.yaml)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override one config field, e.g. --set stage2.delta_max=0.01 (repeatable)")
    p.add_argument("--hand", choices=("quasi-static", "sim"), default="quasi-static",
                   help="robot hand model: the analytic spine model or the Newton FEM simulator")
    p.add_argument("--sim-set", dest="sim_overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="with --hand sim: one setting of the FEM hand (softact.sim.config.HandSimConfig) on top of the "
                        "config's spine, e.g. --sim-set finger.cell=0.008 (m; coarser is faster) or solver.substeps=3 (repeatable)")
    p.add_argument("--sim-device", default=None, help="with --hand sim: Warp device of the FEM hand, e.g. cpu or cuda:0")
    p.add_argument("--plot", help="write a PNG of targets vs achieved fingertip paths")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the retargeter and print its summary."""
    from softact.retarget.cli import run_retarget

    done = run_retarget(
        demo=args.demo, output=args.output, method=args.method, config=args.config,
        overrides=args.overrides, hand=args.hand, plot=args.plot, sim_overrides=args.sim_overrides,
        sim_device=args.sim_device,
    )
    print(done.report())
    return 0
