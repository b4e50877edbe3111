"""The runtime guard of a hexapod: no actuator set-point outside its limits is published.

The per-DOF box is proven to keep every actuator in its stroke (docs/hexapod.md), so the
guard only fires on a numerical edge or a bad config. Then the command is **held safe** —
replaced by the last command that passed, at rest (velocities, accelerations and rates 0) —
counted, and the caller latches ``fault`` (an e-stop request to the engine).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from mca_server.config import Config
from mca_server.kinematics import hexapod

F64 = NDArray[np.float64]

#: Columns of the 19-column command that are rates of change (vx..az, roll_rate..yaw_rate).
_MOTION = slice(7, 16)


class ActuatorGuard:
    """Inverse kinematics and limit check of every command of a batch."""

    def __init__(self, cfg: Config) -> None:
        h = cfg.hexapod
        core = hexapod.build(cfg)
        if h is None or core is None:
            raise ValueError("ActuatorGuard needs a [platform.hexapod]")
        self._cfg = cfg
        self.length_min_m = h.length_min_m
        self.length_max_m = h.length_max_m
        self.velocity_m_s = h.velocity_m_s
        self.rails = int(h.rails_x) | (int(h.rails_y) << 1)
        self.held = 0  # commands replaced so far
        self._safe: F64 | None = None  # the last command that passed

    @classmethod
    def of(cls, cfg: Config) -> ActuatorGuard | None:
        """The guard of a hexapod config, None for a per-DOF platform."""
        return cls(cfg) if cfg.hexapod is not None else None

    def _ok(self, lengths: F64, rates: F64) -> NDArray[np.bool_]:
        finite = np.isfinite(lengths).all(axis=1) & np.isfinite(rates).all(axis=1)
        inside = (lengths >= self.length_min_m).all(axis=1)
        inside &= (lengths <= self.length_max_m).all(axis=1)
        inside &= (np.abs(rates) <= self.velocity_m_s).all(axis=1)
        return np.asarray(finite & inside)

    def check(self, commands: F64) -> tuple[F64, F64, F64, list[str]]:
        """``(commands, lengths, rates, reasons)``: the batch with every command whose
        actuators leave their limits held safe, the actuators of what is to be published,
        and one line per held command (actuator and value)."""
        commands = np.array(commands, dtype=np.float64)
        lengths, rates = hexapod.actuators(self._cfg, commands)
        ok = self._ok(lengths, rates)
        reasons: list[str] = []
        if ok.all():
            self._safe = commands[-1].copy()
            self._safe[_MOTION] = 0.0
            return commands, lengths, rates, reasons
        for k in range(commands.shape[0]):
            if ok[k]:
                self._safe = commands[k].copy()
                self._safe[_MOTION] = 0.0
                continue
            reasons.append(self._reason(commands[k], lengths[k], rates[k]))
            held = np.zeros(19) if self._safe is None else self._safe.copy()
            held[0] = commands[k, 0]
            commands[k] = held
            self.held += 1
        lengths, rates = hexapod.actuators(self._cfg, commands)
        return commands, lengths, rates, reasons

    def _reason(self, row: F64, lengths: F64, rates: F64) -> str:
        bad_l = (lengths < self.length_min_m) | (lengths > self.length_max_m)
        bad_l |= ~np.isfinite(lengths)
        i = int(np.argmax(bad_l)) if bad_l.any() else int(np.argmax(np.abs(rates)))
        return (
            f"t={row[0]:.3f} s: actuator {i + 1} length {lengths[i]:.4f} m, rate "
            f"{rates[i]:.4f} m/s (limits [{self.length_min_m}, {self.length_max_m}] m, "
            f"{self.velocity_m_s} m/s)"
        )

    def rail(self, commands: F64) -> F64:
        """``(n, 4)`` rail set-points ``x, y, x_rate, y_rate`` (0 where no rail)."""
        out = np.zeros((commands.shape[0], 4))
        if self.rails & 1:
            out[:, 0], out[:, 2] = commands[:, 1], commands[:, 7]
        if self.rails & 2:
            out[:, 1], out[:, 3] = commands[:, 2], commands[:, 8]
        return out
