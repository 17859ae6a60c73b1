"""``softact make-hand``: generate a human right-hand template mesh (``softact-hand/1``)."""

from __future__ import annotations

import argparse


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``make-hand`` parser."""
    p = subparsers.add_parser(
        "make-hand",
        help="generate a watertight right-hand template mesh with a 21-joint skeleton",
        description="Generate a hand template. --preset small|template reproduces the shipped meshes; "
        "other options override the preset's fields.",
    )
    p.add_argument("-o", "--output", required=True, help="output .npz path")
    p.add_argument("--preset", choices=("template", "small"), default="template", help="base configuration")
    p.add_argument("--vertices", type=int, default=None, help="target vertex count")
    p.add_argument("--scale", type=float, default=None, help="uniform size scale (1 = 18.7 cm hand)")
    p.add_argument("--jitter", type=float, default=None, help="relative random variation of segment sizes")
    p.add_argument("--seed", type=int, default=None, help="seed of the jitter")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Generate, verify and save the hand with its config JSON next to it."""
    import dataclasses
    from pathlib import Path

    from softact.fileio import write_json_atomic
    from softact.synth.hand import SMALL_HAND, TEMPLATE_HAND, make_hand
    from softact.synth.meshops import mesh_topology

    cfg = SMALL_HAND if args.preset == "small" else TEMPLATE_HAND
    changes = {k: v for k, v in (("num_vertices", args.vertices), ("scale", args.scale), ("jitter", args.jitter), ("seed", args.seed)) if v is not None}
    if changes:
        from softact.config import config_from_dict, config_to_dict

        cfg = config_from_dict(type(cfg), {**config_to_dict(cfg), **changes}, source="command line")
    hand = make_hand(cfg)
    out = Path(args.output)
    hand.save(out)
    topo = mesh_topology(hand.vertices, hand.faces)
    write_json_atomic(out.with_suffix(".json"), {"command": "make-hand", "preset": args.preset, "config": dataclasses.asdict(cfg), "topology": dataclasses.asdict(topo)})
    print(f"{out}: {hand.num_vertices} vertices, {len(hand.faces)} faces, Euler characteristic {topo.euler_characteristic}, "
          f"volume {topo.signed_volume * 1e6:.0f} cm³")
    return 0
