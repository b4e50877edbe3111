"""MCAP recording on its own thread, never inside the 1 kHz loop.

Producers (the service's threads) call ``put*``: they only append to a queue, never block
and never touch the file. The recorder thread writes the messages into small zstd chunks
and closes a chunk and flushes the file every ``flush_interval_s`` (default 50 ms), so a
``kill -9`` of the server loses at most about one flush interval of data; ``mca log
recover`` (``mca_server.log.recover``) turns such a truncated file into a valid one.

Times handed to ``put*`` are ``CLOCK_MONOTONIC`` ns (``time.monotonic_ns()``, the core's
clock); MCAP ``log_time`` / ``publish_time`` are those plus a fixed offset taken at start
(``monotonic_to_unix_offset_ns`` in the ``mca`` metadata record), so Foxglove shows wall
time and every difference is exact.

Channels (topic → schema):

| topic                 | encoding | schema                          | one message per          |
|-----------------------|----------|---------------------------------|--------------------------|
| ``/vehicle/motion``   | cdr      | ``mca_msgs/msg/ReceivedMotion`` | received sample          |
| ``/platform/command`` | cdr      | ``mca_msgs/msg/PlatformCommand``| published command        |
| ``/tick``             | cdr      | ``mca_msgs/msg/TickTiming``     | tick                     |
| ``/platform/actuators``| cdr | ``mca_msgs/msg/ActuatorCommand``| actuator set-point (hexapod) |
| ``/input/rejected``   | json     | ``mca.RejectedSample``          | rejected/malformed input |
| ``/events``           | json     | ``mca.Event``                   | state change, request... |
| ``/status``           | json     | ``mca.Status``                  | status publication       |
"""

from __future__ import annotations

import contextlib
import json
import queue
import tempfile
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from mcap.data_stream import RecordBuilder
from mcap.exceptions import EndOfFile
from mcap.records import ChunkIndex
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from mca_server.errors import LogError
from mca_server.log.channels import CDR_TOPICS, JSON_TOPICS, LIBRARY, PROFILE, log_channels
from mca_server.version import __version__

__all__ = ["CDR_TOPICS", "JSON_TOPICS", "LIBRARY", "PROFILE", "Recorder", "RecorderStats"]


@dataclass
class RecorderStats:
    """What a recorder wrote."""

    path: str
    messages: dict[str, int] = field(default_factory=dict)
    flushes: int = 0
    dropped: int = 0
    longest_flush_s: float = 0.0  # wall time of the longest flush (chunk close + write)
    total_flush_s: float = 0.0  # wall time of all flushes


_STOP = object()


