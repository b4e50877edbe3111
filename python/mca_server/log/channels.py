"""The channels of an mca log, in one place for both writers.

The Python ``Recorder`` (``mca_server.log.recorder``) and the Rust ``_core.McapLog`` register
these channels in this order (ids 1, 2, ...), so their files carry the same schemas and
channels; the schema texts come from ``protocol.SCHEMAS`` and ``JSON_TOPICS``.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mca_server.version import __version__
from mca_server.wire import protocol

if TYPE_CHECKING:
    from mca_server._core import McapLog

PROFILE = "ros2"
LIBRARY = f"mca-server/{__version__}"

#: topic → ROS 2 type name of the CDR channels.
CDR_TOPICS = {
    "/vehicle/motion": "mca_msgs/msg/ReceivedMotion",
    "/platform/command": "mca_msgs/msg/PlatformCommand",
    "/tick": "mca_msgs/msg/TickTiming",
    "/platform/actuators": "mca_msgs/msg/ActuatorCommand",
}

_EVENT_SCHEMA = {
    "type": "object",
    "properties": {
        "kind": {"type": "string", "description": "state | request | fault | info | ..."},
        "tick": {"type": "integer"},
        "time_ns": {"type": "integer", "description": "CLOCK_MONOTONIC ns"},
    },
    "required": ["kind"],
    "additionalProperties": True,
}
_REJECTED_SCHEMA = {
    "type": "object",
    "properties": {
        "seq": {"type": "integer"},
        "reason": {"type": "string"},
        "receive_ns": {"type": "integer"},
        "bytes": {"type": "integer"},
    },
    "required": ["reason"],
    "additionalProperties": True,
}
_STATUS_SCHEMA = {
    "type": "object",
    "properties": {"state": {"type": "string"}, "tick": {"type": "integer"}},
    "additionalProperties": True,
}
#: topic → (schema name, JSON schema) of the JSON channels.
JSON_TOPICS: dict[str, tuple[str, dict[str, Any]]] = {
    "/input/rejected": ("mca.RejectedSample", _REJECTED_SCHEMA),
    "/events": ("mca.Event", _EVENT_SCHEMA),
    "/status": ("mca.Status", _STATUS_SCHEMA),
}

#: ``(topic, schema name, schema encoding, schema bytes, message encoding)``.
ChannelDef = tuple[str, str, str, bytes, str]


def log_channels() -> list[ChannelDef]:
    """Every channel of an mca log, in registration order."""
    out: list[ChannelDef] = []
    for topic, type_name in CDR_TOPICS.items():
        text = protocol.SCHEMAS[type_name][0]
        out.append((topic, type_name, "ros2msg", text.encode(), "cdr"))
    for topic, (name, schema) in JSON_TOPICS.items():
        out.append((topic, name, "jsonschema", json.dumps(schema).encode(), "json"))
    return out


def open_mcap_log(
    path: str | Path,
    *,
    metadata: Mapping[str, Mapping[str, str]] | None = None,
    attachments: Sequence[tuple[str, str, bytes]] = (),
    flush_interval_s: float = 0.05,
    library: str = LIBRARY,
) -> McapLog:
    """The Rust writer with the Python ``Recorder``'s channels, metadata and arguments."""
    from mca_server._core import McapLog

    return McapLog(
        str(path), log_channels(), metadata, list(attachments), library, flush_interval_s,
        version=__version__,
    )  # fmt: skip
