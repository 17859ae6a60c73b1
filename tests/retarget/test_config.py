"""Retarget config plausibility: fingertip-scale lengths given in mm are rejected naming the field."""

from __future__ import annotations

import pytest

from softact.config import load_config
from softact.errors import ConfigError
from softact.retarget.config import RetargetConfig, Stage1Config, Stage2Config


@pytest.mark.parametrize(
    ("override", "field"),
    [
        ("stage2.delta_max=15", "stage2.delta_max"),
        ("stage2.max_step=5", "stage2.max_step"),
        ("stage2.tolerance=1", "stage2.tolerance"),
        ("stage1.overlap_radius=6", "stage1.overlap_radius"),
    ],
)
def test_length_in_mm_rejected(override: str, field: str) -> None:
    """A length override in mm (above 0.5 m) raises ConfigError naming the field, the value and metres."""
    with pytest.raises(ConfigError, match=rf"{field}.*must be <= 0.5 m.*metres.*mm given\?.*got {override.split('=')[1]}"):
        load_config(RetargetConfig, "configs/retarget.yaml", [override])


def test_shipped_config_and_metre_values_accepted() -> None:
    """The shipped preset and metre-scale values up to the bound load unchanged."""
    cfg = load_config(RetargetConfig, "configs/retarget.yaml", ["stage2.delta_max=0.5", "stage2.max_step=0.02"])
    assert cfg.stage2.delta_max == 0.5 and cfg.stage2.max_step == 0.02
    Stage1Config(overlap_radius=0.05)
    Stage2Config(delta_max=0.0, tolerance=0.0)
