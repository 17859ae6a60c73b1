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
        ("stage2.delta_max=-1", r"^defaults \+ overrides: stage2\.delta_max: must be >= 0 m, got -1"),
        ("stage1.allocation=best", r"^defaults \+ overrides: stage1\.allocation: expected one of"),
        ("hand.torque_limit=abc", r"^defaults \+ overrides: hand\.torque_limit: expected a number"),
        ("hand.num_fingers=0", r"^defaults \+ overrides: hand\.num_fingers: must be >= 1, got 0"),
        ("stage2.pad_radius=0.02", r"^defaults \+ overrides: stage2\.pad_radius: must be <= hand\.tip_offset"),
        ("stage9.x=1", r"^defaults \+ overrides: RetargetConfig: unknown field\(s\) \['stage9'\]"),
        ("stage1.nope=1", r"^defaults \+ overrides: stage1: unknown field\(s\) \['stage1\.nope'\]"),
        ("nokey", r"KEY=VALUE"),
    ],
)
def test_bad_values_name_the_field(override: str, pattern: str) -> None:
    """Invalid values and unknown fields raise ConfigError naming the source and the dotted field path."""
    with pytest.raises(ConfigError, match=pattern):
        load_config(RetargetConfig, None, [override])


def test_validation_errors_name_the_file_and_the_nested_path(tmp_path: Path) -> None:
    """A __post_init__ failure read from a file names the file and the full dotted path, however deep the config sits."""
    import dataclasses

    from softact.config import config_from_dict
    from softact.retarget import Stage1Config

    bad = tmp_path / "bad.yaml"
    bad.write_text("stage1:\n  heat_decay: -2\n")
    with pytest.raises(ConfigError, match=r"^.*bad\.yaml: stage1\.heat_decay: must be > 0 1/m, got -2"):
        load_config(RetargetConfig, bad)

    @dataclasses.dataclass(kw_only=True, frozen=True)
    class Outer:
        retarget: RetargetConfig = dataclasses.field(default_factory=RetargetConfig)

    with pytest.raises(ConfigError, match=r"^x\.yaml: retarget\.stage1\.heat_decay: must be > 0"):
        config_from_dict(Outer, {"retarget": {"stage1": {"heat_decay": -1.0}}}, source="x.yaml")
    with pytest.raises(ConfigError, match=r"^x\.yaml: retarget\.stage2\.pad_radius: must be <= hand\.tip_offset"):
        config_from_dict(Outer, {"retarget": {"stage2": {"pad_radius": 0.05}}}, source="x.yaml")
    with pytest.raises(ConfigError, match=r"^x\.yaml: retarget\.hand\.capsule_length: must be > 0"):
        config_from_dict(Outer, {"retarget": {"hand": {"capsule_length": 0.0}}}, source="x.yaml")
    with pytest.raises(ConfigError, match=r"^x\.yaml: retarget\.seed: expected an integer"):
        config_from_dict(Outer, {"retarget": {"seed": 1.5}}, source="x.yaml")
    # Built directly, a config names its field relative to itself (no doubled or hard-coded prefix).
    with pytest.raises(ConfigError, match=r"^heat_decay: must be > 0"):
        Stage1Config(heat_decay=-1.0)


def test_bad_yaml_file(tmp_path: Path) -> None:
    """A YAML file that is not a mapping, or unreadable, names the file."""
    bad = tmp_path / "bad.yaml"
    bad.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="bad.yaml"):
        load_config(RetargetConfig, bad)
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(RetargetConfig, tmp_path / "missing.yaml")


def test_exponent_notation_floats_are_numbers(tmp_path: Path) -> None:
    """Float fields accept exponent notation (``1e-5``, a string to YAML 1.1) from --set and from YAML files; bools and words stay errors."""
    cfg = load_config(RetargetConfig, None, ["stage2.delta_max=1e-3", "hand.torque_limit=5E-2", "stage2.tolerance=1e-5"])
    assert cfg.stage2.delta_max == 1e-3 and isinstance(cfg.stage2.delta_max, float)
    assert cfg.hand.torque_limit == 5e-2
    preset = tmp_path / "exp.yaml"
    preset.write_text("stage2:\n  delta_max: 2e-3\n")
    assert load_config(RetargetConfig, preset).stage2.delta_max == 2e-3
    with pytest.raises(ConfigError, match=r"stage2\.delta_max: expected a number, got 'abc'"):
        load_config(RetargetConfig, None, ["stage2.delta_max=abc"])
    with pytest.raises(ConfigError, match=r"stage2\.delta_max: expected a number, got True"):
        load_config(RetargetConfig, None, ["stage2.delta_max=true"])
