"""Salvage a truncated or corrupt MCAP file (e.g. the log of a server killed with -9).

The records are walked in file order. Every intact schema, channel, message, metadata
record and attachment is written to a new, valid file (with summary and indexes); the
messages of a chunk are kept only if the whole chunk is intact (its CRC checks). A record
that is cut short or damaged is skipped: reading resynchronises on the next intact chunk
(a chunk opcode whose record parses and whose CRC checks), so one flipped byte costs one
chunk, not the rest of the file. The schemas and channels of an intact summary section are
taken first, so a damaged first chunk (which holds every channel record) costs only itself.
The output is written to a temporary file next to it and renamed at the end: a failed
recover leaves no file behind.
"""

from __future__ import annotations

import dataclasses
import io
import os
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import zstandard
from mcap.records import Attachment, Channel, Chunk, Footer, McapRecord, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType, Writer

from mca_server.errors import LogError
from mca_server.files import check_output, read_input
from mca_server.log.reader import MAGIC, chunk_data

_OP_CHUNK_BYTE = b"\x06"
#: Bytes of a chunk record besides its compression name and data: opcode, length, start and
#: end time, uncompressed size, CRC, the name's length, the data's length.
_CHUNK_FIXED = 1 + 8 + 8 + 8 + 8 + 4 + 4 + 8
#: Bytes of the footer record: opcode, length, summary start, summary offset start, CRC.
_FOOTER_LEN = 1 + 8 + 8 + 8 + 4
#: Record opcodes of MCAP (header 0x01 ... data end 0x0F); another byte is no record.
_OPCODES = range(0x01, 0x10)


@dataclass
class RecoverReport:
    """What was salvaged."""

    messages: dict[str, int] = field(default_factory=dict)
    chunks: int = 0
    metadata: int = 0
    attachments: int = 0
    complete: bool = False  # the input had its footer (was not truncated)
    stopped_at: str = ""  # why reading stopped, if it did early
    bytes_read: int = 0
    bytes_total: int = 0
    skipped: int = 0  # damaged records skipped (reading went on at the next intact chunk)
    bytes_skipped: int = 0

    @property
    def total_messages(self) -> int:
        return sum(self.messages.values())


def recover(src: str | Path, dst: str | Path) -> RecoverReport:
    """Copy every intact record of ``src`` into a valid MCAP ``dst``."""
    src, dst = Path(src), Path(dst)
    check_output(dst, "recovered log", LogError)
    if dst.exists() and src.resolve() == dst.resolve():
        raise LogError("recover: the output must be a different file than the input")
    raw = read_input(src, "log", LogError)
    if raw[:8] != MAGIC:
        raise LogError(f"recover: nothing readable in '{src}' (not an MCAP file: bad magic)")
    report = RecoverReport(bytes_total=len(raw))
    partial = dst.with_name(f".{dst.name}.{os.getpid()}.partial")
    try:
        with open(partial, "wb") as fout:
            salvage = _Salvage(fout, report)
            _summary_channels(raw, salvage)
            _walk(raw, salvage)
            salvage.writer.finish()  # type: ignore[no-untyped-call]
        if not salvage.channels and report.total_messages == 0 and report.metadata == 0:
            raise LogError(f"recover: nothing readable in '{src}' ({report.stopped_at})")
        os.replace(partial, dst)
    finally:
        partial.unlink(missing_ok=True)
    return report


class _Salvage:
    """The writer of the output and the ids it gave to the input's schemas and channels."""

    def __init__(self, fout: io.BufferedWriter, report: RecoverReport) -> None:
        self.writer = Writer(fout, chunk_size=1024 * 1024, compression=CompressionType.ZSTD)
        self.writer.start(profile="ros2", library="mca-server/recover")
        self.report = report
        self.schema_map: dict[int, int] = {}
        self.channel_map: dict[int, int] = {}
        self.channels: dict[int, Channel] = {}

    def add(self, record: McapRecord, inner: list[McapRecord] | None) -> None:
        if isinstance(record, Chunk):
            for r in inner or []:
                self.add(r, None)
            self.report.chunks += 1
        elif isinstance(record, Schema):
            if record.id not in self.schema_map:
                self.schema_map[record.id] = self.writer.register_schema(
                    record.name, record.encoding, record.data
                )
        elif isinstance(record, Channel):
            self._channel(record)
        elif isinstance(record, Message):
            if record.channel_id in self.channel_map:  # else its channel record was lost
                self.writer.add_message(
                    self.channel_map[record.channel_id], record.log_time, record.data,
                    record.publish_time, record.sequence,
                )  # fmt: skip
                self.report.messages[self.channels[record.channel_id].topic] += 1
        elif isinstance(record, Metadata):
            self.writer.add_metadata(record.name, dict(record.metadata))
            self.report.metadata += 1
        elif isinstance(record, Attachment):
            self.writer.add_attachment(
                record.create_time, record.log_time, record.name, record.media_type, record.data
            )
            self.report.attachments += 1
        elif isinstance(record, Footer):
            self.report.complete = True

    def _channel(self, c: Channel) -> None:
        if c.id in self.channel_map:
            return
        self.channels[c.id] = c
        sid = self.schema_map.get(c.schema_id, 0) if c.schema_id else 0
        self.channel_map[c.id] = self.writer.register_channel(
            c.topic, c.message_encoding, sid, dict(c.metadata)
        )
        self.report.messages.setdefault(c.topic, 0)


