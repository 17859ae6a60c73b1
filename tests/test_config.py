"""Config loading: YAML presets, overrides, validation errors that name the field."""

from __future__ import annotations

from pathlib import Path

import pytest

from softact.config import config_to_dict, load_config, parse_overrides
from softact.errors import ConfigError
from softact.retarget import RetargetConfig

ROOT = Path(__file__).resolve().parents[1]


def test_shipped_retarget_preset_is_the_defaults() -> None:
    """configs/retarget.yaml holds exactly the dataclass defaults."""
    assert load_config(RetargetConfig, ROOT / "configs" / "retarget.yaml") == RetargetConfig()


def test_overrides_and_round_trip() -> None:
    """Dotted overrides reach nested fields; dict round trip is lossless."""
    cfg = load_config(RetargetConfig, None, ["stage2.delta_max=0.01", "hand.num_fingers=4", "method=kinematic"])
    assert cfg.stage2.delta_max == 0.01 and cfg.hand.num_fingers == 4 and cfg.method == "kinematic"
    assert load_config(RetargetConfig, None, []) == RetargetConfig()
    from softact.config import config_from_dict

    assert config_from_dict(RetargetConfig, config_to_dict(cfg)) == cfg
    assert parse_overrides(["a.b.c=[1, 2]"]) == {"a": {"b": {"c": [1, 2]}}}


@pytest.mark.parametrize(
    ("override", "pattern"),
    [
        ("stage2.delta_max=-1", r"stage2\.delta_max"),
        ("stage1.allocation=best", r"allocation"),
        ("hand.torque_limit=abc", r"hand\.torque_limit|torque_limit"),
        ("stage9.x=1", r"unknown field"),
        ("nokey", r"KEY=VALUE"),
    ],
)
def test_bad_values_name_the_field(override: str, pattern: str) -> None:
    """Invalid values and unknown fields raise ConfigError naming them."""
    with pytest.raises(ConfigError, match=pattern):
        load_config(RetargetConfig, None, [override])


def test_bad_yaml_file(tmp_path: Path) -> None:
    """A YAML file that is not a mapping, or unreadable, names the file."""
    bad = tmp_path / "bad.yaml"
    bad.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="bad.yaml"):
        load_config(RetargetConfig, bad)
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(RetargetConfig, tmp_path / "missing.yaml")
