"""Fast bulk reading of an mca MCAP log: every message of a topic as one byte string.

The ``mcap`` library builds one Python object per record (a few µs each); a 10-minute
1 kHz log has ~2 million records, so the audit reads the records itself: the top-level
records in order, each chunk decompressed once, and inside it only the message header
is unpacked. Fixed-size CDR payloads are then decoded in bulk by ``mca_server.wire.protocol``.
Reading stops at the data end, the footer, or the first truncated/corrupt record (a
crashed server's log is audited as far as it is intact).
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import zstandard

from mca_server.errors import LogError
from mca_server.files import read_input

MAGIC = b"\x89MCAP0\r\n"
_OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK, _OP_MESSAGE_INDEX = 0x04, 0x05, 0x06, 0x07
_OP_ATTACHMENT, _OP_METADATA, _OP_DATA_END, _OP_FOOTER = 0x09, 0x0C, 0x0F, 0x02
_MSG = struct.Struct("<QHIQ")  # record length, channel id, sequence, log_time
#: Largest uncompressed chunk read (bytes); the recorder writes chunks of about 1 MiB.
MAX_CHUNK_BYTES = 256 * 1024 * 1024


@dataclass
class Topic:
    """All messages of one topic: payloads and log times (ns), in file order."""

    name: str
    encoding: str
    parts: list[bytes] = field(default_factory=list)
    times: list[int] = field(default_factory=list)
    fixed_size: int = 0  # payload size if every message of the topic has it, else 0

    @property
    def data(self) -> bytes:
        return b"".join(self.parts)

    @property
    def log_time_ns(self) -> np.ndarray:
        return np.asarray(self.times, dtype=np.int64)


@dataclass
class Log:
    topics: dict[str, Topic]
    metadata: dict[str, dict[str, str]]
    attachments: dict[str, bytes]
    complete: bool
    problem: str = ""

    def topic(self, name: str) -> Topic:
        try:
            return self.topics[name]
        except KeyError:
            raise LogError(f"the log has no '{name}' channel (is it an mca log?)") from None


def _string(buf: bytes | memoryview, off: int) -> tuple[str, int]:
    (n,) = struct.unpack_from("<I", buf, off)
    return bytes(buf[off + 4 : off + 4 + n]).decode(), off + 4 + n


def _string_map(buf: bytes | memoryview, off: int) -> dict[str, str]:
    (n,) = struct.unpack_from("<I", buf, off)
    end, off, out = off + 4 + n, off + 4, {}
    while off < end:
        k, off = _string(buf, off)
        v, off = _string(buf, off)
        out[k] = v
    return out


class _Reader:
    def __init__(self, fixed_sizes: dict[str, int]) -> None:
        self.channels: dict[int, Topic] = {}
        self.topics: dict[str, Topic] = {}
        self.fixed_sizes = fixed_sizes

    def channel(self, body: bytes | memoryview) -> None:
        cid, _schema_id = struct.unpack_from("<HH", body, 0)
        topic, off = _string(body, 4)
        encoding, off = _string(body, off)
        if cid not in self.channels:
            t = self.topics.setdefault(topic, Topic(topic, encoding))
            t.fixed_size = self.fixed_sizes.get(topic, 0)
            self.channels[cid] = t

    def chunk_indexed(self, buf: bytes, indexes: dict[int, np.ndarray]) -> bool:
        """Take a chunk's messages through its message indexes (no walk over the records):
        a fixed-size payload is a plain slice at its offset; the bulk decoders then check
        every payload's header and version. False: walk the records instead."""
        n = len(buf)
        for cid, entries in indexes.items():
            if cid not in self.channels or (len(entries) and int(entries[:, 1].max()) + 31 > n):
                return False
        for cid, entries in indexes.items():
            topic = self.channels[cid]
            offsets = entries[:, 1].tolist()
            if topic.fixed_size:
                size = topic.fixed_size
                topic.parts.extend([buf[o + 31 : o + 31 + size] for o in offsets])
            else:
                unpack = struct.unpack_from
                topic.parts.extend(
                    [buf[o + 31 : o + 9 + unpack("<Q", buf, o + 1)[0]] for o in offsets]
                )
            topic.times.extend(entries[:, 0].tolist())
        return True

    def chunk_records(self, buf: bytes) -> None:
        off, n = 0, len(buf)
        unpack = _MSG.unpack_from
        channels = self.channels
        while off < n:
            op = buf[off]
            if op == _OP_MESSAGE:
                ln, cid, _seq, log_time = unpack(buf, off + 1)
                end = off + 9 + ln
                t = channels[cid]
                t.parts.append(buf[off + 31 : end])
                t.times.append(log_time)
            else:
                (ln,) = struct.unpack_from("<Q", buf, off + 1)
                end = off + 9 + ln
                if op == _OP_CHANNEL:
                    self.channel(memoryview(buf)[off + 9 : end])
            if end > n:
                raise LogError("a chunk record runs past the end of its chunk")
            off = end


