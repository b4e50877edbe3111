"""The wire format of the hot streams: CDR (XCDR1, little endian) of ROS 2 messages.

Every payload is a 4-byte encapsulation header ``00 01 00 00`` (CDR_LE) followed by the
message body. Fields are aligned to their own size *relative to the start of the body*
(the byte after the header), exactly as ROS 2 / Fast-CDR write them, so ROS 2 nodes,
Foxglove and the ``mcap`` tools read these payloads with the definitions below.
Byte-by-byte layouts and a worked example are in ``docs/protocol.md``.

Every message is fixed-size; a payload whose length, header or version differs is
rejected with ``ProtocolError`` (never silently padded or truncated). Bulk decoders
(``*_array``) turn many payloads into numpy structured arrays for the replay audit.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mca_server.errors import ProtocolError
from mca_server.wire.actuators import (
    ACTUATOR_COMMAND_DTYPE,
    ACTUATOR_COMMAND_MSG,
    ACTUATOR_COMMAND_SIZE,
)

#: CDR_LE encapsulation header (representation id 0x0001, options 0).
CDR_HEADER = b"\x00\x01\x00\x00"
#: Version byte written by this implementation (first body field of every message).
VERSION = 1

#: The 19 command columns, in wire order (offline cueing CSV contract).
COMMAND_COLUMNS = (
    "t", "x", "y", "z", "roll", "pitch", "yaw", "vx", "vy", "vz",
    "ax", "ay", "az", "roll_rate", "pitch_rate", "yaw_rate", "fx", "fy", "fz",
)  # fmt: skip
#: Supervisor state codes used by ``PlatformCommand.state`` and ``Status``.
STATES = ("idle", "engaging", "running", "parking", "fault")

# ---- ROS 2 message definitions (the schema text registered in MCAP) ---------------------

VEHICLE_MOTION_MSG = """\
# mca_msgs/msg/VehicleMotion: one vehicle sample from the driving simulator.
# Frame: vehicle body, ISO 8855 (x forward, y left, z up). SI units.
uint8 version                # = 1
uint64 seq                   # strictly increasing per sender; older/duplicate are rejected
int64 stamp_ns               # sender's time stamp (ns, any epoch, monotonic per sender)
float64[3] specific_force    # fx, fy, fz in m/s^2 (fz ~ +9.81 at rest)
float64[3] angular_rate      # p, q, r in rad/s
"""

PLATFORM_COMMAND_MSG = """\
# mca_msgs/msg/PlatformCommand: one platform set-point per server tick.
# Frame: platform, ISO 8855. SI units, angles in rad.
uint8 version                # = 1
uint8 state                  # 0 idle, 1 engaging, 2 running, 3 parking, 4 fault
uint64 seq                   # command sequence number, +1 per published command
uint64 tick                  # server tick index since start
int64 stamp_ns               # server time when published (ns since the Unix epoch)
uint64 input_seq             # seq of the latest accepted VehicleMotion used (0 = none)
float64 t                    # tick time (s since server start)
float64 x
float64 y
float64 z
float64 roll
float64 pitch
float64 yaw
float64 vx
float64 vy
float64 vz
float64 ax
float64 ay
float64 az
float64 roll_rate
float64 pitch_rate
float64 yaw_rate
float64 fx                   # specific force felt on the platform, m/s^2
float64 fy
float64 fz
"""

RECEIVED_MOTION_MSG = """\
# mca_msgs/msg/ReceivedMotion: a VehicleMotion as the server received it (MCAP log only).
uint8 version
uint8 verdict                # 0 accepted, 1 non-finite, 2 out of range, 3 duplicate/older
uint64 seq
int64 stamp_ns               # sender's stamp
int64 receive_ns             # server CLOCK_MONOTONIC when handed to the core
uint64 applied_tick          # tick at which the core took it
float64[3] specific_force
float64[3] angular_rate
"""

TICK_TIMING_MSG = """\
# mca_msgs/msg/TickTiming: diagnostics of one server tick (MCAP log only).
uint8 version
uint8 state
uint8 inside_mask            # bit per cueing axis (surge, sway, heave, yaw): 1 = inside a region
uint64 tick
uint64 input_seq
int64 deadline_ns            # CLOCK_MONOTONIC
int64 start_ns
int64 end_ns
int64 input_receive_ns
int64 publish_ns             # CLOCK_MONOTONIC after the command's put; 0: none (at rest)
float64 lateness_us
float64 compute_us
int32[4] region              # per cueing axis, -1 = none
uint8[4] active_bound        # saturation bound that clamped the linear DOF
uint8[2] tilt_bound          # same for the tilt DOF of surge, sway
"""

# ---- layouts ----------------------------------------------------------------------------
# Offsets below are relative to the start of the whole payload (header included); the body
# starts at 4 and alignment is relative to the body, hence offset = 4 + aligned body offset.

_VM = struct.Struct("<4sB7xQq3d3d")  # header, version, pad, seq, stamp, sf, ar
VEHICLE_MOTION_SIZE = _VM.size  # 76

_PC = struct.Struct("<4sBB6xQQqQ19d")  # header, version, state, pad, seq, tick, stamp, in_seq
PLATFORM_COMMAND_SIZE = _PC.size  # 196

_RM = struct.Struct("<4sBB6xQqqQ3d3d")
RECEIVED_MOTION_SIZE = _RM.size  # 92

_TT = struct.Struct("<4sBBB5xQQqqqqqdd4i4B2B")  # 106 bytes, no tail padding
TICK_TIMING_SIZE = _TT.size

VEHICLE_MOTION_DTYPE = np.dtype(
    {
        "names": ["version", "seq", "stamp_ns", "specific_force", "angular_rate"],
        "formats": ["u1", "<u8", "<i8", ("<f8", 3), ("<f8", 3)],
        "offsets": [4, 12, 20, 28, 52],
        "itemsize": VEHICLE_MOTION_SIZE,
    }
)
PLATFORM_COMMAND_DTYPE = np.dtype(
    {
        "names": ["version", "state", "seq", "tick", "stamp_ns", "input_seq", "row"],
        "formats": ["u1", "u1", "<u8", "<u8", "<i8", "<u8", ("<f8", 19)],
        "offsets": [4, 5, 12, 20, 28, 36, 44],
        "itemsize": PLATFORM_COMMAND_SIZE,
    }
)
RECEIVED_MOTION_DTYPE = np.dtype(
    {
        "names": [
            "version", "verdict", "seq", "stamp_ns", "receive_ns", "applied_tick",
            "specific_force", "angular_rate",
        ],
        "formats": ["u1", "u1", "<u8", "<i8", "<i8", "<u8", ("<f8", 3), ("<f8", 3)],
        "offsets": [4, 5, 12, 20, 28, 36, 44, 68],
        "itemsize": RECEIVED_MOTION_SIZE,
    }
)  # fmt: skip
TICK_TIMING_DTYPE = np.dtype(
    {
        "names": [
            "version", "state", "inside_mask", "tick", "input_seq", "deadline_ns", "start_ns",
            "end_ns", "input_receive_ns", "publish_ns", "lateness_us", "compute_us", "region",
            "active_bound", "tilt_bound",
        ],
        "formats": [
            "u1", "u1", "u1", "<u8", "<u8", "<i8", "<i8", "<i8", "<i8", "<i8", "<f8", "<f8",
            ("<i4", 4), ("u1", 4), ("u1", 2),
        ],
        "offsets": [4, 5, 6, 12, 20, 28, 36, 44, 52, 60, 68, 76, 84, 100, 104],
        "itemsize": TICK_TIMING_SIZE,
    }
)  # fmt: skip

#: Verdict codes of ``ReceivedMotion.verdict``.
VERDICTS = ("accepted", "non_finite", "out_of_range", "out_of_order")


@dataclass(frozen=True)
class VehicleMotion:
    """One vehicle sample: ``specific_force`` m/s² and ``angular_rate`` rad/s, body frame."""

    seq: int
    stamp_ns: int
    specific_force: tuple[float, float, float]
    angular_rate: tuple[float, float, float]


@dataclass(frozen=True)
class PlatformCommand:
    """One platform command; ``row`` holds the 19 ``COMMAND_COLUMNS``."""

    state: int
    seq: int
    tick: int
    stamp_ns: int
    input_seq: int
    row: tuple[float, ...]


def _check(payload: bytes | bytearray | memoryview, size: int, what: str) -> None:
    n = len(payload)
    if n != size:
        raise ProtocolError(f"{what}: payload is {n} bytes, expected {size}")
    header = bytes(payload[:4])
    if header != CDR_HEADER:
        raise ProtocolError(
            f"{what}: encapsulation header {header.hex(' ')} is not CDR_LE (00 01 00 00)"
        )
    if payload[4] != VERSION:
        raise ProtocolError(f"{what}: version {payload[4]} is not supported (expected {VERSION})")


def encode_vehicle_motion(
    seq: int, stamp_ns: int, specific_force: Sequence[float], angular_rate: Sequence[float]
) -> bytes:
    """Serialise one ``mca_msgs/msg/VehicleMotion`` (76 bytes)."""
    try:
        return _VM.pack(CDR_HEADER, VERSION, seq, stamp_ns, *specific_force, *angular_rate)
    except struct.error as exc:
        raise ProtocolError(f"VehicleMotion: cannot encode: {exc}") from None


def decode_vehicle_motion(payload: bytes | bytearray | memoryview) -> VehicleMotion:
    """Parse one ``VehicleMotion``; wrong length, header or version → ``ProtocolError``."""
    _check(payload, VEHICLE_MOTION_SIZE, "VehicleMotion")
    _, _, seq, stamp, fx, fy, fz, p, q, r = _VM.unpack(payload)
    return VehicleMotion(seq, stamp, (fx, fy, fz), (p, q, r))


def encode_platform_command(
    state: int, seq: int, tick: int, stamp_ns: int, input_seq: int, row: Sequence[float]
) -> bytes:
    """Serialise one ``mca_msgs/msg/PlatformCommand`` (196 bytes); ``row`` has 19 values."""
    if len(row) != len(COMMAND_COLUMNS):
        raise ProtocolError(f"PlatformCommand: row has {len(row)} values, expected 19")
    try:
        return _PC.pack(CDR_HEADER, VERSION, state, seq, tick, stamp_ns, input_seq, *row)
    except struct.error as exc:
        raise ProtocolError(f"PlatformCommand: cannot encode: {exc}") from None


def decode_platform_command(payload: bytes | bytearray | memoryview) -> PlatformCommand:
    """Parse one ``PlatformCommand``; wrong length, header or version → ``ProtocolError``."""
    _check(payload, PLATFORM_COMMAND_SIZE, "PlatformCommand")
    fields = _PC.unpack(payload)
    state = fields[2]
    if state >= len(STATES):
        raise ProtocolError(f"PlatformCommand: state {state} is not one of 0..4")
    return PlatformCommand(state, fields[3], fields[4], fields[5], fields[6], tuple(fields[7:]))


def encode_received_motion(
    verdict: int,
    seq: int,
    stamp_ns: int,
    receive_ns: int,
    applied_tick: int,
    specific_force: Sequence[float],
    angular_rate: Sequence[float],
) -> bytes:
    """Serialise one ``mca_msgs/msg/ReceivedMotion`` (log record of a received sample)."""
    return _RM.pack(
        CDR_HEADER, VERSION, verdict, seq, stamp_ns, receive_ns, applied_tick,
        *specific_force, *angular_rate,
    )  # fmt: skip


def encode_tick_timing(
    state: int,
    inside_mask: int,
    tick: int,
    input_seq: int,
    deadline_ns: int,
    start_ns: int,
    end_ns: int,
    input_receive_ns: int,
    publish_ns: int,
    lateness_us: float,
    compute_us: float,
    region: Sequence[int],
    active_bound: Sequence[int],
    tilt_bound: Sequence[int],
) -> bytes:
    """Serialise one ``mca_msgs/msg/TickTiming`` (log record of one tick)."""
    return _TT.pack(
        CDR_HEADER, VERSION, state, inside_mask, tick, input_seq, deadline_ns, start_ns,
        end_ns, input_receive_ns, publish_ns, lateness_us, compute_us, *region,
        *active_bound, *tilt_bound,
    )  # fmt: skip


def _bulk(payloads: bytes | Sequence[bytes], dtype: np.dtype, what: str) -> np.ndarray:
    blob = payloads if isinstance(payloads, bytes | bytearray) else b"".join(payloads)
    size = dtype.itemsize
    if len(blob) % size:
        raise ProtocolError(
            f"{what}: {len(blob)} bytes is not a whole number of {size}-byte messages"
        )
    arr = np.frombuffer(blob, dtype=dtype)
    if len(arr):
        raw = np.frombuffer(blob, dtype=np.uint8).reshape(len(arr), size)
        if np.any(raw[:, :4] != np.frombuffer(CDR_HEADER, dtype=np.uint8)):
            raise ProtocolError(f"{what}: a payload does not start with CDR_LE header 00 01 00 00")
        if np.any(arr["version"] != VERSION):
            raise ProtocolError(f"{what}: a payload has an unsupported version")
    return arr


def vehicle_motion_array(payloads: bytes | Sequence[bytes]) -> np.ndarray:
    """Bulk-decode concatenated ``VehicleMotion`` payloads into a structured array."""
    return _bulk(payloads, VEHICLE_MOTION_DTYPE, "VehicleMotion")


def platform_command_array(payloads: bytes | Sequence[bytes]) -> np.ndarray:
    """Bulk-decode concatenated ``PlatformCommand`` payloads into a structured array."""
    return _bulk(payloads, PLATFORM_COMMAND_DTYPE, "PlatformCommand")


def received_motion_array(payloads: bytes | Sequence[bytes]) -> np.ndarray:
    """Bulk-decode concatenated ``ReceivedMotion`` payloads into a structured array."""
    return _bulk(payloads, RECEIVED_MOTION_DTYPE, "ReceivedMotion")


def tick_timing_array(payloads: bytes | Sequence[bytes]) -> np.ndarray:
    """Bulk-decode concatenated ``TickTiming`` payloads into a structured array."""
    return _bulk(payloads, TICK_TIMING_DTYPE, "TickTiming")


#: ROS 2 type name → (message definition, fixed payload size, numpy dtype).
SCHEMAS: dict[str, tuple[str, int, np.dtype]] = {
    "mca_msgs/msg/VehicleMotion": (VEHICLE_MOTION_MSG, VEHICLE_MOTION_SIZE, VEHICLE_MOTION_DTYPE),
    "mca_msgs/msg/PlatformCommand": (
        PLATFORM_COMMAND_MSG,
        PLATFORM_COMMAND_SIZE,
        PLATFORM_COMMAND_DTYPE,
    ),
    "mca_msgs/msg/ReceivedMotion": (
        RECEIVED_MOTION_MSG,
        RECEIVED_MOTION_SIZE,
        RECEIVED_MOTION_DTYPE,
    ),
    "mca_msgs/msg/TickTiming": (TICK_TIMING_MSG, TICK_TIMING_SIZE, TICK_TIMING_DTYPE),
    "mca_msgs/msg/ActuatorCommand": (
        ACTUATOR_COMMAND_MSG,
        ACTUATOR_COMMAND_SIZE,
        ACTUATOR_COMMAND_DTYPE,
    ),
}
