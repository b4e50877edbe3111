"""Fuzzing of the wire decoder (``mca_server.wire.protocol``): arbitrary and mutated payloads
decode to a message that encodes back to the same message, or raise ``ProtocolError``; nothing
else. Seeded; 100 examples per test in the suite, 20 000 with ``HYPOTHESIS_PROFILE=fuzz``
(``make fuzz``: 100 000 payloads over the five tests)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from mca_server.errors import ProtocolError
from mca_server.wire import protocol

#: A warning (numpy, hypothesis) is a finding too: the user would see it.
pytestmark = pytest.mark.filterwarnings("error")

MOTION = protocol.encode_vehicle_motion(7, 123_456_789, [0.1, -0.2, 9.81], [0.0, 0.01, -0.02])
COMMAND = protocol.encode_platform_command(2, 8, 9, 10, 7, [float(i) / 7 for i in range(19)])
BULK: dict[str, Callable[[bytes], np.ndarray]] = {
    "mca_msgs/msg/VehicleMotion": protocol.vehicle_motion_array,
    "mca_msgs/msg/PlatformCommand": protocol.platform_command_array,
    "mca_msgs/msg/ReceivedMotion": protocol.received_motion_array,
    "mca_msgs/msg/TickTiming": protocol.tick_timing_array,
}


def mutated(valid: bytes) -> st.SearchStrategy[bytes]:
    """``valid`` with a few bytes flipped, cut short or extended."""

    def apply(flips: list[tuple[int, int]], keep: int, tail: bytes) -> bytes:
        b = bytearray(valid)
        for at, mask in flips:
            b[at % len(b)] ^= mask
        return bytes(b[:keep]) + tail

    return st.builds(
        apply,
        st.lists(st.tuples(st.integers(0, len(valid) - 1), st.integers(0, 255)), max_size=6),
        st.integers(0, len(valid)) | st.just(len(valid)),
        st.just(b"") | st.binary(max_size=8),
    )


def motion_roundtrip(data: bytes) -> None:
    try:
        m = protocol.decode_vehicle_motion(data)
    except ProtocolError:
        return
    again = protocol.encode_vehicle_motion(m.seq, m.stamp_ns, m.specific_force, m.angular_rate)
    assert repr(protocol.decode_vehicle_motion(again)) == repr(m)  # padding bytes aside


def command_roundtrip(data: bytes) -> None:
    try:
        c = protocol.decode_platform_command(data)
    except ProtocolError:
        return
    assert c.state < len(protocol.STATES)
    again = protocol.encode_platform_command(c.state, c.seq, c.tick, c.stamp_ns, c.input_seq,
                                             c.row)  # fmt: skip
    assert repr(protocol.decode_platform_command(again)) == repr(c)


@given(st.binary(max_size=240))
def test_arbitrary_bytes_decode_or_raise_protocol_error(data: bytes) -> None:
    motion_roundtrip(data)
    command_roundtrip(data)


@given(mutated(MOTION))
def test_mutated_vehicle_motion(data: bytes) -> None:
    motion_roundtrip(data)


@given(mutated(COMMAND))
def test_mutated_platform_command(data: bytes) -> None:
    command_roundtrip(data)


@given(st.sampled_from(sorted(BULK)), st.binary(max_size=1024))
def test_bulk_decoders_on_arbitrary_bytes(name: str, data: bytes) -> None:
    try:
        arr = BULK[name](data)
    except ProtocolError:
        return
    assert arr.dtype.itemsize == protocol.SCHEMAS[name][1] and arr.tobytes() == data


@given(st.integers(1, 5).flatmap(lambda n: mutated(MOTION * n)))
def test_bulk_decoder_on_mutated_runs(data: bytes) -> None:
    try:
        arr = protocol.vehicle_motion_array(data)
    except ProtocolError:
        return
    assert arr.tobytes() == data and bool(np.all(arr["version"] == protocol.VERSION))
