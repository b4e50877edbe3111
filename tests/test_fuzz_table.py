"""Fuzzing of both table readers (``Table.from_bytes``/``file_format.read_bytes`` and the
Rust ``_core.Table``) with mutations of a valid table: flipped bytes with the CRC kept or
recomputed, cuts and extensions, metadata edits, forged configs. Every refusal is a
``TableError``; every accepted table carries the config its header's hash names.

Seeded (tests/conftest.py); 100 examples per test in the suite, 20 000 with
``HYPOTHESIS_PROFILE=fuzz`` (``make fuzz``: 100 000 per reader over the five tests)."""

from __future__ import annotations

import json
import tempfile
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st

from mca_server import Table, _core
from mca_server.errors import TableError
from mca_server.table.file_format import config_hash_of
from table_bytes import pack, parts, recrc, valid_table

#: A warning (numpy, hypothesis) is a finding too: the user would see it.
pytestmark = pytest.mark.filterwarnings("error")

_DIR = Path(tempfile.mkdtemp(prefix="mca-fuzz-table-"))
VALID = valid_table(_DIR / "valid.mcat")
HASH, PRODUCER, META, PAYLOAD = parts(VALID)
_FILE = _DIR / "case.mcat"


def check(data: bytes) -> bool:
    """Both readers on ``data``: True if accepted (then the config matches the hash)."""
    try:
        table = Table.from_bytes(data)
    except TableError:
        python_ok = False
    else:
        python_ok = True
        assert config_hash_of(table.config) == table.config_hash
    _FILE.write_bytes(data)
    try:
        rust_hash = _core.Table(str(_FILE)).config_hash
    except TableError:
        rust_ok = False
    else:
        rust_ok = True
        assert rust_hash == table.config_hash  # the config Python checked against it
    assert python_ok == rust_ok, "the readers disagree"
    return python_ok


flips = st.lists(st.tuples(st.integers(0, len(VALID) - 1), st.integers(1, 255)), min_size=1,
                 max_size=8)  # fmt: skip


def flipped(changes: list[tuple[int, int]]) -> bytes:
    b = bytearray(VALID)
    for at, mask in changes:
        b[at] ^= mask
    return bytes(b)


@given(flips)
def test_flips_with_the_crc_left(changes: list[tuple[int, int]]) -> None:
    data = flipped(changes)
    assert not check(data) or data == VALID


@given(flips)
def test_flips_with_the_crc_recomputed(changes: list[tuple[int, int]]) -> None:
    check(recrc(flipped(changes)))


@given(st.integers(0, len(VALID)), st.binary(max_size=64), st.booleans())
def test_cut_or_extended(keep: int, tail: bytes, crc: bool) -> None:
    data = VALID[:keep] + tail
    if crc and len(data) > 4:
        data = recrc(data)
    assert not check(data) or data == VALID


json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-(2**70), 2**70)
    | st.floats(allow_nan=False, allow_infinity=False) | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner,
                                                                max_size=4),
    max_leaves=12,
)  # fmt: skip
KEYS = ["config", "axes", "arrays", "shape", "offset", "dtype", "n_regions", "n_facets", "n_theta",
        "tree_depth", "max_tests", "translation", "heave", "velocity_m_s", "H", "facets",
        "tree_children", "leaf_regions", "name", "producer", "config_hash", "x", "0"]  # fmt: skip
paths = st.lists(st.sampled_from(KEYS), min_size=1, max_size=6)


def edited(root: Any, path: list[str], value: Any) -> Any:
    """A deep copy of ``root`` with the value at ``path`` replaced (array index, or the key of
    an object that lacks ``key``: chosen by the key's length)."""
    root = json.loads(json.dumps(root))
    at = root
    for depth, key in enumerate(path):
        last = depth + 1 == len(path)
        if isinstance(at, dict) and (last or at):
            if last:
                at[key] = value
            else:  # an absent key leads into one of the present ones (the edit always lands)
                at = at[key] if key in at else at[sorted(at)[len(key) % len(at)]]
        elif isinstance(at, list) and at:
            i = len(key) % len(at)
            if last:
                at[i] = value
            else:
                at = at[i]
        else:
            break
    return root


@given(paths, json_values)
def test_metadata_edited(path: list[str], value: Any) -> None:
    check(pack(HASH, PRODUCER, edited(META, path, value), PAYLOAD))


@given(paths, json_values)
def test_forged_config_is_refused_by_both(path: list[str], value: Any) -> None:
    meta = edited(META, ["config", "translation", *path], value)
    if meta["config"] == META["config"]:
        return
    assert not check(pack(HASH, PRODUCER, meta, PAYLOAD)), "a forged config was accepted"
