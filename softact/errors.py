"""Exception types shared across softact."""

from __future__ import annotations


class SoftactError(Exception):
    """Base class of every error softact raises on purpose."""


class InputError(SoftactError, ValueError):
    """Bad user input: a file, key, field or value that does not meet its contract.

    The message names the file (where there is one), the key or field, and what was expected.
    """


class ConfigError(InputError):
    """A configuration field with a bad value, or an unknown field."""
