"""Salvage a truncated or corrupt MCAP file (e.g. the log of a server killed with -9).

Records are read in order until the first one that is cut short or fails its CRC; every
schema, channel, message, metadata record and attachment read before that point is written
to a new, valid file (with summary and indexes). Messages of a chunk are kept only if the
whole chunk is intact (its CRC checks).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from mcap.records import Attachment, Channel, Chunk, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType, Writer

from mca_server.errors import LogError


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

    @property
    def total_messages(self) -> int:
        return sum(self.messages.values())


def recover(src: str | Path, dst: str | Path) -> RecoverReport:
    """Copy every intact record of ``src`` into a valid MCAP ``dst``."""
    src, dst = Path(src), Path(dst)
    if src.resolve() == dst.resolve():
        raise LogError("recover: the output must be a different file than the input")
    try:
        fin = open(src, "rb")  # noqa: SIM115 - closed below
    except OSError as exc:
        raise LogError(f"cannot read log '{src}': {exc.strerror}") from None
    report = RecoverReport(bytes_total=src.stat().st_size)
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    with fin, open(dst, "wb") as fout:
        writer = Writer(fout, chunk_size=1024 * 1024, compression=CompressionType.ZSTD)
        writer.start(profile="ros2", library="mca-server/recover")
        schema_map: dict[int, int] = {}
        channel_map: dict[int, int] = {}

        def add_schema(s: Schema) -> None:
            if s.id not in schema_map:
                schemas[s.id] = s
                schema_map[s.id] = writer.register_schema(s.name, s.encoding, s.data)

        def add_channel(c: Channel) -> None:
            if c.id not in channel_map:
                channels[c.id] = c
                sid = schema_map.get(c.schema_id, 0) if c.schema_id else 0
                channel_map[c.id] = writer.register_channel(
                    c.topic, c.message_encoding, sid, dict(c.metadata)
                )
                report.messages.setdefault(c.topic, 0)

        def add_message(m: Message) -> None:
            if m.channel_id not in channel_map:
                return  # a message whose channel record was lost cannot be decoded
            writer.add_message(
                channel_map[m.channel_id], m.log_time, m.data, m.publish_time, m.sequence
            )
            report.messages[channels[m.channel_id].topic] += 1

        reader = StreamReader(fin, emit_chunks=True, validate_crcs=False)
        try:
            for record in reader.records:
                if isinstance(record, Schema):
                    add_schema(record)
                elif isinstance(record, Channel):
                    add_channel(record)
                elif isinstance(record, Message):
                    add_message(record)
                elif isinstance(record, Chunk):
                    inner = breakup_chunk(record, validate_crc=True)
                    for r in inner:
                        if isinstance(r, Schema):
                            add_schema(r)
                        elif isinstance(r, Channel):
                            add_channel(r)
                        elif isinstance(r, Message):
                            add_message(r)
                    report.chunks += 1
                elif isinstance(record, Metadata):
                    writer.add_metadata(record.name, dict(record.metadata))
                    report.metadata += 1
                elif isinstance(record, Attachment):
                    writer.add_attachment(
                        record.create_time, record.log_time, record.name, record.media_type,
                        record.data,
                    )  # fmt: skip
                    report.attachments += 1
                elif isinstance(record, Footer):
                    report.complete = True
                report.bytes_read = fin.tell()
        except Exception as exc:  # truncated or corrupt: keep what was read so far
            report.stopped_at = f"{type(exc).__name__}: {exc}"[:200]
        writer.finish()  # type: ignore[no-untyped-call]
    if not channels and report.total_messages == 0 and report.metadata == 0:
        raise LogError(f"recover: nothing readable in '{src}' ({report.stopped_at})")
    return report
