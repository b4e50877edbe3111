"""The configured hexapod: its inverse kinematics and the proof of its per-DOF box.

The computation is the Rust core's (``_core.Hexapod``, ``mca_core::kinematics``); this
module builds it from a ``Config``, states the per-DOF box in the core's units and turns a
failed proof into one ``ConfigError`` naming the actuator and the pose.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from mca_server import _core
from mca_server.config import Config
from mca_server.config_keys import ROTATION_AXES, TRANSLATION_AXES
from mca_server.errors import ConfigError

#: The six pose DOF in the core's order ``x, y, z, roll, pitch, yaw``.
DOF = (*TRANSLATION_AXES, *ROTATION_AXES)

#: Offline cueing CSV columns a hexapod adds after the command's: lengths (m), rates (m/s).
ACTUATOR_COLUMNS: tuple[str, ...] = tuple(f"l{i}" for i in range(1, 7)) + tuple(
    f"l{i}_rate" for i in range(1, 7)
)

Six = tuple[float, float, float, float, float, float]


def build(cfg: Config) -> _core.Hexapod | None:
    """The configured hexapod, or None for a per-DOF platform."""
    h = cfg.hexapod
    if h is None:
        return None
    return _core.Hexapod(
        [list(p) for p in h.base_joints],
        [list(p) for p in h.platform_joints],
        h.neutral_height_m,
        h.length_min_m,
        h.length_max_m,
        h.velocity_m_s,
        h.rails_x,
        h.rails_y,
    )


def config_box(cfg: Config) -> tuple[Six, Six]:
    """The config's per-DOF box: half-widths of poses (m, rad) and of rates (m/s, rad/s)."""
    pose = [cfg.translation[a].position_m for a in TRANSLATION_AXES]
    pose += [cfg.rotation[a].angle_rad for a in ROTATION_AXES]
    rate = [cfg.translation[a].velocity_m_s for a in TRANSLATION_AXES]
    rate += [cfg.rotation[a].rate_rad_s for a in ROTATION_AXES]
    return tuple(pose), tuple(rate)  # type: ignore[return-value]


def describe_pose(pose: tuple[float, ...], rate: tuple[float, ...] | None = None) -> str:
    """``x=0.1 m, ..., roll=5.0 deg, ...`` (and the rates when given)."""
    parts = [f"{n}={pose[j]:.4g} m" for j, n in enumerate("xyz")]
    parts += [f"{n}={math.degrees(pose[3 + j]):.4g} deg" for j, n in enumerate(ROTATION_AXES)]
    if rate is not None and any(rate):
        parts += [f"d{n}={rate[j]:.4g} m/s" for j, n in enumerate("xyz")]
        parts += [
            f"d{n}={math.degrees(rate[3 + j]):.4g} deg/s" for j, n in enumerate(ROTATION_AXES)
        ]
    return ", ".join(parts)


def check(cfg: Config) -> None:
    """Raise ``ConfigError`` unless every pose and rate of the config's box keeps every
    actuator within its stroke and speed (the proof of docs/hexapod.md)."""
    hexapod = build(cfg)
    if hexapod is None or cfg.hexapod is None:
        return
    pose, rate = config_box(cfg)
    verdict, witness = hexapod.prove(pose, rate)
    if verdict == "proven" or witness is None:
        return
    actuator, at, rate_at, value = witness
    h = cfg.hexapod
    what = (
        f"speed {abs(value):.4g} m/s (limit {h.velocity_m_s} m/s)"
        if any(rate_at)
        else f"length {value:.4g} m (stroke [{h.length_min_m}, {h.length_max_m}] m)"
    )
    how = "leaves its limits" if verdict == "violated" else "cannot be proven within its limits"
    raise ConfigError(
        f"{cfg.source}: the [platform.*] box {how}: actuator {actuator + 1} reaches {what} at "
        f"{describe_pose(at, rate_at)}; `mca workspace {cfg.source}` derives a box that fits"
    )


@dataclass(frozen=True)
class Derived:
    """Per-DOF limits derived from the geometry (m, m/s, rad, rad/s) with the proof's figures."""

    pose: Six
    rate: Six
    speed_bound_m_s: float  # sound upper bound of |actuator rate| over the box
    speed_reached_m_s: float  # largest found at a pose and rate inside it


def _floor(x: float, step: float) -> float:
    return math.floor(x / step) * step


def _rounded(pose: Six, rate: Six) -> tuple[Six, Six]:
    """Limits rounded down to the figures written to a config (1e-4 m, 1e-3 deg), as the
    config loader will read them back (degrees → radians)."""
    p = [_floor(v, 1e-4) for v in pose[:3]]
    p += [math.radians(_floor(math.degrees(v), 1e-3)) for v in pose[3:]]
    r = [_floor(v, 1e-4) for v in rate[:3]]
    r += [math.radians(_floor(math.degrees(v), 1e-3)) for v in rate[3:]]
    return tuple(p), tuple(r)  # type: ignore[return-value]


def derive(cfg: Config) -> Derived:
    """The largest box with the config's proportions that the proof proves, rounded down and
    proven again as rounded."""
    hexapod = build(cfg)
    if hexapod is None:
        raise ConfigError(f"{cfg.source}: no [platform.hexapod]; nothing to derive")
    shape_pose, shape_rate = config_box(cfg)
    pose, rate = _rounded(*hexapod.largest_box(shape_pose, shape_rate))
    for _ in range(20):
        if hexapod.prove(pose, rate)[0] == "proven":
            upper, reached = hexapod.speed_bound(pose, rate)
            return Derived(pose, rate, upper, reached)
        pose, rate = _rounded(
            tuple(v * 0.999 for v in pose),  # type: ignore[arg-type]
            tuple(v * 0.999 for v in rate),  # type: ignore[arg-type]
        )
    raise ConfigError(f"{cfg.source}: the derived box could not be proven after rounding")


def actuators(cfg: Config, commands: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...]:
    """Lengths and length rates ``(n, 6)`` of 19-column platform commands."""
    hexapod = build(cfg)
    if hexapod is None:
        raise ConfigError(f"{cfg.source}: no [platform.hexapod]")
    poses = np.ascontiguousarray(commands[:, 1:7])
    rates = np.ascontiguousarray(np.column_stack([commands[:, 7:10], commands[:, 13:16]]))
    return hexapod.actuators(poses, rates)