def _summary_channels(raw: bytes, salvage: _Salvage) -> None:
    """Take the schemas and channels of the summary section first, if the footer is intact
    and the summary's CRC checks: the writer puts every channel record in the first chunk,
    and without this a damaged first chunk would cost every message of the file."""
    at = len(raw) - len(MAGIC) - _FOOTER_LEN
    if at < len(MAGIC) or raw[-len(MAGIC) :] != MAGIC:
        return
    footer, _ = _record_at(raw, at)
    if not (isinstance(footer, Footer) and len(MAGIC) <= footer.summary_start < at):
        return
    covered = raw[footer.summary_start : at + _FOOTER_LEN - 4]  # up to the CRC field
    if footer.summary_crc and zlib.crc32(covered) != footer.summary_crc:
        return
    off = footer.summary_start
    while off < at:
        record, off = _record_at(raw, off)
        if record is None:
            return
        if isinstance(record, Schema | Channel):
            salvage.add(record, None)


def _walk(raw: bytes, salvage: _Salvage) -> None:
    report, off, n = salvage.report, 8, len(raw)
    while off < n:
        record, end = _record_at(raw, off)
        inner = _chunk_records(record) if isinstance(record, Chunk) else None
        if record is None or (isinstance(record, Chunk) and inner is None):
            why = "cut short" if end > n else "damaged"
            resume = _next_chunk(raw, off + 1)
            if resume is None:
                report.stopped_at = f"record at byte {off} is {why}; no intact chunk after it"
                return
            report.skipped += 1
            report.bytes_skipped += resume - off
            off = resume
            continue
        salvage.add(record, inner)
        off = report.bytes_read = end
        if isinstance(record, Footer):
            return


def _record_at(raw: bytes, off: int) -> tuple[McapRecord | None, int]:
    """The record at ``off`` and where it ends, or (None, end) if it is not an intact
    record (``end`` past the file if it is cut short)."""
    if off + 9 > len(raw) or raw[off] not in _OPCODES:
        return None, off + 9
    (length,) = struct.unpack_from("<Q", raw, off + 1)
    end = off + 9 + length
    if end > len(raw):
        return None, end
    reader = StreamReader(io.BytesIO(raw[off:end]), skip_magic=True, emit_chunks=True)
    try:
        record: Any = next(iter(reader.records))
    except Exception:
        return None, end
    if (
        isinstance(record, Chunk)
        and _CHUNK_FIXED + len(record.compression.encode()) + len(record.data) != end - off
    ):  # the record length disagrees with the chunk's own: its framing is damaged
        return None, end
    return record, end


def _chunk_records(chunk: Chunk) -> list[McapRecord] | None:
    """The records of an intact chunk (its CRC checks), or None. Decompressed by the
    reader's bounded ``chunk_data``, never by what a damaged frame header declares."""
    try:
        dctx = zstandard.ZstdDecompressor()  # one each: recover may run in several threads
        data = chunk_data(chunk.compression, chunk.data, chunk.uncompressed_size, 0, dctx)
        return breakup_chunk(dataclasses.replace(chunk, compression="", data=data), True)
    except Exception:
        return None


def _next_chunk(raw: bytes, start: int) -> int | None:
    """Offset of the next intact chunk at or after ``start`` that carries a CRC."""
    at = raw.find(_OP_CHUNK_BYTE, start)
    while at != -1:
        record, _ = _record_at(raw, at)
        crc_checked = isinstance(record, Chunk) and record.uncompressed_crc != 0
        if crc_checked and _chunk_records(record) is not None:  # type: ignore[arg-type]
            return at
        at = raw.find(_OP_CHUNK_BYTE, at + 1)
    return None
