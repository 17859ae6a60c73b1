"""``softact compare-retarget DEMO...``: retargeting methods compared by open-loop replay."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``compare-retarget`` subcommand."""
    p = sub.add_parser(
        "compare-retarget", help="compare SoftAct, its ablations, kinematic and learned retargeting",
        description="Retarget each demo with every method and seed, replay open loop on a randomised hand, "
        "and write metrics.json, results.md and tracking_rmse.png.",
    )
    p.add_argument("demos", nargs="+", help="softact-demo/1 files")
    p.add_argument("--out", required=True, help="output folder (e.g. runs/compare)")
    p.add_argument("--config", help="YAML with CompareConfig values (retarget settings under 'retarget')")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a field, e.g. --set seeds=3 or --set retarget.stage2.delta_max=0.01")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the comparison and print the table."""
    from pathlib import Path

    from softact.config import config_to_dict, load_config
    from softact.fileio import write_json_atomic
    from softact.study.compare import CompareConfig, compare_methods

    cfg = load_config(CompareConfig, args.config, args.overrides)
    out = Path(args.out)
    write_json_atomic(out / "config.json", config_to_dict(cfg))
    compare_methods(list(args.demos), cfg, out)
    print((out / "results.md").read_text(encoding="utf-8"))
    print(f"wrote {out / 'metrics.json'}, {out / 'results.md'}, {out / 'tracking_rmse.png'}")
    return 0
