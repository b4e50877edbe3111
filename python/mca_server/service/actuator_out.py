"""A hexapod server's actuator stream: the guard over each batch of commands, then one
``ActuatorCommand`` per published ``PlatformCommand`` (same seq, tick and stamp)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from mca_server.config import Config
from mca_server.kinematics.guard import ActuatorGuard
from mca_server.wire.actuators import actuator_command_array, encode_actuator_command


class ActuatorOut:
    """Guard a batch (``prepare``), then publish its actuator set-points one by one (``put``)."""

    def __init__(self, guard: ActuatorGuard, publisher: Any) -> None:
        self.guard = guard
        self._put = publisher.put
        self._lengths: list[list[float]] = []
        self._rates: list[list[float]] = []
        self._rail: list[list[float]] = []

    def prepare(self, commands: np.ndarray) -> tuple[np.ndarray, list[str]]:
        """The batch as it may be published (held-safe rows replaced) and why rows were held."""
        safe, lengths, rates, reasons = self.guard.check(commands)
        self._lengths, self._rates = lengths.tolist(), rates.tolist()
        self._rail = self.guard.rail(safe).tolist()
        return safe, reasons

    def put(self, k: int, seq: int, tick: int, stamp_ns: int) -> bytes:
        """Publish the actuators of row ``k`` of the prepared batch; the payload, for the log."""
        data = encode_actuator_command(
            self.guard.rails, seq, tick, stamp_ns, self._lengths[k], self._rates[k], self._rail[k]
        )
        self._put(data)
        return data


def log_summary(log: Path, cfg: Config) -> dict[str, Any]:
    """The actuator set-points of a server log against the config's strokes and speed."""
    from mca_server.log.replay import decode

    h = cfg.hexapod
    assert h is not None
    got = actuator_command_array(decode(log).log.topic("/platform/actuators").data)
    if len(got) == 0:
        return {"published": 0, "violations": 0}
    lengths, rates = got["length"], got["length_rate"]
    bad = (lengths < h.length_min_m) | (lengths > h.length_max_m)
    bad |= np.abs(rates) > h.velocity_m_s
    return {
        "published": len(got),
        "length_min_m": round(float(lengths.min()), 4),
        "length_max_m": round(float(lengths.max()), 4),
        "rate_max_m_s": round(float(np.abs(rates).max()), 4),
        "stroke_m": [h.length_min_m, h.length_max_m],
        "velocity_m_s": h.velocity_m_s,
        "violations": int(bad.any(axis=1).sum()),
    }
