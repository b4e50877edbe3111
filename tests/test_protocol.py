"""Wire format: exact bytes, round trips, strict rejection, schema text agrees with bytes."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from mca_server.errors import ConfigError, ProtocolError
from mca_server.log.decode import cdr_decoder
from mca_server.wire import protocol
from mca_server.wire.keys import RigKeys

# The worked example of docs/protocol.md, byte for byte.
DOC_EXAMPLE_HEX = (
    "00 01 00 00 01 00 00 00 00 00 00 00 2a 00 00 00 00 00 00 00"
    " 00 ca 9a 3b 00 00 00 00 00 00 00 00 00 00 f8 3f 00 00 00 00"
    " 00 00 00 00 1f 85 eb 51 b8 9e 23 40 00 00 00 00 00 00 00 00"
    " 00 00 00 00 00 00 00 00 9a 99 99 99 99 99 b9 3f"
)


def test_vehicle_motion_doc_example_bytes() -> None:
    data = protocol.encode_vehicle_motion(42, 1_000_000_000, [1.5, 0.0, 9.81], [0.0, 0.0, 0.1])
    assert data.hex(" ") == DOC_EXAMPLE_HEX
    assert len(data) == protocol.VEHICLE_MOTION_SIZE == 76
    msg = protocol.decode_vehicle_motion(data)
    assert msg == protocol.VehicleMotion(42, 1_000_000_000, (1.5, 0.0, 9.81), (0.0, 0.0, 0.1))


def test_platform_command_round_trip_is_exact() -> None:
    rng = np.random.default_rng(7)
    row = tuple(float(v) for v in rng.normal(size=19))
    data = protocol.encode_platform_command(2, 17, 16, 123456789, 9, row)
    assert len(data) == 196
    cmd = protocol.decode_platform_command(data)
    assert (cmd.state, cmd.seq, cmd.tick, cmd.stamp_ns, cmd.input_seq) == (2, 17, 16, 123456789, 9)
    assert cmd.row == row  # bit-exact floats


@pytest.mark.parametrize(
    ("mutate", "match"),
    [
        (lambda b: b[:-1], "75 bytes, expected 76"),
        (lambda b: b + b"\x00", "77 bytes"),
        (lambda b: b"\x00\x00" + b[2:], "not CDR_LE"),
        (lambda b: b[:4] + b"\x02" + b[5:], "version 2"),
        (lambda b: b"", "0 bytes"),
    ],
)
def test_vehicle_motion_rejects_malformed(mutate, match) -> None:  # type: ignore[no-untyped-def]
    good = protocol.encode_vehicle_motion(1, 0, [0, 0, 9.81], [0, 0, 0])
    with pytest.raises(ProtocolError, match=match):
        protocol.decode_vehicle_motion(mutate(good))


def test_platform_command_rejects_bad_state_and_row() -> None:
    good = bytearray(protocol.encode_platform_command(0, 1, 0, 0, 0, [0.0] * 19))
    good[5] = 9
    with pytest.raises(ProtocolError, match="state 9"):
        protocol.decode_platform_command(bytes(good))
    with pytest.raises(ProtocolError, match="18 values"):
        protocol.encode_platform_command(0, 1, 0, 0, 0, [0.0] * 18)
    with pytest.raises(ProtocolError, match="cannot encode"):
        protocol.encode_vehicle_motion(-1, 0, [0, 0, 0], [0, 0, 0])


def test_nan_survives_the_wire_to_be_rejected_by_the_core() -> None:
    data = protocol.encode_vehicle_motion(3, 0, [math.nan, 0.0, math.inf], [0, 0, 0])
    msg = protocol.decode_vehicle_motion(data)
    assert math.isnan(msg.specific_force[0]) and math.isinf(msg.specific_force[2])


@pytest.mark.parametrize("type_name", sorted(protocol.SCHEMAS))
def test_schema_text_matches_struct_layout(type_name: str) -> None:
    """The generic ros2msg walker (what Foxglove does) and the struct layout agree."""
    text, size, dtype = protocol.SCHEMAS[type_name]
    rng = np.random.default_rng(1)
    raw = bytearray(rng.integers(0, 256, size=size, dtype=np.uint8).tobytes())
    raw[:5] = b"\x00\x01\x00\x00\x01"
    decoded = cdr_decoder(text)(bytes(raw))
    arr = np.frombuffer(bytes(raw), dtype=dtype)[0]
    names = dtype.names
    assert names is not None
    walked = list(decoded)
    # every dtype field is the same bits as the walker's field(s) of the same name
    for name in names:
        row = name == "row"
        vals = [decoded[c] for c in protocol.COMMAND_COLUMNS] if row else decoded[name]
        got = np.asarray(arr[name]).ravel()
        want = np.asarray(vals, dtype=got.dtype).ravel()
        assert got.tobytes() == want.tobytes(), (type_name, name)
    assert len(walked) >= len(names)


def test_bulk_decode_matches_single_decode() -> None:
    payloads = [
        protocol.encode_vehicle_motion(i, i * 1000, [i, -i, 9.81], [0.1 * i, 0, 0])
        for i in range(1, 50)
    ]
    arr = protocol.vehicle_motion_array(payloads)
    assert arr["seq"].tolist() == list(range(1, 50))
    assert arr["specific_force"][10].tolist() == [11.0, -11.0, 9.81]
    with pytest.raises(ProtocolError, match="whole number"):
        protocol.vehicle_motion_array(b"".join(payloads)[:-3])
    bad = bytearray(b"".join(payloads))
    bad[76 * 5 + 4] = 7
    with pytest.raises(ProtocolError, match="version"):
        protocol.vehicle_motion_array(bytes(bad))


def test_struct_sizes_are_stable() -> None:
    assert struct.calcsize("<4sB7xQq3d3d") == protocol.VEHICLE_MOTION_SIZE
    assert (protocol.PLATFORM_COMMAND_SIZE, protocol.RECEIVED_MOTION_SIZE) == (196, 92)
    assert protocol.TICK_TIMING_SIZE == 106


def test_keys() -> None:
    k = RigKeys("mca", "rig7")
    assert k.vehicle_motion == "mca/rig7/vehicle/motion"
    assert k.platform_command == "mca/rig7/platform/command"
    assert (k.status, k.control, k.config, k.alive) == (
        "mca/rig7/status", "mca/rig7/control", "mca/rig7/config", "mca/rig7/alive",
    )  # fmt: skip
    for bad in ("", "a/b", "r*", "x y"):
        with pytest.raises(ConfigError):
            RigKeys("mca", bad)
