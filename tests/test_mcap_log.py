"""The Rust log writer (``_core.McapLog``, crate ``mca_log``) writes the Python recorder's
file: the same records read back from both, the project's readers accept it, ``mca log
recover`` salvages it when cut (killed: ``test_recorder``), and a full queue counts what it
could not take."""

from __future__ import annotations

import io
import random
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.records import Chunk, ChunkIndex, Message
from mcap.stream_reader import StreamReader, breakup_chunk

from mca_server.errors import InputError, LogError
from mca_server.log import replay
from mca_server.log.channels import LIBRARY, log_channels, open_mcap_log
from mca_server.log.decode import DecoderFactory
from mca_server.log.recorder import Recorder
from mca_server.log.recover import recover
from mca_server.wire import protocol
from test_recorder import _fill

META = {"config": {"hash": "abc", "json": "{}"}, "run": {"rig": "bench"}}
ATTACHMENTS = [("config.json", "application/json", b"{}"), ("t.mcat", "x/y", b"\x00" * 999)]


def _contents(path: Path) -> dict[str, Any]:
    """Everything a reader sees in a log, with message times back on CLOCK_MONOTONIC."""
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        offset = int(meta["mca"].pop("monotonic_to_unix_offset_ns"))
        messages = [
            (c.topic, m.sequence, m.log_time - offset, m.publish_time - offset, m.data, d)
            for _s, c, m, d in reader.iter_decoded_messages(log_time_order=False)
        ]
        return {
            "header": (header.profile, header.library),
            "schemas": {k: (s.name, s.encoding, s.data) for k, s in summary.schemas.items()},
            "channels": {
                k: (c.topic, c.schema_id, c.message_encoding, c.metadata)
                for k, c in summary.channels.items()
            },
            "metadata": meta,
            "attachments": [(a.name, a.media_type, a.data) for a in reader.iter_attachments()],
            "messages": sorted(messages, key=lambda m: (m[0], m[1])),
            "counts": dict(summary.statistics.channel_message_counts),
            "bounds": (
                summary.statistics.message_start_time - offset,
                summary.statistics.message_end_time - offset,
            ),
            "chunks": len(summary.chunk_indexes),
        }


def test_the_rust_log_reads_back_as_the_python_one(tmp_path: Path) -> None:
    t0 = time.monotonic_ns()
    logs = {}
    for name, make in (("py", Recorder), ("rs", open_mcap_log)):
        logs[name] = tmp_path / f"{name}.mcap"
        rec = make(logs[name], metadata=META, attachments=ATTACHMENTS, flush_interval_s=0.005)
        _fill(rec, 400, t0)
        motions = [protocol.encode_received_motion(0, k, t0, t0, k, [k] * 3, [0] * 3)
                   for k in (1, 2)]  # fmt: skip
        rec.put_many("/vehicle/motion", [t0 + 1, t0 + 2], motions, [t0 + 5, t0 + 6])
        time.sleep(0.03)  # a few flushes, then a last chunk
        rec.put("/tick", t0 + 10**9, protocol.encode_tick_timing(
            2, 15, 400, 401, t0, t0, t0, t0, t0, 1.0, 2.0, [0] * 4, [0] * 4, [0] * 2))  # fmt: skip
        stats = rec.close()
        assert stats.messages["/platform/command"] == 400 and stats.dropped == 0
        assert stats.flushes >= 2 and 0 < stats.longest_flush_s <= stats.total_flush_s
    py, rs = _contents(logs["py"]), _contents(logs["rs"])
    assert rs["header"] == py["header"] == ("ros2", LIBRARY)
    for key in ("schemas", "channels", "metadata", "attachments", "counts", "bounds"):
        assert rs[key] == py[key], key
    assert len(rs["messages"]) == len(py["messages"]) == 3 * 400 + 3 + 2 + 1
    assert rs["messages"] == py["messages"]
    assert rs["metadata"]["mca"] == {"version": py["metadata"]["mca"]["version"]}
    assert rs["chunks"] >= 2 and py["chunks"] >= 2


