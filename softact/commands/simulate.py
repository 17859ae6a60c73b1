"""``softact simulate`` (run a scene, write an animation and a final-state PNG) and
``softact sim-controller`` (record low-level controller data, fit the inverse model)."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``simulate`` and ``sim-controller`` commands."""
    p = subparsers.add_parser(
        "simulate",
        help="run a soft-hand scene and render it (GIF + PNG)",
        description="Run a soft-hand scene on the Newton/VBD simulator and write an animation (GIF), a PNG of the "
        "final state, the observations (NPZ) and the config (JSON) to --out.",
    )
    p.add_argument("--scene", default="grasp", help="built-in scene (grasp, curl, drop) or a YAML scene file (default grasp)")
    p.add_argument("--duration", type=float, default=None, help="simulated time, s (default: the scene's)")
    p.add_argument("--out", type=Path, default=Path("runs/simulate"), help="output folder (default runs/simulate)")
    p.add_argument("--fps", type=float, default=25.0, help="animation frames per simulated second (default 25)")
    p.add_argument("--device", default=None, help="Warp device, e.g. cpu or cuda:0")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scene field, e.g. --set hand.friction=0.0 (repeatable)")
    p.set_defaults(func=_simulate)

    c = subparsers.add_parser(
        "sim-controller",
        help="record random-actuation fingertip data and fit the low-level inverse model",
        description="Low-level controller (appendix G): settle one simulated finger under random actuations, plot "
        "the displacement cloud, train an inverse model (displacement -> actuation) and report its held-out error "
        "in mm. Writes dataset.npz, dataset.png, inverse_model.pt, metrics.json and config.json to --out.",
    )
    c.add_argument("--out", type=Path, default=Path("runs/sim_controller"), help="output folder")
    c.add_argument("--config", type=Path, default=None, help="YAML of HandSimConfig fields (e.g. configs/sim.yaml)")
    c.add_argument("--samples", type=int, default=None, help="random actuations to record (default 4096)")
    c.add_argument("--dataset", type=Path, default=None, help="reuse a recorded dataset.npz instead of recording")
    c.add_argument("--verify", type=int, default=0, help="held-out targets to re-simulate under the inverse model")
    c.add_argument("--no-plot", action="store_true", help="skip the PNG (no matplotlib on the machine)")
    c.add_argument("--device", default=None, help="Warp device, e.g. cpu or cuda:0")
    c.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a ControllerConfig field, e.g. --set epochs=200")
    c.set_defaults(func=_controller)


def _simulate(args: argparse.Namespace) -> int:
    import numpy as np

    from softact.sim.scenes import run_scene_to_folder

    rec = run_scene_to_folder(args.scene, args.duration, args.out, args.fps, args.device, args.overrides)
    print(f"simulated {rec.times[-1]:.3f} s; fingertips (m): {np.round(rec.fingertips[-1], 4).tolist()}")
    if rec.objects.shape[1]:
        print(f"object height (m): start {rec.objects[0, 0, 2]:.4f}, end {rec.objects[-1, 0, 2]:.4f}")
    print(f"outputs in {args.out}")
    return 0


def _controller(args: argparse.Namespace) -> int:
    import json

    from softact.config import config_from_dict, load_config, parse_overrides
    from softact.sim import controller as ctl
    from softact.sim.config import HandSimConfig

    hand_cfg = load_config(HandSimConfig, args.config) if args.config else HandSimConfig()
    over = parse_overrides(args.overrides)
    if args.samples is not None:
        over["samples"] = args.samples
    ctrl = config_from_dict(ctl.ControllerConfig, over, source="--set")
    metrics = ctl.run_controller(hand_cfg, ctrl, args.out, dataset=args.dataset, verify=args.verify,
                                 plot=not args.no_plot, device=args.device)
    print(json.dumps(metrics, indent=2))
    return 0
