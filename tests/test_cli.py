"""The CLI stays light: parsing and `--help` import no heavy packages."""

from __future__ import annotations

import subprocess
import sys


def test_parser_imports_no_heavy_packages() -> None:
    """Building the parser (every subcommand registered) does not import torch, warp or newton."""
    code = (
        "import sys; from softact.cli import build_parser; build_parser(); "
        "heavy = [m for m in ('torch', 'warp', 'newton', 'diffusers', 'sklearn', 'matplotlib') if m in sys.modules]; "
        "print(heavy); sys.exit(1 if heavy else 0)"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_help_lists_retarget() -> None:
    """`softact --help` shows the retarget subcommand."""
    proc = subprocess.run([sys.executable, "-m", "softact.cli", "--help"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and "retarget" in proc.stdout