class Recorder:
    """An MCAP log being written by a background thread.

    ``metadata`` maps record names to string dictionaries (MCAP metadata records);
    ``attachments`` are ``(name, media_type, data)``. Both are written first, so they
    survive a crash.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        metadata: Mapping[str, Mapping[str, str]] | None = None,
        attachments: Sequence[tuple[str, str, bytes]] = (),
        flush_interval_s: float = 0.05,
        chunk_size: int = 256 * 1024,
        max_queue: int = 1_000_000,
    ) -> None:
        self.path = Path(path)
        self.flush_interval_s = flush_interval_s
        self.offset_ns = time.time_ns() - time.monotonic_ns()
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._file: IO[bytes] = open(self.path, "wb")  # noqa: SIM115 - closed in close()
        except OSError as exc:
            raise LogError(f"cannot create log '{self.path}': {exc.strerror}") from None
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._writer.start(profile=PROFILE, library=LIBRARY)
        self._channels: dict[str, int] = {}
        for topic, schema_name, schema_encoding, schema, message_encoding in log_channels():
            sid = self._writer.register_schema(schema_name, schema_encoding, schema)
            self._channels[topic] = self._writer.register_channel(topic, message_encoding, sid)
        meta = {"mca": {"version": __version__, "monotonic_to_unix_offset_ns": str(self.offset_ns)}}
        meta.update({k: dict(v) for k, v in (metadata or {}).items()})
        for name, record in meta.items():
            self._writer.add_metadata(name, record)
        now = time.time_ns()
        for name, media_type, data in attachments:
            self._writer.add_attachment(now, now, name, media_type, data)
        self._writer.flush()  # type: ignore[no-untyped-call]
        # The mcap Writer keeps one ChunkIndex object per chunk until finish() (20 chunks/s
        # at a 50 ms flush: ~7 MB per 10 minutes). They are spilled to a temporary file after
        # each flush and read back at finish, so the recorder's memory stays flat.
        self._spill = tempfile.TemporaryFile(prefix="mca-chunk-index-")  # noqa: SIM115
        self._queue: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self._max_queue = max_queue
        self.stats = RecorderStats(str(self.path), {t: 0 for t in self._channels})
        self._error: BaseException | None = None
        self._closed = False
        self._thread = threading.Thread(target=self._run, name="mca-recorder", daemon=True)
        self._thread.start()

    # ---- producers (any thread; never block) ------------------------------------------

    def put(self, topic: str, time_ns: int, data: bytes, publish_ns: int | None = None) -> None:
        """Log one message; ``time_ns``/``publish_ns`` are CLOCK_MONOTONIC ns."""
        if self._queue.qsize() >= self._max_queue:
            self.stats.dropped += 1
            return
        self._queue.put((topic, time_ns, data, time_ns if publish_ns is None else publish_ns))

    def put_many(
        self, topic: str, times_ns: Sequence[int], datas: Sequence[bytes],
        publish_ns: Sequence[int] | None = None,
    ) -> None:  # fmt: skip
        """Log a batch of messages of one topic (one queue operation)."""
        if self._queue.qsize() >= self._max_queue:
            self.stats.dropped += len(datas)
            return
        self._queue.put((topic, times_ns, datas, times_ns if publish_ns is None else publish_ns))

    def put_json(self, topic: str, time_ns: int, obj: Mapping[str, Any]) -> None:
        """Log one JSON message (events, status, rejected samples)."""
        self.put(topic, time_ns, json.dumps(obj, separators=(",", ":")).encode())

    # ---- the writer thread -----------------------------------------------------------

    def _write(self, topic: str, t_ns: int, data: bytes, pub_ns: int) -> None:
        channel = self._channels[topic]
        self._writer.add_message(
            channel,
            t_ns + self.offset_ns,
            data,
            pub_ns + self.offset_ns,
            self.stats.messages[topic],
        )
        self.stats.messages[topic] += 1

    def _write_item(self, item: Any) -> None:
        """Write one queued item: a message (``put``) or a batch of one topic (``put_many``)."""
        topic, t_ns, data, pub_ns = item
        if isinstance(data, bytes):
            self._write(topic, t_ns, data, pub_ns)
        else:
            for t, d, p in zip(t_ns, data, pub_ns, strict=True):
                self._write(topic, t, d, p)

    def _run(self) -> None:
        next_flush = time.monotonic() + self.flush_interval_s
        try:
            while True:
                timeout = max(0.0, next_flush - time.monotonic())
                try:
                    item = self._queue.get(timeout=timeout)
                except queue.Empty:
                    item = None
                if item is _STOP:
                    break
                if item is not None:
                    self._write_item(item)
                if time.monotonic() >= next_flush:
                    flush_start = time.perf_counter()
                    self._writer.flush()  # type: ignore[no-untyped-call]
                    self._spill_chunk_indexes()
                    took_s = time.perf_counter() - flush_start
                    self.stats.longest_flush_s = max(self.stats.longest_flush_s, took_s)
                    self.stats.total_flush_s += took_s
                    self.stats.flushes += 1
                    next_flush = time.monotonic() + self.flush_interval_s
            # drain what is left, then finish the file
            while True:
                try:
                    item = self._queue.get_nowait()
                except queue.Empty:
                    break
                if item is _STOP:
                    continue
                self._write_item(item)
            self._restore_chunk_indexes()
            self._writer.finish()  # type: ignore[no-untyped-call]
        except BaseException as exc:  # reported by close()
            self._error = exc
        finally:
            self._file.close()
            self._spill.close()

    def _chunk_indexes(self) -> list[ChunkIndex]:
        indexes: list[ChunkIndex] = self._writer._Writer__chunk_indices  # type: ignore[attr-defined]
        return indexes

    def _spill_chunk_indexes(self) -> None:
        indexes = self._chunk_indexes()
        if indexes:
            rb = RecordBuilder()
            for index in indexes:
                index.write(rb)
            self._spill.write(rb.end())  # type: ignore[no-untyped-call]
            indexes.clear()

    def _restore_chunk_indexes(self) -> None:
        self._spill_chunk_indexes()
        self._spill.seek(0)
        restored: list[ChunkIndex] = []
        with contextlib.suppress(EndOfFile):  # the spill file has no footer
            for r in StreamReader(self._spill, skip_magic=True).records:
                if isinstance(r, ChunkIndex):
                    restored.append(r)
        self._chunk_indexes().extend(restored)

    @property
    def native_id(self) -> int | None:
        """The OS thread id of the writer thread."""
        return self._thread.native_id

    def close(self) -> RecorderStats:
        """Write what is queued, finish the file (summary, indexes) and close it."""
        if not self._closed:
            self._closed = True
            self._queue.put(_STOP)
            self._thread.join()
        if self._error is not None:
            raise LogError(f"writing '{self.path}' failed: {self._error}") from self._error
        return self.stats

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()
