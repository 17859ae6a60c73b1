"""``softact make-demo``: script a virtual human demonstration (``softact-demo/1``)."""

from __future__ import annotations

import argparse


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``make-demo`` parser."""
    p = subparsers.add_parser(
        "make-demo",
        help="script a virtual demonstration (hand mesh, skeleton, object, contacts and forces)",
        description="Script a virtual human demonstration of TASK and write it as softact-demo/1. "
        "Tasks: power_grasp_cylinder, tripod_pinch_sphere, bulb_twist, box_reorient.",
    )
    p.add_argument("task", help="task name")
    p.add_argument("-o", "--output", required=True, help="output .npz path")
    p.add_argument("--hand", default="template", help="'template', 'small' or a softact-hand/1 .npz (default: template)")
    p.add_argument("--fps", type=float, default=60.0, help="frame rate, 1/s (default 60)")
    p.add_argument("--duration", type=float, default=3.0, help="length, s (default 3)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--preview", default=None, help="also write a PNG of the middle hold frame here")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Build the demo, save it atomically with its config JSON next to it, optionally a preview."""
    import logging
    from pathlib import Path

    from softact.demo import save_demo
    from softact.fileio import write_json_atomic
    from softact.synth import make_demo

    log = logging.getLogger("softact.make_demo")
    demo = make_demo(args.task, hand=args.hand, fps=args.fps, duration=args.duration, seed=args.seed)
    out = Path(args.output)
    save_demo(demo, out)
    write_json_atomic(
        out.with_suffix(".json"),
        {"command": "make-demo", "task": args.task, "hand": str(args.hand), "fps": args.fps,
         "duration": args.duration, "seed": args.seed, "frames": demo.num_frames,
         "vertices": demo.num_vertices, "contacts": int(len(demo.contact_frame))},
    )
    if args.preview:
        from softact.synth.preview import render_frame
        from softact.synth.virtual_demo import hold_frame

        render_frame(demo, hold_frame(demo), args.preview)
    log.info("wrote %s", out)
    print(f"{out}: task {args.task}, {demo.num_frames} frames at {demo.fps:g} fps, {demo.num_vertices} hand vertices, "
          f"{len(demo.contact_frame)} contacts")
    return 0
