"""A valid table file taken apart and put back together, for corruption and fuzz tests.

``parts(data)`` splits a ``.mcat`` file into (header hash, producer, metadata dict, payload);
``pack(...)`` writes them back with a correct layout, padding and CRC, so that a test can
change one thing (the embedded config, an array shape, the nesting of the JSON) and nothing
else: the readers must then find that one thing.
"""

from __future__ import annotations

import json
import struct
import zlib
from pathlib import Path
from typing import Any

from mca_server.table import file_format as table_io
from synthetic_table import write_grid_table


def valid_table(path: Path) -> bytes:
    """The bytes of a small valid table (the synthetic heave grid, small config)."""
    return write_grid_table(path, k=3, stable_law=True).read_bytes()


def parts(data: bytes) -> tuple[bytes, bytes, dict[str, Any], bytes]:
    """(raw config hash, raw producer, metadata, payload) of a valid table file."""
    _, _, _, meta_len, payload_len, raw_hash, producer = table_io.HEADER.unpack_from(data)
    meta = json.loads(data[table_io.HEADER_LEN : table_io.HEADER_LEN + meta_len])
    at = table_io.align8(table_io.HEADER_LEN + meta_len)
    return raw_hash, producer, meta, data[at : at + payload_len]


def pack(raw_hash: bytes, producer: bytes, meta: dict[str, Any] | bytes, payload: bytes) -> bytes:
    """A table file of these parts, laid out and CRC'd as the writer does."""
    text = meta if isinstance(meta, bytes) else json.dumps(meta, separators=(",", ":")).encode()
    head = table_io.HEADER.pack(
        table_io.MAGIC, table_io.FORMAT_MAJOR, table_io.FORMAT_MINOR, len(text), len(payload),
        raw_hash, producer,
    )  # fmt: skip
    pad = b"\0" * (
        table_io.align8(table_io.HEADER_LEN + len(text)) - table_io.HEADER_LEN - len(text)
    )
    body = head + text + pad + payload
    return body + struct.pack("<I", zlib.crc32(body))


def recrc(data: bytes | bytearray) -> bytes:
    """``data`` with its last 4 bytes replaced by the CRC-32 of the rest (a forger's step)."""
    body = bytes(data[:-4])
    return body + struct.pack("<I", zlib.crc32(body))
