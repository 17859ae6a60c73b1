"""Configs: keyword-only dataclasses filled from YAML presets and ``key=value`` overrides.

Every config class is a ``@dataclass(kw_only=True, frozen=True)`` whose fields carry SI units in
their docstrings and whose ``__post_init__`` validates values, raising :class:`ConfigError` with
the field named relative to its own class (``heat_decay``, not ``stage1.heat_decay``):
:func:`config_from_dict` puts the source (file name) and the field's dotted path from the
top-level config in front (``configs/retarget.yaml: stage1.heat_decay: must be > 0 ...``). YAML files in ``configs/`` hold only values (read with ``yaml.safe_load``).

Example:
    >>> from softact.retarget import RetargetConfig
    >>> cfg = load_config(RetargetConfig, "configs/retarget.yaml", ["stage2.delta_max=0.01"])
"""

from __future__ import annotations

import dataclasses
import os
import types
import typing
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any, TypeVar

import yaml

from softact.errors import ConfigError

C = TypeVar("C")


def config_from_dict(
    cls: type[C], data: Mapping[str, Any] | None, *, source: str = "config", prefix: str = ""
) -> C:
    """Build config ``cls`` from a (possibly nested) mapping.

    Every error names ``source`` and the field's dotted path from the top-level config
    (``"configs/x.yaml: retarget.stage1.heat_decay: must be > 0 ..."``): ``__post_init__`` messages,
    which name the field relative to their own class, get ``prefix`` put in front.

    Args:
        cls: A dataclass type; nested dataclass fields are filled from nested mappings.
        data: Field values; missing fields keep their defaults.
        source: Where the values came from, for error messages (a file name or "overrides").
        prefix: Dotted path of this config inside the top-level one (``"retarget.stage1."``; empty
            at the top level).

    Raises:
        ConfigError: Unknown field, or a value of the wrong type, or a failed validation.
    """
    where = prefix.rstrip(".") or cls.__name__
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ConfigError(f"{source}: {where}: expected a mapping of fields for {cls.__name__}, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}  # type: ignore[arg-type]
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ConfigError(
            f"{source}: {where}: unknown field(s) {[prefix + u for u in unknown]} for {cls.__name__}; known: {sorted(fields)}"
        )
    kwargs: dict[str, Any] = {}
    for name, value in data.items():
        kwargs[name] = _coerce(hints[name], value, source, f"{prefix}{name}")
    try:
        return cls(**kwargs)
    except TypeError as exc:
        raise ConfigError(f"{source}: {where}: {exc}") from exc
    except ValueError as exc:
        message = str(exc)
        # A message that already carries the path (a class that names its own nesting) keeps it once.
        if prefix and not message.startswith(prefix):
            message = prefix + message
        raise ConfigError(f"{source}: {message}") from exc


def _coerce(tp: Any, value: Any, source: str, path: str) -> Any:
    """``value`` converted to type ``tp``; errors name ``source`` and the dotted field ``path``."""
    where = f"{source}: {path}"
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        if dataclasses.is_dataclass(value):
            return value
        return config_from_dict(tp, value, source=source, prefix=f"{path}.")
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(tp)
        if value is None and type(None) in args:
            return None
        errors: list[ConfigError] = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _coerce(arg, value, source, path)
            except ConfigError as exc:
                errors.append(exc)
        if len(errors) == 1:  # ``X | None``: X's own error says what is wrong
            raise errors[0]
        raise ConfigError(f"{where}: {value!r} matches none of {tp}")
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where}: expected a list, got {value!r}")
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(args[0], v, source, path) for v in value)
        if args and len(args) != len(value):
            raise ConfigError(f"{where}: expected {len(args)} values, got {len(value)}")
        return tuple(_coerce(a, v, source, path) for a, v in zip(args, value)) if args else tuple(value)
    if origin is typing.Literal:
        if value not in typing.get_args(tp):
            raise ConfigError(f"{where}: expected one of {typing.get_args(tp)}, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, str):
            # YAML 1.1 (PyYAML) reads exponent notation without a dot (``1e-5``) as a string.
            try:
                return float(value)
            except ValueError:
                raise ConfigError(f"{where}: expected a number, got {value!r}") from None
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: expected an integer, got {value!r}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true/false, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {value!r}")
        return value
    return value


def config_to_dict(cfg: Any) -> dict[str, Any]:
    """Return a config as plain nested dicts/lists (JSON and YAML serialisable)."""

    def conv(v: Any) -> Any:
        if dataclasses.is_dataclass(v):
            return {f.name: conv(getattr(v, f.name)) for f in dataclasses.fields(v)}
        if isinstance(v, (list, tuple)):
            return [conv(x) for x in v]
        return v

    return conv(cfg)


def parse_overrides(overrides: Iterable[str]) -> dict[str, Any]:
    """Parse ``a.b=value`` strings (values read as YAML scalars) into a nested dict.

    Raises:
        ConfigError: An override without ``=``.
    """
    out: dict[str, Any] = {}
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"override {item!r}: expected KEY=VALUE (e.g. stage2.delta_max=0.01)")
        key, raw = item.split("=", 1)
        value = yaml.safe_load(raw) if raw.strip() else ""
        node = out
        parts = key.strip().split(".")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ConfigError(f"override {item!r}: {part} is not a group of fields")
        node[parts[-1]] = value
    return out


def merge_values(base: Mapping[str, Any], extra: Mapping[str, Any]) -> dict[str, Any]:
    """``base`` with ``extra`` put in: nested mappings merged key by key, other values replaced (inputs unchanged)."""
    merged = dict(base)
    for key, value in extra.items():
        if isinstance(value, Mapping) and isinstance(merged.get(key), Mapping):
            merged[key] = merge_values(merged[key], value)
        else:
            merged[key] = value
    return merged


def load_config(
    cls: type[C], path: str | os.PathLike[str] | None = None, overrides: Iterable[str] = ()
) -> C:
    """Load config ``cls`` from an optional YAML file, then apply ``key=value`` overrides.

    Args:
        cls: The config dataclass.
        path: YAML file holding field values (``yaml.safe_load``); None for defaults.
        overrides: Strings like ``"stage2.delta_max=0.01"``.

    Raises:
        ConfigError: Unreadable or malformed file, unknown field, or invalid value.
    """
    data: dict[str, Any] = {}
    source = "defaults"
    if path is not None:
        source = str(path)
        try:
            text = Path(path).read_text(encoding="utf-8")
        except OSError as exc:
            raise ConfigError(f"{path}: cannot read config file ({exc.strerror})") from exc
        try:
            loaded = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            raise ConfigError(f"{path}: not valid YAML ({exc})") from exc
        if loaded is not None and not isinstance(loaded, Mapping):
            raise ConfigError(f"{path}: expected a mapping of fields at the top level")
        data = dict(loaded or {})
    extra = parse_overrides(overrides)
    if extra:
        data = merge_values(data, extra)
        source = f"{source} + overrides"
    return config_from_dict(cls, data, source=source)


def require(cond: bool, field: str, message: str) -> None:
    """Raise :class:`ConfigError` naming ``field`` unless ``cond`` holds (for ``__post_init__``)."""
    if not cond:
        raise ConfigError(f"{field}: {message}")
