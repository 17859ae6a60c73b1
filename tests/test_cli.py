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


def test_train_diffusion_help_lists_set_keys_with_true_defaults() -> None:
    """`train-diffusion --help` lists the useful --set keys (max_steps included) with TrainConfig's actual defaults."""
    import re

    from softact.commands.train_diffusion import EPILOG
    from softact.policy.config import TrainConfig

    proc = subprocess.run([sys.executable, "-m", "softact.cli", "train-diffusion", "--help"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and "train.max_steps=N" in proc.stdout and "--overwrite" in proc.stdout
    defaults = TrainConfig()
    for key in ("epochs", "max_steps", "batch_size", "device", "seed"):
        block = re.search(rf"train\.{key}=\S+(.*?)(?=\n  train\.|\ne\.g\.)", EPILOG, re.S)
        assert block, key
        want = "none" if getattr(defaults, key) is None else str(getattr(defaults, key))
        assert f"(default {want}" in block.group(1), (key, block.group(1))


def test_sim_config_errors_exit_2_with_a_message(tmp_path, capsys) -> None:
    """`softact simulate --set hand.finger.length=88` (mm for m) and a 5.3 m cell exit 2 naming the field, no traceback, no output folder."""
    from softact.cli import main

    for override, field in (("hand.finger.length=88", "hand.finger.length"), ("hand.finger.cell=5.3", "hand.finger.cell")):
        out = tmp_path / field
        assert main(["simulate", "--scene", "curl", "--set", override, "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert f"{field}: must be <= 0.5 m" in err and "mm given?" in err and "Traceback" not in err
        assert not out.exists()
