"""CLI subcommands, one module each, discovered by :mod:`softact.cli`.

Each module defines ``register(subparsers) -> None`` that adds its parser(s) and sets
``func=<callable taking the parsed args and returning an exit code>`` via ``set_defaults``.
Modules import only the standard library at top level; heavy packages (numpy is fine; torch,
warp, newton are not) are imported inside the function that runs the command.
"""
