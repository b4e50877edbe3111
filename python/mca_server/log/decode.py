"""An ``mcap`` ``DecoderFactory`` for the log's channels, driven by the schemas in the file.

``ros2msg`` + ``cdr`` channels are decoded by parsing the message definition stored in the
file (primitive fields and fixed-size arrays, which is all mca uses) and walking the CDR
bytes with ROS 2 alignment rules. This is independent of the ``struct`` layouts in
``mca_server.wire.protocol``, so reading a log with it checks that the registered schemas and
the bytes agree, as Foxglove will. ``jsonschema`` + ``json`` channels decode with ``json``.

    reader = make_reader(f, decoder_factories=[DecoderFactory()])
    for schema, channel, message, decoded in reader.iter_decoded_messages(): ...
"""

from __future__ import annotations

import json
import re
import struct
from collections.abc import Callable
from typing import Any

from mcap.decoder import DecoderFactory as _McapDecoderFactory
from mcap.records import Schema

from mca_server.errors import LogError

_PRIMITIVES: dict[str, str] = {
    "bool": "?", "byte": "B", "char": "b", "uint8": "B", "int8": "b", "uint16": "H",
    "int16": "h", "uint32": "I", "int32": "i", "uint64": "Q", "int64": "q",
    "float32": "f", "float64": "d",
}  # fmt: skip
_FIELD = re.compile(r"^([a-z0-9_]+)(?:\[(\d+)\])?\s+([A-Za-z_][A-Za-z0-9_]*)\s*$")


def parse_definition(text: str) -> list[tuple[str, str, int | None]]:
    """Fields ``(name, struct code, fixed array length or None)`` of a flat ros2msg."""
    fields: list[tuple[str, str, int | None]] = []
    for raw in text.splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        if line.startswith("=") or line.startswith("MSG:"):
            break
        m = _FIELD.match(line)
        if m is None or m.group(1) not in _PRIMITIVES:
            raise LogError(f"unsupported ros2msg field line: {raw.strip()!r}")
        fields.append(
            (m.group(3), _PRIMITIVES[m.group(1)], int(m.group(2)) if m.group(2) else None)
        )
    return fields


def cdr_decoder(text: str) -> Callable[[bytes], dict[str, Any]]:
    """A function decoding CDR (XCDR1 LE) payloads of the flat ros2msg ``text``."""
    fields = parse_definition(text)

    def decode(data: bytes) -> dict[str, Any]:
        if data[:4] != b"\x00\x01\x00\x00":
            raise LogError(f"CDR payload header {data[:4].hex(' ')} is not 00 01 00 00")
        out: dict[str, Any] = {}
        pos = 0  # relative to the body
        body = memoryview(data)[4:]
        for name, code, count in fields:
            size = struct.calcsize(code)
            pos = (pos + size - 1) // size * size
            n = 1 if count is None else count
            end = pos + size * n
            if end > len(body):
                raise LogError(f"CDR payload too short for field '{name}'")
            values = struct.unpack_from(f"<{n}{code}", body, pos)
            out[name] = values[0] if count is None else list(values)
            pos = end
        if pos != len(body):
            raise LogError(f"CDR payload has {len(body) - pos} trailing bytes")
        return out

    return decode


class DecoderFactory(_McapDecoderFactory):
    """Decodes mca's ``cdr`` (ros2msg) and ``json`` channels."""

    def decoder_for(
        self, message_encoding: str, schema: Schema | None
    ) -> Callable[[bytes], Any] | None:
        if message_encoding == "cdr" and schema is not None and schema.encoding == "ros2msg":
            return cdr_decoder(schema.data.decode())
        if message_encoding == "json":
            return lambda data: json.loads(data)
        return None
