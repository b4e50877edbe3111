"""Fuzzing of the log reader, the audit and ``log recover`` with mutated mca MCAP logs:
flipped bytes, cuts, damaged record lengths, records dropped, repeated or swapped, junk
inserted. The reader and the audit raise only ``McaError`` (``LogError``, ``ProtocolError``);
recover raises only ``LogError`` and every file it writes reads back whole (CRCs, summary).
Seeded; 100 examples per test in the suite, 20 000 with ``HYPOTHESIS_PROFILE=fuzz``
(``make fuzz``: 100 000 logs over the five tests)."""

from __future__ import annotations

import contextlib
import json
import struct
import tempfile
import time
from pathlib import Path

import pytest
from hypothesis import example, given
from hypothesis import strategies as st
from mcap.reader import make_reader

from mca_server import config
from mca_server.errors import LogError, McaError
from mca_server.log import reader as log_read
from mca_server.log import replay
from mca_server.log.recorder import Recorder
from mca_server.log.recover import recover
from test_recorder import _fill

#: A warning (numpy, mcap) is a finding too: the user would see it.
pytestmark = pytest.mark.filterwarnings("error")

_DIR = Path(tempfile.mkdtemp(prefix="mca-fuzz-log-"))
_IN, _OUT = _DIR / "in.mcap", _DIR / "out.mcap"


def _valid() -> bytes:
    full = config.default().to_dict()
    limits = {k: full[k] for k in ("translation", "rotation")}
    meta = {"config": {"json": json.dumps(limits), "tick_rate_hz": "1000"}}  # what audit reads
    rec = Recorder(_DIR / "valid.mcap", chunk_size=512, metadata=meta)  # a few chunks
    _fill(rec, 8, time.monotonic_ns())
    rec.close()
    return (_DIR / "valid.mcap").read_bytes()


VALID = _valid()


def _records(data: bytes) -> list[tuple[int, int]]:
    """(offset, end) of every top-level record after the magic."""
    out, off = [], 8
    while off + 9 <= len(data):
        (length,) = struct.unpack_from("<Q", data, off + 1)
        out.append((off, off + 9 + length))
        off += 9 + length
    return out


RECORDS = _records(VALID)


def check(data: bytes) -> None:
    _IN.write_bytes(data)
    with contextlib.suppress(McaError):
        replay.audit(replay.decode(_IN))
    with contextlib.suppress(LogError):
        log_read.read(_IN)
    try:
        report = recover(_IN, _OUT)
    except LogError:
        assert not _OUT.exists()
        return
    with open(_OUT, "rb") as f:  # the output is whole: every CRC, summary and message
        reader = make_reader(f, validate_crcs=True)
        n = sum(1 for _ in reader.iter_messages())
        assert reader.get_summary() is not None
    assert n == report.total_messages
    again = log_read.read(_OUT)
    assert again.complete and not again.problem
    _OUT.unlink()


@given(st.lists(st.tuples(st.integers(8, len(VALID) - 1), st.integers(1, 255)), min_size=1,
                max_size=6))  # fmt: skip
@example([(883, 128)])  # the first chunk's zstd frame then declares 2.6e18 bytes (MemoryError)
def test_flipped_bytes(flips: list[tuple[int, int]]) -> None:
    data = bytearray(VALID)
    for at, mask in flips:
        data[at] ^= mask
    check(bytes(data))


@given(st.integers(0, len(VALID)), st.binary(max_size=40))
def test_cut_with_junk_after(keep: int, junk: bytes) -> None:
    check(VALID[:keep] + junk)


@given(st.sampled_from(RECORDS), st.integers(0, 2**64 - 1) | st.integers(0, 4096))
def test_record_length_damaged(record: tuple[int, int], length: int) -> None:
    data = bytearray(VALID)
    struct.pack_into("<Q", data, record[0] + 1, length)
    check(bytes(data))


@given(st.lists(st.integers(0, len(RECORDS) - 1), max_size=len(RECORDS) + 4))
def test_records_dropped_repeated_or_swapped(order: list[int]) -> None:
    check(VALID[:8] + b"".join(VALID[RECORDS[i][0] : RECORDS[i][1]] for i in order))


@given(st.lists(st.tuples(st.integers(0, len(VALID)), st.binary(min_size=1, max_size=12)),
                min_size=1, max_size=4))  # fmt: skip
def test_junk_inserted(inserts: list[tuple[int, bytes]]) -> None:
    data = VALID
    for at, junk in sorted(inserts, reverse=True):
        data = data[:at] + junk + data[at:]
    check(data)
