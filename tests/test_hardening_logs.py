"""Issue 13, logs: a damaged log is one line from ``mca replay``; ``mca log recover`` checks
its output first, leaves nothing behind when it fails, and resynchronises after a damaged
chunk instead of dropping the rest of the file."""

from __future__ import annotations

import json
import struct
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader

from mca_server import cli
from mca_server.errors import LogError
from mca_server.log import reader as log_read
from mca_server.log.recorder import Recorder
from mca_server.log.recover import recover
from test_hardening import one_error_line, run_cli
from test_recorder import _fill

TICKS = 300


def write_log(path: Path, config_json: str = "{}", rate: str = "1000.0") -> Path:
    meta = {"config": {"json": config_json, "tick_rate_hz": rate}}
    rec = Recorder(path, chunk_size=4096, metadata=meta)  # many chunks
    _fill(rec, TICKS, time.monotonic_ns())
    rec.close()
    return path


def chunks_of(path: Path) -> list[tuple[int, int]]:
    """(offset, length) of every chunk record, from the summary."""
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    return [(c.chunk_start_offset, c.chunk_length) for c in summary.chunk_indexes]


def ticks_in(path: Path) -> int:
    with open(path, "rb") as f:
        return sum(1 for _ in make_reader(f, validate_crcs=True).iter_messages(topics=["/tick"]))


# ----------------------------------------------------------------- 7. mca replay


@pytest.mark.parametrize("damage", ["json", "rate", "limits"])
def test_7_damaged_metadata_is_one_line_naming_the_field(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], damage: str
) -> None:
    cfg, rate = {"json": ('{"translation": {"su', "1000.0"), "rate": ("{}", "1e400"),
                 "limits": ('{"a": 1}', "1000.0")}[damage]  # fmt: skip
    log = write_log(tmp_path / "m.mcap", cfg, rate)
    code, err = run_cli(capsys, "replay", str(log), "--no-determinism")
    line = one_error_line(err, "replay")
    assert code == 2 and "metadata 'config'" in line