def test_the_project_readers_accept_a_rust_log(tmp_path: Path) -> None:
    """The audit's bulk reader (chunk message indexes, fixed-size fast path) reads the
    same arrays from both writers' files."""
    t0 = time.monotonic_ns()
    decoded = {}
    for name, make in (("py", Recorder), ("rs", open_mcap_log)):
        path = tmp_path / f"{name}.mcap"
        rec = make(path, metadata=META, attachments=ATTACHMENTS, flush_interval_s=0.005)
        _fill(rec, 300, t0)
        time.sleep(0.02)
        rec.put("/platform/command", t0 + 10**9, protocol.encode_platform_command(
            2, 301, 300, t0, 300, [1.0] * 19))  # fmt: skip
        rec.close()
        decoded[name] = replay.decode(path)
    py, rs = decoded["py"], decoded["rs"]
    assert rs.log.complete and not rs.log.problem
    assert rs.log.metadata["config"] == META["config"] and "mca" in rs.log.metadata
    assert rs.log.attachments == py.log.attachments
    assert len(rs.commands) == 301 and len(rs.ticks) == len(rs.inputs) == 300
    for field in ("commands", "ticks", "inputs"):
        np.testing.assert_array_equal(getattr(rs, field), getattr(py, field), err_msg=field)
    assert rs.events == py.events and rs.rejected == py.rejected
    py_off, rs_off = (int(d.log.metadata["mca"]["monotonic_to_unix_offset_ns"]) for d in (py, rs))
    for topic in ("/platform/command", "/tick", "/vehicle/motion"):
        py_t = py.log.topic(topic).log_time_ns - py_off
        np.testing.assert_array_equal(rs.log.topic(topic).log_time_ns - rs_off, py_t, topic)
    assert rs.log.topic("/platform/command").log_time_ns[0] - rs_off == t0 + 1000
    assert replay.audit(rs)["commands"] == 301


def _messages_in_chunk(full: bytes, index: ChunkIndex) -> int:
    start = index.chunk_start_offset
    raw = io.BytesIO(full[start : start + index.chunk_length])
    chunk = next(iter(StreamReader(raw, skip_magic=True, emit_chunks=True).records))
    assert isinstance(chunk, Chunk)
    return sum(isinstance(r, Message) for r in breakup_chunk(chunk, validate_crc=True))


def _cut_points(full: bytes, first_chunk_end: int, seed: int, n: int) -> list[int]:
    rng = random.Random(seed)
    return sorted(rng.randrange(first_chunk_end, len(full) - 1) for _ in range(n))


def test_recover_salvages_a_rust_log_cut_anywhere_after_a_flush(tmp_path: Path) -> None:
    path = tmp_path / "full.mcap"
    rec = open_mcap_log(path, flush_interval_s=0.002)
    t0 = time.monotonic_ns()
    for k in range(6):  # a few batches, each flushed into chunks of its own
        _fill(rec, 100, t0 + k * 100_000_000)
        time.sleep(0.02)
    rec.close()
    full = path.read_bytes()
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    chunks = [(c.chunk_start_offset + c.chunk_length, c) for c in summary.chunk_indexes]
    assert len(chunks) >= 4
    first_message_chunk = next(end for end, c in chunks if c.message_end_time > 0)
    for cut in _cut_points(full, first_message_chunk, seed=12, n=8):
        cut_path = tmp_path / f"cut{cut}.mcap"
        cut_path.write_bytes(full[:cut])
        report = recover(cut_path, tmp_path / f"rec{cut}.mcap")
        assert not report.complete
        # every chunk that ends before the cut is recovered whole, none after it
        expected = sum(_messages_in_chunk(full, c) for end, c in chunks if end <= cut)
        assert report.total_messages >= 1 and report.metadata == 1
        assert report.total_messages == expected, cut
        with open(tmp_path / f"rec{cut}.mcap", "rb") as f:
            n = sum(1 for _ in make_reader(f, validate_crcs=True).iter_messages())
        assert n == report.total_messages


def test_a_full_queue_counts_what_it_could_not_take(tmp_path: Path) -> None:
    from mca_server._core import McapLog

    path = tmp_path / "full.mcap"
    rec = McapLog(path, log_channels(), None, [], LIBRARY, max_queue=1)
    t0, n = time.monotonic_ns(), 20_000
    for i in range(n):
        rec.put("/tick", t0 + i, b"\x07" * 106)
    stats = rec.close()
    assert stats.dropped > 0 and stats.dropped == rec.dropped
    assert stats.messages["/tick"] + stats.dropped == n
    with open(path, "rb") as f:
        written = sum(1 for _ in make_reader(f).iter_messages())
    assert written == stats.messages["/tick"]
    rec.put("/tick", t0, b"")  # after close: counted, not written
    assert rec.dropped == stats.dropped + 1
    assert rec.close() == stats


def test_bad_arguments_are_named_errors(tmp_path: Path) -> None:
    from mca_server._core import McapLog

    (tmp_path / "file").write_bytes(b"")
    with pytest.raises(LogError, match=r"cannot create log .*x\.mcap"):
        open_mcap_log(tmp_path / "file" / "x.mcap")
    channels = log_channels()
    with pytest.raises(LogError, match="topic '/tick' given twice"):
        McapLog(tmp_path / "d.mcap", [*channels, channels[2]], None, [], LIBRARY)
    with pytest.raises(InputError, match="flush_interval_s"):
        McapLog(tmp_path / "f.mcap", channels, None, [], LIBRARY, 0.0)
    rec = open_mcap_log(tmp_path / "ok.mcap")
    with pytest.raises(LogError, match="has no channel '/nope'"):
        rec.put("/nope", 1, b"")
    with pytest.raises(InputError, match="2 times, 1 payloads"):
        rec.put_many("/tick", [1, 2], [b""])
    rec.close()
