"""``mca_msgs/msg/ActuatorCommand``: a hexapod's six actuator set-points per tick (CDR).

Published on ``<prefix>/<rig>/platform/actuators`` beside each ``PlatformCommand`` (same
``seq`` and ``tick``) when the config has a ``[platform.hexapod]``, and logged on the MCAP
topic ``/platform/actuators``. Layout in ``docs/protocol.md`` §2.4; the encapsulation and
alignment rules are those of ``mca_server.wire.protocol``.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mca_server.errors import ProtocolError

_CDR_HEADER = b"\x00\x01\x00\x00"
_VERSION = 1

ACTUATOR_COMMAND_MSG = """\
# mca_msgs/msg/ActuatorCommand: a hexapod's actuator set-points, one per server tick.
# Published beside the PlatformCommand of the same tick (same seq and tick). SI units.
uint8 version                # = 1
uint8 rails                  # bit 0: rails carry x, bit 1: rails carry y
uint64 seq                   # = the PlatformCommand's seq
uint64 tick                  # server tick index since start
int64 stamp_ns               # server time when published (ns since the Unix epoch)
float64[6] length            # actuator i, joint to joint, m
float64[6] length_rate       # m/s
float64 rail_x               # rail set-point, m (0 without a rail on x)
float64 rail_y
float64 rail_x_rate          # m/s
float64 rail_y_rate
"""

_AC = struct.Struct("<4sBB6xQQq6d6d4d")
ACTUATOR_COMMAND_SIZE = _AC.size  # 164

ACTUATOR_COMMAND_DTYPE = np.dtype(
    {
        "names": [
            "version",
            "rails",
            "seq",
            "tick",
            "stamp_ns",
            "length",
            "length_rate",
            "rail_x",
            "rail_y",
            "rail_x_rate",
            "rail_y_rate",
        ],
        "formats": ["u1", "u1", "<u8", "<u8", "<i8", ("<f8", 6), ("<f8", 6)] + ["<f8"] * 4,
        "offsets": [4, 5, 12, 20, 28, 36, 84, 132, 140, 148, 156],
        "itemsize": ACTUATOR_COMMAND_SIZE,
    }
)


@dataclass(frozen=True)
class ActuatorCommand:
    """Six lengths (m) and rates (m/s); ``rail`` = ``(x, y, x_rate, y_rate)``."""

    rails: int
    seq: int
    tick: int
    stamp_ns: int
    length: tuple[float, ...]
    length_rate: tuple[float, ...]
    rail: tuple[float, float, float, float]


def encode_actuator_command(
    rails: int,
    seq: int,
    tick: int,
    stamp_ns: int,
    length: Sequence[float],
    length_rate: Sequence[float],
    rail: Sequence[float] = (0.0, 0.0, 0.0, 0.0),
) -> bytes:
    """Serialise one ``ActuatorCommand`` (164 bytes)."""
    if len(length) != 6 or len(length_rate) != 6 or len(rail) != 4:
        raise ProtocolError("ActuatorCommand: 6 lengths, 6 rates and 4 rail values needed")
    try:
        return _AC.pack(
            _CDR_HEADER, _VERSION, rails, seq, tick, stamp_ns, *length, *length_rate, *rail
        )
    except struct.error as exc:
        raise ProtocolError(f"ActuatorCommand: cannot encode: {exc}") from None


def decode_actuator_command(payload: bytes | bytearray | memoryview) -> ActuatorCommand:
    """Parse one ``ActuatorCommand``; wrong length, header or version → ``ProtocolError``."""
    if len(payload) != ACTUATOR_COMMAND_SIZE:
        raise ProtocolError(
            f"ActuatorCommand: payload is {len(payload)} bytes, expected {ACTUATOR_COMMAND_SIZE}"
        )
    f = _AC.unpack(payload)
    if f[0] != _CDR_HEADER or f[1] != _VERSION or f[2] > 3:
        raise ProtocolError(
            f"ActuatorCommand: header {f[0].hex(' ')}, version {f[1]}, rails {f[2]}: expected "
            f"00 01 00 00, {_VERSION}, 0..3"
        )
    return ActuatorCommand(f[2], f[3], f[4], f[5], f[6:12], f[12:18], f[18:22])


def actuator_command_array(payloads: bytes | Sequence[bytes]) -> np.ndarray:
    """Bulk-decode concatenated ``ActuatorCommand`` payloads into a structured array."""
    blob = payloads if isinstance(payloads, bytes) else b"".join(payloads)
    if len(blob) % ACTUATOR_COMMAND_SIZE:
        raise ProtocolError(
            f"ActuatorCommand: {len(blob)} bytes is not a multiple of {ACTUATOR_COMMAND_SIZE}"
        )
    return np.frombuffer(blob, dtype=ACTUATOR_COMMAND_DTYPE)
