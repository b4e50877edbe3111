"""MCAP recorder: every channel decodes with the mcap library; kill -9 loses <~100 ms;
``mca log recover`` salvages the truncated file; a corrupted chunk is skipped, not read."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader

from mca_server.cli import main as cli_main
from mca_server.errors import LogError
from mca_server.log.decode import DecoderFactory
from mca_server.log.recorder import CDR_TOPICS, JSON_TOPICS, Recorder
from mca_server.log.recover import recover
from mca_server.wire import protocol


def _fill(rec: Recorder, n: int, t0: int) -> None:
    for i in range(n):
        t = t0 + i * 1_000_000
        rec.put("/vehicle/motion", t, protocol.encode_received_motion(
            0, i + 1, t, t, i, [0.1, 0.2, 9.81], [0.0, 0.0, 0.01]))  # fmt: skip
        rec.put("/platform/command", t + 1000, protocol.encode_platform_command(
            2, i + 1, i, t, i + 1, [float(i)] * 19))  # fmt: skip
        rec.put("/tick", t, protocol.encode_tick_timing(
            2, 15, i, i + 1, t, t, t + 5, t, t + 6, 1.0, 2.0, [0, 1, 2, 3], [0] * 4,
            [0] * 2))  # fmt: skip
    rec.put_json("/events", t0, {"kind": "state", "tick": 0, "from": "idle", "to": "engaging"})
    rec.put_json("/input/rejected", t0, {"seq": 5, "reason": "non_finite", "receive_ns": t0})
    rec.put_json("/status", t0, {"state": "running", "tick": 3})


def test_every_channel_decodes(tmp_path: Path) -> None:
    path = tmp_path / "a.mcap"
    rec = Recorder(path, metadata={"config": {"hash": "abc", "json": "{}"}},
                   attachments=[("config.json", "application/json", b"{}")],
                   flush_interval_s=0.005)  # fmt: skip
    _fill(rec, 200, time.monotonic_ns())
    # a few flushes: chunk indexes are spilled and restored at finish (waited for, not
    # assumed: a loaded machine may give the writer thread less than 3 flushes in 50 ms)
    deadline = time.monotonic() + 10.0
    while rec.stats.flushes < 3 and time.monotonic() < deadline:
        time.sleep(0.005)
    stats = rec.close()
    assert stats.messages["/platform/command"] == 200 and stats.flushes >= 3
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True, decoder_factories=[DecoderFactory()])
        seen: dict[str, int] = {}
        for _schema, channel, message, decoded in reader.iter_decoded_messages():
            seen[channel.topic] = seen.get(channel.topic, 0) + 1
            if channel.topic == "/platform/command":
                assert decoded["fz"] == float(message.sequence)
                assert decoded["seq"] == message.sequence + 1
            if channel.topic == "/tick":
                assert decoded["region"] == [0, 1, 2, 3]
        filled = {**CDR_TOPICS, **JSON_TOPICS}.keys() - {"/platform/actuators"}  # hexapods only
        assert seen == {t: (200 if t in CDR_TOPICS else 1) for t in filled}
        summary = reader.get_summary()
        assert summary is not None and len(summary.chunk_indexes) >= 1
        assert sum(summary.statistics.channel_message_counts.values()) == 603
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        assert meta["config"]["hash"] == "abc" and "monotonic_to_unix_offset_ns" in meta["mca"]
        assert [a.name for a in reader.iter_attachments()] == ["config.json"]


_WRITER = """
import sys, time
from mca_server.wire import protocol
from mca_server.log.{module} import {factory}
rec = {factory}(sys.argv[1], flush_interval_s=0.05)
i = 0
while True:
    t = time.monotonic_ns()
    rec.put("/platform/command", t, protocol.encode_platform_command(2, i + 1, i, t, 0, [0.0] * 19))
    if i == 100:
        print("ready", flush=True)
    i += 1
    time.sleep(0.001)
"""


# The gate bounds the loss grossly (a loaded machine may delay the flush thread); the
# ``timing`` run holds it to the ~100 ms of DESIGN.md §3.
LOSS_BOUNDS_MS = [
    pytest.param(1000.0, id="gross"),
    pytest.param(120.0, id="tight", marks=pytest.mark.timing),
]


#: the Python recorder and the Rust writer (``_core.McapLog``): module and factory
WRITERS = [
    pytest.param({"module": "recorder", "factory": "Recorder"}, id="python"),
    pytest.param({"module": "channels", "factory": "open_mcap_log"}, id="rust"),
]


@pytest.mark.parametrize("writer", WRITERS)
@pytest.mark.parametrize("bound_ms", LOSS_BOUNDS_MS)
def test_kill_9_loses_at_most_about_100_ms_and_recovers(
    tmp_path: Path, bound_ms: float, writer: dict[str, str]
) -> None:
    path = tmp_path / "killed.mcap"
    script = _WRITER.format(**writer)
    proc = subprocess.Popen([sys.executable, "-c", script, str(path)], stdout=subprocess.PIPE)
    assert proc.stdout is not None and proc.stdout.readline().strip() == b"ready"
    time.sleep(0.7)
    killed_at = time.time_ns()
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    with pytest.raises(Exception), open(path, "rb") as f:  # noqa: B017 - no footer
        list(make_reader(f).iter_messages())
    out = tmp_path / "recovered.mcap"
    report = recover(path, out)
    # some commands recovered (a loaded machine slows the writer; the loss bound decides)
    assert not report.complete and report.messages["/platform/command"] > 50
    with open(out, "rb") as f:
        reader = make_reader(f, validate_crcs=True, decoder_factories=[DecoderFactory()])
        times = [m.log_time for _, _, m, _ in reader.iter_decoded_messages()]
    assert len(times) == report.messages["/platform/command"]
    lost_ms = (killed_at - max(times)) / 1e6
    assert 0 <= lost_ms < bound_ms, lost_ms


def test_recover_cli_and_corrupt_chunk(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "c.mcap"
    rec = Recorder(path, chunk_size=4096)  # several chunks
    _fill(rec, 300, time.monotonic_ns())
    rec.close()
    with open(path, "rb") as f:  # many chunks, every one indexed in the summary
        summary = make_reader(f).get_summary()
        assert summary is not None and len(summary.chunk_indexes) > 10
    assert cli_main(["log", "recover", str(path), "-o", str(tmp_path / "ok.mcap")]) == 0
    assert "complete" in capsys.readouterr().out
    data = bytearray(path.read_bytes())
    # flip a byte in the middle of a middle chunk (inside its records, past its header; the
    # middle of the file may fall between chunks, in a message index that no CRC covers)
    middle = summary.chunk_indexes[len(summary.chunk_indexes) // 2]
    data[middle.chunk_start_offset + middle.chunk_length // 2] ^= 0xFF
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    report = recover(bad, tmp_path / "bad_out.mcap")
    # the damaged chunk is skipped, reading goes on at the next intact one
    assert report.skipped == 1 and not report.stopped_at
    assert 250 < report.messages["/platform/command"] < 300
    with open(tmp_path / "bad_out.mcap", "rb") as f:
        n = sum(1 for _ in make_reader(f, validate_crcs=True).iter_messages())
    assert n == report.total_messages
    (tmp_path / "empty.mcap").write_bytes(b"")
    with pytest.raises(LogError, match="nothing readable"):
        recover(tmp_path / "empty.mcap", tmp_path / "e_out.mcap")
