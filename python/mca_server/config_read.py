"""Reading one config value: unknown keys, the allowed range of a key, a section's table.

The config's loader (``mca_server.config``) checks every key through these.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from mca_server.config_keys import Key
from mca_server.errors import ConfigError


def check_keys(section: Mapping[str, Any], allowed: set[str], where: str) -> None:
    for k in section:
        if k not in allowed:
            raise ConfigError(f"unknown key '{where}.{k}' (allowed: {', '.join(sorted(allowed))})")


def allowed(key: Key) -> str:
    """The allowed values of a key, for error messages: ``a number in [lo, hi] unit``."""
    if key.choices:
        return f"one of {', '.join(key.choices)}"
    if isinstance(key.default, str):
        return "a string"
    kind = "an integer" if key.integer else "a number"
    return f"{kind} in [{key.lo}, {key.hi}] {key.unit}".rstrip()


def value(section: Mapping[str, Any], name: str, key: Key, where: str, default: Any = None) -> Any:
    full = f"{where}.{name}"
    raw = section.get(name, key.default if default is None else default)
    if raw is None:
        raise ConfigError(f"missing key '{full}' ({key.doc}; allowed: {allowed(key)})")
    if key.choices or isinstance(key.default, str):
        if not isinstance(raw, str):
            raise ConfigError(f"'{full}' = {raw!r} must be {allowed(key)}")
        if key.choices and raw not in key.choices:
            raise ConfigError(f"'{full}' = {raw!r} is not {allowed(key)}")
        return raw
    if isinstance(raw, bool) or not isinstance(raw, int | float):
        raise ConfigError(f"'{full}' = {raw!r} must be {allowed(key)}")
    if key.integer and not isinstance(raw, int):
        raise ConfigError(f"'{full}' = {raw!r} must be {allowed(key)}")
    if not math.isfinite(raw):
        raise ConfigError(f"'{full}' = {raw!r} is not finite; allowed: {allowed(key)}")
    if (key.lo is not None and raw < key.lo) or (key.hi is not None and raw > key.hi):
        raise ConfigError(
            f"'{full}' = {raw!r} is out of range [{key.lo}, {key.hi}] {key.unit}".rstrip()
        )
    if key.integer:
        return int(raw)
    value = float(raw)
    return math.radians(value) if key.degrees else value


def section(data: Mapping[str, Any], name: str, where: str) -> Mapping[str, Any]:
    sec = data.get(name, {})
    if not isinstance(sec, Mapping):
        raise ConfigError(f"'{where}' must be a table, got {sec!r}")
    return sec
