"""``softact pipeline DEMO... --out runs/NAME``: the whole study (retarget → dataset → policy → evaluation), resumable."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``pipeline`` subcommand."""
    p = sub.add_parser(
        "pipeline", help="the SoftAct study: every method x seed retargeted, replayed, trained on and evaluated",
        description="For each method and seed: retarget every demo, replay open loop on a randomised hand (tracking, task "
        "success, contact forces), build a dataset, train a diffusion policy, roll it out; then write a report. Every stage "
        "writes a config and an atomic completion marker, so a rerun resumes where it stopped.",
    )
    p.add_argument("demos", nargs="+", help="softact-demo/1 files made by softact make-demo")
    p.add_argument("--out", required=True, help="run folder, e.g. runs/quick")
    p.add_argument("--preset", choices=("quick", "full"), default="quick",
                   help="configs/pipeline_<preset>.yaml: quick = 2-core CPU in under 15 minutes, full = the paper's settings (GPU)")
    p.add_argument("--config", help="YAML with PipelineConfig values (instead of the preset)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a field, e.g. --set seeds=3 or --set diffusion.train.epochs=5 (repeatable)")
    p.add_argument("--replay", choices=("quasi-static", "fem"), default=None,
                   help="fem: also replay every retargeted trajectory in the Newton FEM simulator (batched worlds; GPU when present)")
    p.add_argument("--stages", default=None, metavar="LIST",
                   help="comma-separated stage kinds to run (default all): retarget,replay,dataset,train,eval,fem,report")
    p.add_argument("--docs", default=None, metavar="DIR", help="also write results.md and figures/results_*.png into DIR (e.g. docs)")
    p.add_argument("--threads", type=int, default=None, help="torch CPU threads (same as --set torch_threads=N)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Load the config, run the pipeline and print where the report went."""
    import shlex
    from pathlib import Path

    from softact.config import load_config
    from softact.study.pipeline import STAGES, Pipeline, PipelineConfig

    path = args.config or Path(__file__).resolve().parents[2] / "configs" / f"pipeline_{args.preset}.yaml"
    overrides = list(args.overrides) + ([f"replay={args.replay}"] if args.replay else []) + \
        ([f"torch_threads={args.threads}"] if args.threads is not None else [])
    cfg = load_config(PipelineConfig, path, overrides)
    stages = tuple(s.strip() for s in args.stages.split(",") if s.strip()) if args.stages else STAGES
    command = "softact pipeline " + " ".join(shlex.quote(a) for a in _argv(args))
    result = Pipeline(args.demos, cfg, args.out, command=command, docs=args.docs).run(stages)
    ran = sum(r.ran for r in result["records"])
    print(f"pipeline: {ran} stages run, {len(result['records']) - ran} already complete, {result['seconds'] / 60:.1f} min")
    if result["report"] is not None:
        print(f"wrote {result['report']}" + (f" and {Path(args.docs) / 'results.md'}" if args.docs else ""))
    return 0


def _argv(args: argparse.Namespace) -> list[str]:
    """The command's arguments, normalised (for the report's command line).

    ``--stages`` is left out: stages resume from the run folder, so the command without it
    reproduces the run (a partial invocation such as ``--stages report`` only re-renders it).
    """
    out = list(args.demos) + ["--out", args.out]
    if args.config:
        out += ["--config", args.config]
    else:
        out += ["--preset", args.preset]
    for o in args.overrides:
        out += ["--set", o]
    for flag in ("replay", "docs", "threads"):
        value = getattr(args, flag)
        if value is not None:
            out += [f"--{flag}", str(value)]
    return out