def test_7_damaged_chunk_compression_is_not_a_traceback(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log = write_log(tmp_path / "c.mcap")
    data = bytearray(log.read_bytes())
    for offset, _ in chunks_of(log)[1:]:
        # the compression string "zstd" sits 9 + 28 + 4 bytes into the chunk record
        at = offset + 9 + 28 + 4
        assert bytes(data[at : at + 4]) == b"zstd"
        data[at] = 0xFF  # not UTF-8 any more
    log.write_bytes(bytes(data))
    parsed = log_read.read(log)
    assert not parsed.complete and "corrupt record" in parsed.problem
    code, err = run_cli(capsys, "replay", str(log), "--no-determinism", "--json")
    assert code in (0, 2) and "Traceback" not in err
    if code == 2:
        one_error_line(err, "replay")


# ----------------------------------------------------------------- 8. recover's output


def test_8_recover_checks_its_output_and_leaves_nothing_when_it_fails(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log = write_log(tmp_path / "a.mcap")
    code, err = run_cli(capsys, "log", "recover", str(log), "-o", str(tmp_path / "no" / "o.mcap"))
    assert code == 2 and "does not exist" in one_error_line(err, "log")
    code, err = run_cli(capsys, "log", "recover", str(log), "-o", str(tmp_path))
    assert code == 2 and "is a directory" in one_error_line(err, "log")
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(log_read.MAGIC + b"\x00" * 5000)  # magic, then nothing readable
    out = tmp_path / "out.mcap"
    code, err = run_cli(capsys, "log", "recover", str(junk), "-o", str(out))
    assert code == 2 and "nothing readable" in one_error_line(err, "log")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.mcap", "junk.mcap"]


# ----------------------------------------------------------------- 9. resynchronise


@pytest.mark.parametrize("where", ["records", "length"])
def test_9_a_flipped_byte_costs_one_chunk_not_the_rest(tmp_path: Path, where: str) -> None:
    log = write_log(tmp_path / "f.mcap")
    chunks = chunks_of(log)
    assert len(chunks) > 10
    data = bytearray(log.read_bytes())
    offset, length = next(c for c in chunks if c[0] >= len(data) * 0.16)  # the 16 %
    if where == "records":
        data[offset + length // 2] ^= 0xFF  # inside the compressed records: the CRC fails
    else:
        (true_length,) = struct.unpack_from("<Q", data, offset + 1)
        struct.pack_into("<Q", data, offset + 1, true_length + 12345)  # the framing breaks
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    report = recover(bad, tmp_path / "out.mcap")
    kept = ticks_in(tmp_path / "out.mcap")
    per_chunk = TICKS * 3 // len(chunks) + 3  # three topics share the chunks
    assert report.skipped == 1 and kept == report.messages["/tick"]
    assert TICKS - 2 * per_chunk <= kept < TICKS, (kept, per_chunk)
    assert json.loads(dict(next(iter(_metadata(tmp_path / "out.mcap"))))["json"]) == {}


def test_9_a_damaged_first_chunk_costs_only_itself(tmp_path: Path) -> None:
    # the first chunk holds every channel record; recover takes them from the summary
    log = write_log(tmp_path / "f.mcap")
    chunks = chunks_of(log)
    data = bytearray(log.read_bytes())
    offset, length = chunks[0]
    data[offset + length // 2] ^= 0xFF
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    report = recover(bad, tmp_path / "out.mcap")
    per_chunk = TICKS * 3 // len(chunks) + 3
    assert report.skipped == 1 and report.complete
    assert TICKS - per_chunk <= ticks_in(tmp_path / "out.mcap") == report.messages["/tick"]
    assert report.total_messages >= 3 * TICKS - 2 * per_chunk, report.messages


def test_9_a_zstd_frame_declaring_exabytes_is_a_damaged_chunk_not_a_memory_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # make fuzz found it: one flipped bit in a zstd frame header made the frame declare
    # 2.6e18 bytes, and the decompressor tried to allocate that (MemoryError)
    log = write_log(tmp_path / "z.mcap")
    chunks = chunks_of(log)
    data = bytearray(log.read_bytes())
    offset, length = chunks[len(chunks) // 2]
    frame = data.index(b"\x28\xb5\x2f\xfd", offset, offset + length)  # the zstd magic
    assert data[frame + 4] >> 6 == 1  # frame header: a 2-byte content size
    data[frame + 4] ^= 0x80  # now an 8-byte one, read from the compressed bytes after it
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    problem = log_read.read(bad).problem
    assert f"corrupt record at byte {offset}" in problem and "zstd frame declares" in problem
    report = recover(bad, tmp_path / "out.mcap")
    assert report.skipped == 1 and 0 < ticks_in(tmp_path / "out.mcap") < TICKS
    code, err = run_cli(capsys, "replay", str(bad), "--no-determinism", "--json")
    assert code == 0 and "Traceback" not in err  # audited as far as it is intact


def _metadata(path: Path) -> list[dict[str, str]]:
    with open(path, "rb") as f:
        return [m.metadata for m in make_reader(f).iter_metadata() if m.name == "config"]


def test_9_a_truncated_log_is_still_salvaged_to_its_last_intact_chunk(tmp_path: Path) -> None:
    log = write_log(tmp_path / "t.mcap")
    data = log.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    report = recover(cut, tmp_path / "out.mcap")
    assert not report.complete and report.stopped_at and report.skipped == 0
    assert 0 < ticks_in(tmp_path / "out.mcap") == report.messages["/tick"] < TICKS
    with pytest.raises(LogError, match="different file"):
        recover(cut, cut)
    assert cli.main(["log", "recover", str(cut), "-o", str(tmp_path / "o2.mcap")]) == 0