def chunk_data(
    compression: str, data: bytes, usize: int, at: int, dctx: zstandard.ZstdDecompressor
) -> bytes:
    """The uncompressed records of the chunk at byte ``at``: ``usize`` bytes (its
    ``uncompressed_size``, at most ``MAX_CHUNK_BYTES``), or LogError. A zstd frame's own
    content size must agree: the decompressor allocates what the frame declares, so a
    damaged frame header (one flipped bit can declare exabytes) is refused before that."""
    if usize > MAX_CHUNK_BYTES:
        raise LogError(f"chunk at byte {at} claims {usize} bytes uncompressed")
    if compression == "zstd":
        declared = zstandard.frame_content_size(data)  # -1: not declared
        if declared not in (-1, usize):
            raise LogError(
                f"chunk at byte {at}: its zstd frame declares {declared} bytes, the chunk {usize}"
            )
        data = dctx.decompress(data, max_output_size=usize)
    elif compression:
        raise LogError(f"chunk at byte {at}: compression '{compression}' is not supported")
    if len(data) != usize:
        raise LogError(f"chunk at byte {at} holds {len(data)} bytes, it claims {usize}")
    return data


def read(path: str | Path, fixed_sizes: dict[str, int] | None = None) -> Log:
    """Read every intact message of an mca MCAP log.

    ``fixed_sizes`` (topic → payload bytes) enables the fast path for those topics: their
    messages are gathered with numpy through the chunk's message index records.
    """
    p = Path(path)
    raw = read_input(p, "log", LogError)
    if raw[:8] != MAGIC:
        raise LogError(f"'{p}' is not an MCAP file (bad magic)")
    view = memoryview(raw)
    r = _Reader(fixed_sizes or {})
    pending: bytes | None = None  # last chunk, until its message indexes are read
    indexes: dict[int, np.ndarray] = {}

    def settle() -> None:
        nonlocal pending
        if pending is not None:
            if not (indexes and r.chunk_indexed(pending, indexes)):
                r.chunk_records(pending)
            pending = None
        indexes.clear()

    metadata: dict[str, dict[str, str]] = {}
    attachments: dict[str, bytes] = {}
    off, n = 8, len(raw)
    complete, problem = False, ""
    dctx = zstandard.ZstdDecompressor()
    while True:
        if off + 9 > n:
            problem = "truncated (no data end record)"
            break
        op = raw[off]
        (ln,) = struct.unpack_from("<Q", raw, off + 1)
        body_start, end = off + 9, off + 9 + ln
        if end > n:
            problem = f"truncated inside a record at byte {off}"
            break
        body = view[body_start:end]
        try:
            if op == _OP_CHUNK:
                _t0, _t1, usize, crc = struct.unpack_from("<QQQI", body, 0)
                comp, o = _string(body, 28)
                (rlen,) = struct.unpack_from("<Q", body, o)
                data = chunk_data(comp, bytes(body[o + 8 : o + 8 + rlen]), usize, off, dctx)
                if crc and zlib.crc32(data) != crc:
                    raise LogError(f"chunk at byte {off} fails its CRC")
                settle()
                # the channel records of a chunk come first: register them before the index
                # path runs (it needs to know each channel's topic)
                _register_channels(r, data)
                pending = data
            elif op == _OP_MESSAGE_INDEX:
                (cid, nbytes) = struct.unpack_from("<HI", body, 0)
                entries = np.frombuffer(body, dtype="<u8", count=nbytes // 8, offset=6)
                indexes[cid] = entries.reshape(-1, 2)
            elif op == _OP_CHANNEL:
                settle()
                r.channel(body)
            elif op == _OP_MESSAGE:
                _ln, cid, _seq, log_time = _MSG.unpack_from(raw, off + 1)
                r.channels[cid].parts.append(bytes(body[22:]))
                r.channels[cid].times.append(log_time)
            elif op == _OP_METADATA:
                name, o = _string(body, 0)
                metadata[name] = _string_map(body, o)
            elif op == _OP_ATTACHMENT:
                _lt, _ct = struct.unpack_from("<QQ", body, 0)
                name, o = _string(body, 16)
                _media, o = _string(body, o)
                (dlen,) = struct.unpack_from("<Q", body, o)
                attachments[name] = bytes(body[o + 8 : o + 8 + dlen])
            elif op in (_OP_DATA_END, _OP_FOOTER):
                complete = True
                break
            else:
                settle()
        except (LogError, zstandard.ZstdError, struct.error, KeyError, ValueError) as exc:
            # ValueError: a damaged string (not UTF-8) or message index (bad length)
            problem = f"corrupt record at byte {off}: {exc}"
            break
        off = end
    try:
        settle()
    except (LogError, struct.error, KeyError, ValueError) as exc:
        problem = problem or f"corrupt last chunk: {exc}"
    return Log(r.topics, metadata, attachments, complete, problem)


def _register_channels(r: _Reader, buf: bytes) -> None:
    """Channel records at the start of a chunk (before its first message)."""
    off, n = 0, len(buf)
    while off + 9 <= n:
        op = buf[off]
        (ln,) = struct.unpack_from("<Q", buf, off + 1)
        if op == _OP_MESSAGE:
            return
        if op == _OP_CHANNEL:
            r.channel(memoryview(buf)[off + 9 : off + 9 + ln])
        off += 9 + ln
