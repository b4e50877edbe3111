"""Fuzzing of the drive CSV reader (``online.cue.read_vehicle_csv``): arbitrary bytes, CSV-ish
text and mutated valid drives give a finite (n, 7) array with t strictly increasing, or an
``McaError`` naming the file; nothing else. Seeded; 100 examples per test in the suite,
20 000 with ``HYPOTHESIS_PROFILE=fuzz`` (``make fuzz``: 100 000 files over the five tests)."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from mca_server.errors import McaError
from mca_server.online.cue import VEHICLE_COLUMNS, read_vehicle_csv

#: A warning (numpy, hypothesis) is a finding too: the user would see it.
pytestmark = pytest.mark.filterwarnings("error")

_FILE = Path(tempfile.mkdtemp(prefix="mca-fuzz-csv-")) / "drive.csv"
VALID = ("t,ax,ay,az,p,q,r\n" + "".join(
    f"{i * 0.01:.2f},{0.1 * i},{-0.2},{9.81},0,0.01,{-0.02 * i}\n" for i in range(8)
)).encode()  # fmt: skip


def read(data: bytes) -> None:
    """One file through the reader: its array checked, or an McaError naming the file."""
    _FILE.write_bytes(data)
    try:
        rows = read_vehicle_csv(_FILE)
    except McaError as exc:
        assert str(_FILE) in str(exc), exc
        return
    assert rows.dtype == np.float64 and rows.ndim == 2 and rows.shape[1] == 7
    assert rows.shape[0] >= 1 and np.isfinite(rows).all()
    assert (np.diff(rows[:, 0]) > 0).all()


@given(st.binary(max_size=300))
def test_arbitrary_bytes(data: bytes) -> None:
    read(data)


@given(st.text(alphabet=st.sampled_from(list("t,axyzpqr0123456789.-+eE \n\r\tnaif#\"")),
               max_size=200))  # fmt: skip
def test_csv_ish_text(text: str) -> None:
    read(b"t,ax,ay,az,p,q,r\n" + text.encode())
    read(text.encode())


@given(st.lists(st.tuples(st.integers(0, len(VALID) - 1), st.integers(0, 3), st.binary(max_size=3)),
                min_size=1, max_size=5))  # fmt: skip
def test_mutated_valid_drive(edits: list[tuple[int, int, bytes]]) -> None:
    data = VALID
    for at, cut, insert in edits:
        data = data[:at] + insert + data[at + cut :]
    read(data)


cells = st.one_of(
    st.floats().map(repr), st.integers(-(2**70), 2**70).map(str),
    st.sampled_from(["", " ", "nan", "inf", "-inf", "1e400", "0x10", "1_000", "١", "NaN", "1,5"]),
)  # fmt: skip


@given(st.lists(st.lists(cells, min_size=0, max_size=9), min_size=1, max_size=6))
def test_valid_header_any_cells(rows: list[list[str]]) -> None:
    read(("t,ax,ay,az,p,q,r\n" + "".join(",".join(r) + "\n" for r in rows)).encode())


@given(st.permutations([*VEHICLE_COLUMNS, "note", "t", "speed"]).flatmap(
    lambda cols: st.tuples(st.just(cols), st.integers(1, len(cols)))))  # fmt: skip
def test_header_orders_extra_and_duplicate_columns(spec: tuple[list[str], int]) -> None:
    cols, n = spec
    header = cols[:n]
    body = "".join(",".join(f"{i * 0.1 + j * 1e-3}" for j in range(len(header))) + "\n"
                   for i in range(3))  # fmt: skip
    read((",".join(header) + "\n" + body).encode())
