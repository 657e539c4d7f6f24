"""The ``name:key=value,key=value`` text that names a container, a floor or a source.

The command line (``--container cylinder:diameter=1200``), the sweep's spec keys and the value
objects' ``parse`` read it here, so that one text gives one value and one error everywhere.
"""

from __future__ import annotations

import math

from .errors import ConfigError


def parse_options(text, parameter: str, kinds: dict[str, tuple[str, ...]]) -> tuple[str, dict[str, float]]:
    """``text`` as ``(kind, {key: number})``; ``kinds`` maps each kind to its keys.

    A `ConfigError` naming ``parameter`` for an unknown kind, an unknown or repeated key, a
    missing ``=`` or a value that is not a finite number.
    """
    if not isinstance(text, str):
        raise ConfigError(parameter, text, "a text NAME or NAME:key=value,... with NAME one of " + ", ".join(kinds))
    kind, _, rest = text.strip().partition(":")
    kind = kind.strip().lower()
    if kind not in kinds:
        raise ConfigError(parameter, text, "one of " + ", ".join(_usage(k, keys) for k, keys in kinds.items()))
    values: dict[str, float] = {}
    for item in filter(None, (part.strip() for part in rest.split(","))):
        key, sep, value = item.partition("=")
        key = key.strip().lower()
        if not sep or not key or not value.strip():
            raise ConfigError(parameter, text, f"{kind}:key=value,key=value ({_usage(kind, kinds[kind])})")
        if key not in kinds[kind]:
            allowed = ", ".join(kinds[kind]) if kinds[kind] else "no keys"
            raise ConfigError(f"{parameter} {kind}", key, f"keys: {allowed}")
        if key in values:
            raise ConfigError(f"{parameter} {kind}", key, "each key once")
        try:
            number = float(value)
        except ValueError:
            number = math.nan
        if not math.isfinite(number):
            raise ConfigError(f"{parameter} {kind} {key}", value.strip(), "a finite number")
        values[key] = number
    return kind, values


def _usage(kind: str, keys: tuple[str, ...]) -> str:
    return kind if not keys else f"{kind}:" + ",".join(f"{key}=..." for key in keys)


def options_text(kind: str, values: dict[str, float | None]) -> str:
    """The canonical text of ``kind`` with ``values`` (None left out), numbers as ``repr`` (the
    shortest text of the float): ``parse_options`` of it gives the same numbers back."""
    given = [f"{key}={value!r}" for key, value in values.items() if value is not None]
    return kind if not given else f"{kind}:" + ",".join(given)
