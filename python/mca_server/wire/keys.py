"""Zenoh key expressions of one rig: everything lives under ``<prefix>/<rig>/``.

| key                               | kind         | payload                                   |
|-----------------------------------|--------------|-------------------------------------------|
| ``<prefix>/<rig>/vehicle/motion``   | pub (in)     | CDR ``mca_msgs/msg/VehicleMotion``          |
| ``<prefix>/<rig>/platform/command`` | pub (out)    | CDR ``mca_msgs/msg/PlatformCommand``        |
| ``<prefix>/<rig>/platform/actuators`` | pub (out) | CDR ``ActuatorCommand`` (hexapod) |
| ``<prefix>/<rig>/status``           | pub (out)    | JSON object (state, counters, timing)     |
| ``<prefix>/<rig>/control``          | queryable    | request ``engage|park|estop|reset`` → JSON |
| ``<prefix>/<rig>/config``           | queryable    | JSON: resolved config, table hash |
| ``<prefix>/<rig>/alive``            | liveliness   | token held while the server runs          |
"""

from __future__ import annotations

from dataclasses import dataclass

from mca_server.config_keys import key_chunk_problem
from mca_server.errors import ConfigError


@dataclass(frozen=True)
class RigKeys:
    """The key expressions of one rig."""

    prefix: str
    rig: str

    def __post_init__(self) -> None:
        for name, chunk in (("prefix", self.prefix), ("rig", self.rig)):
            problem = key_chunk_problem(chunk)
            if problem:
                raise ConfigError(f"'service.{name}' = {chunk!r} {problem} (one key chunk)")

    @property
    def base(self) -> str:
        return f"{self.prefix}/{self.rig}"

    @property
    def vehicle_motion(self) -> str:
        return f"{self.base}/vehicle/motion"

    @property
    def platform_command(self) -> str:
        return f"{self.base}/platform/command"

    @property
    def platform_actuators(self) -> str:
        return f"{self.base}/platform/actuators"

    @property
    def status(self) -> str:
        return f"{self.base}/status"

    @property
    def control(self) -> str:
        return f"{self.base}/control"

    @property
    def config(self) -> str:
        return f"{self.base}/config"

    @property
    def alive(self) -> str:
        return f"{self.base}/alive"


#: Control requests answered by the ``control`` queryable.
CONTROL_REQUESTS = ("engage", "park", "estop", "reset")
