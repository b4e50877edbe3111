"""``mca_msgs/msg/ActuatorCommand``: the encoding, its errors, the bulk decoder, and the MCAP
channel read back by the ROS 2 decoder (the schema text, not the struct layout)."""

from __future__ import annotations

from pathlib import Path

import pytest
from mcap.reader import make_reader

from mca_server.errors import ProtocolError
from mca_server.log.decode import DecoderFactory, cdr_decoder
from mca_server.log.recorder import Recorder
from mca_server.wire import protocol
from mca_server.wire.actuators import (
    ACTUATOR_COMMAND_MSG,
    ACTUATOR_COMMAND_SIZE,
    actuator_command_array,
    decode_actuator_command,
    encode_actuator_command,
)

LENGTHS = [1.3 + 0.01 * i for i in range(6)]
RATES = [-0.1 * i for i in range(6)]


def test_round_trip_and_schema_decoder_agree() -> None:
    data = encode_actuator_command(3, 7, 11, 123_456_789, LENGTHS, RATES, [1.0, -2.0, 0.5, 0.0])
    assert len(data) == ACTUATOR_COMMAND_SIZE == 164
    msg = decode_actuator_command(data)
    assert (msg.rails, msg.seq, msg.tick, msg.stamp_ns) == (3, 7, 11, 123_456_789)
    assert list(msg.length) == LENGTHS and list(msg.length_rate) == RATES
    ros = cdr_decoder(ACTUATOR_COMMAND_MSG)(data)
    assert ros["length"] == LENGTHS and ros["length_rate"] == RATES
    assert (ros["rails"], ros["seq"], ros["rail_x"], ros["rail_y"]) == (3, 7, 1.0, -2.0)
    arr = actuator_command_array([data, data])
    assert arr["seq"].tolist() == [7, 7] and arr["length"][1].tolist() == LENGTHS
    assert protocol.SCHEMAS["mca_msgs/msg/ActuatorCommand"][1] == ACTUATOR_COMMAND_SIZE


@pytest.mark.parametrize(
    ("payload", "message"),
    [
        (b"\x00" * 10, "payload is 10 bytes, expected 164"),
        (b"\x00\x00\x00\x00" + b"\x01" + b"\x00" * 159, "header 00 00 00 00"),
        (b"\x00\x01\x00\x00" + b"\x02" + b"\x00" * 159, "version 2"),
        (b"\x00\x01\x00\x00" + b"\x01\x04" + b"\x00" * 158, "rails 4"),
    ],
)
def test_bad_payloads_are_refused(payload: bytes, message: str) -> None:
    with pytest.raises(ProtocolError, match=message):
        decode_actuator_command(payload)


def test_encode_refuses_wrong_counts() -> None:
    with pytest.raises(ProtocolError, match="6 lengths"):
        encode_actuator_command(0, 1, 1, 1, LENGTHS[:5], RATES)


def test_the_mcap_channel_decodes_with_the_ros2_decoder(tmp_path: Path) -> None:
    log = tmp_path / "a.mcap"
    rec = Recorder(log)
    payloads = [encode_actuator_command(0, k + 1, k, 1000 + k, LENGTHS, RATES) for k in range(50)]
    rec.put_many("/platform/actuators", [1_000_000 + k for k in range(50)], payloads)
    rec.close()
    seen = []
    with open(log, "rb") as f:
        reader = make_reader(f, validate_crcs=True, decoder_factories=[DecoderFactory()])
        for schema, channel, _msg, decoded in reader.iter_decoded_messages(
            topics=["/platform/actuators"]
        ):
            assert schema is not None and schema.name == "mca_msgs/msg/ActuatorCommand"
            assert schema.encoding == "ros2msg" and channel.message_encoding == "cdr"
            seen.append(decoded)
    assert [d["seq"] for d in seen] == list(range(1, 51))
    assert seen[0]["length"] == LENGTHS and seen[-1]["length_rate"] == RATES
