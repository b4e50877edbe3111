"""Write a config with derived per-DOF limits, keeping the rest of the file as it is."""

from __future__ import annotations

import math
import re

from mca_server.config_keys import ROTATION_AXES, TRANSLATION_AXES

_SECTION = re.compile(r"^\s*\[([^\[\]]+)\]\s*(#.*)?$")
_KEY = re.compile(r"^(\s*)([A-Za-z_]+)(\s*=\s*)([^#\n]*?)(\s*#.*)?$")


def limits_table(pose: tuple[float, ...], rate: tuple[float, ...]) -> dict[str, dict[str, float]]:
    """Per-DOF limits in config units (m, m/s, deg, deg/s), by axis and key."""
    out: dict[str, dict[str, float]] = {}
    for j, axis in enumerate(TRANSLATION_AXES):
        out[axis] = {"position": round(pose[j], 4), "velocity": round(rate[j], 4)}
    for j, axis in enumerate(ROTATION_AXES):
        out[axis] = {
            "angle": round(math.degrees(pose[3 + j]), 3),
            "rate": round(math.degrees(rate[3 + j]), 3),
        }
    return out


def with_limits(text: str, limits: dict[str, dict[str, float]]) -> str:
    """``text`` (a config TOML) with the values of ``[platform.<axis>]`` ``limits`` replaced
    (a key missing from its section is added at the section's end)."""
    lines = text.splitlines()
    out: list[str] = []
    section: str | None = None
    pending: dict[str, float] = {}

    def flush() -> None:
        # Keys the section lacked go before its trailing blank lines.
        tail: list[str] = []
        while out and not out[-1].strip():
            tail.append(out.pop())
        out.extend(f"{k} = {v}" for k, v in pending.items())
        out.extend(tail)
        pending.clear()

    for line in lines:
        m = _SECTION.match(line)
        if m:
            flush()
            section = m.group(1).strip()
            axis = section.removeprefix("platform.")
            pending.update(limits.get(axis, {}) if section.startswith("platform.") else {})
            out.append(line)
            continue
        k = _KEY.match(line)
        if k and k.group(2) in pending:
            value = pending.pop(k.group(2))
            out.append(f"{k.group(1)}{k.group(2)}{k.group(3)}{value}{k.group(5) or ''}")
            continue
        out.append(line)
    flush()
    return "\n".join(out) + "\n"
