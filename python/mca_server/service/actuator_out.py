"""A hexapod server's actuator stream: the guard over each batch of commands, then one
``ActuatorCommand`` per published ``PlatformCommand`` (same seq, tick and stamp)."""

from __future__ import annotations

from typing import Any

import numpy as np

from mca_server.kinematics.guard import ActuatorGuard
from mca_server.wire.actuators import encode_actuator_command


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
