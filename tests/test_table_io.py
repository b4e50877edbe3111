"""The .mcat table file: exact round trip, and every corruption rejected with the right error."""

from __future__ import annotations

import importlib.util
import json
import struct
import zlib
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from mca_server import Table, TableError, config
from mca_server.table import file_format as table_io
from mca_server.table.axis import ARRAY_FIELDS, AxisTable
from mca_server.table.toy import toy_solution, toy_table

ROOT = Path(__file__).resolve().parent.parent
GOLDEN = ROOT / "tests" / "golden"
CFG = config.load(GOLDEN / "small.toml")


# ----------------------------------------------------------------------------- fixtures


def grid_table(k: int = 6, seed: int = 1, name: str = "surge") -> AxisTable:
    """A 2-parameter table over [0, 1]²: k×k square regions with random affine laws (2 inputs)
    and a balanced tree that splits x first, then y (node numbers in pre-order)."""
    rng = np.random.default_rng(seed)
    facets, offsets = [], [0]
    for i in range(k):
        for j in range(k):
            facets += [[1, 0, (i + 1) / k], [-1, 0, -i / k], [0, 1, (j + 1) / k], [0, -1, -j / k]]
            offsets.append(len(facets))
    planes: list[list[float]] = []
    children: list[list[int]] = []
    leaves: list[int] = []

    def split(i0: int, i1: int, j0: int, j1: int) -> int:
        if i1 - i0 == 1 and j1 - j0 == 1:
            leaves.append(i0 * k + j0)
            return -len(leaves)  # leaf code -v-1 of leaf v = len(leaves) - 1
        node = len(planes)
        planes.append([])
        children.append([0, 0])
        if i1 - i0 > 1:
            mid = (i0 + i1) // 2
            planes[node] = [1.0, 0.0, mid / k]
            children[node] = [split(i0, mid, j0, j1), split(mid, i1, j0, j1)]
        else:
            mid = (j0 + j1) // 2
            planes[node] = [0.0, 1.0, mid / k]
            children[node] = [split(i0, i1, j0, mid), split(i0, i1, mid, j1)]
        return node

    split(0, k, 0, k)
    q = 5
    return AxisTable(
        name=name,
        model="2dof",
        tracked="specific_force",
        tilt="roll",
        tilt_sign=1.0,
        sample_time_s=0.05,
        horizon=4,
        control_horizon=2,
        parameter_names=["pos_m", "ref_m_s2"],
        input_names=["lin_acc_m_s2", "tilt_acc_rad_s2"],
        H=np.eye(3) * 2.0,
        F=rng.normal(size=(3, 2)),
        f=rng.normal(size=3),
        A=rng.normal(size=(q, 3)),
        b=rng.uniform(1, 2, size=q),
        S=rng.normal(size=(q, 2)),
        theta_min=np.zeros(2),
        theta_max=np.ones(2),
        region_facet_offsets=np.array(offsets, dtype=np.int64),  # converted losslessly
        facets=np.array(facets, dtype=np.float64),
        laws=rng.normal(size=(k * k, 2, 3)),
        region_active_offsets=np.arange(k * k + 1, dtype=np.uint32),
        active=rng.integers(0, q, size=k * k).astype(np.uint32),
        tree_hyperplanes=np.array(planes, dtype=np.float64),
        tree_children=np.array(children, dtype=np.int32),
        leaf_offsets=np.arange(len(leaves) + 1, dtype=np.uint32),
        leaf_regions=np.array(leaves, dtype=np.uint32),
        extra={"build_note": "synthetic grid"},
    )


@pytest.fixture(scope="module")
def toy_bytes() -> bytes:
    return table_io.write_bytes([toy_table()], CFG)


def parts(data: bytes) -> tuple[dict[str, Any], int]:
    """(metadata, payload start) of a well-formed file."""
    meta_len = struct.unpack_from("<I", data, 12)[0]
    return json.loads(data[72 : 72 + meta_len]), table_io.align8(72 + meta_len)


def recrc(data: bytes | bytearray) -> bytes:
    body = bytes(data[:-4])
    return body + struct.pack("<I", zlib.crc32(body))


def with_meta(
    data: bytes, edit: Callable[[dict[str, Any]], object] | None = None, raw: bytes | None = None
) -> bytes:
    """Re-encode ``data`` with edited metadata (or raw metadata bytes), fixing lengths and CRC."""
    meta, payload_at = parts(data)
    payload = data[payload_at:-4]
    if raw is None:
        assert edit is not None
        edit(meta)
        raw = json.dumps(meta).encode()
    head = bytearray(data[:72])
    struct.pack_into("<I", head, 12, len(raw))
    pad = b"\0" * (table_io.align8(72 + len(raw)) - 72 - len(raw))
    return recrc(bytes(head) + raw + pad + payload + b"\0\0\0\0")


def with_array_value(data: bytes, name: str, index: int, value: float | int) -> bytes:
    """Overwrite element ``index`` (flat) of array ``name`` of axis 0, fixing the CRC."""
    meta, payload_at = parts(data)
    spec = meta["axes"][0]["arrays"][name]
    dtype = {"f64": "<d", "u32": "<I", "i32": "<i", "u64": "<Q"}[spec["dtype"]]
    out = bytearray(data)
    struct.pack_into(
        dtype, out, payload_at + spec["offset"] + index * struct.calcsize(dtype), value
    )
    return recrc(out)


def reject(data: bytes, pattern: str) -> None:
    with pytest.raises(TableError, match=pattern):
        table_io.read_bytes(data)


# ----------------------------------------------------------------------------- round trip


def test_toy_round_trip_is_exact_and_solves_the_toy(toy_bytes: bytes) -> None:
    header, cfg_dict, (loaded,) = table_io.read_bytes(toy_bytes)
    assert header.config_hash == CFG.hash and cfg_dict == CFG.to_dict()
    assert header.producer == table_io.producer_name() and header.format_major == 1
    original = toy_table()
    for name, _ in ARRAY_FIELDS:
        a, b = getattr(original, name), getattr(loaded, name)
        assert a.tobytes() == b.tobytes() and a.shape == b.shape, name
    thetas = np.random.default_rng(7).uniform(-3.5, 3.5, size=3000)
    for theta in thetas:
        u, v = original.evaluate(np.array([theta])), loaded.evaluate(np.array([theta]))
        want = toy_solution(float(theta))
        assert (u is None) == (v is None) == (want is None), theta
        if u is not None and v is not None:
            assert u.tobytes() == v.tobytes()
            assert float(v[0]) == want
    assert loaded.extra["tree_depth"] == 2 and loaded.extra["max_tests"] == 4
    assert table_io.write_bytes([loaded], CFG) == toy_bytes  # rewriting is byte-identical


def test_multi_axis_round_trip_evaluates_bit_identically() -> None:
    tables = [grid_table(6, seed=1, name="surge"), toy_table(), grid_table(5, seed=2, name="sway")]
    data = table_io.write_bytes(tables, CFG)
    _, _, loaded = table_io.read_bytes(data)
    assert [a.name for a in loaded] == ["surge", "yaw", "sway"]
    rng = np.random.default_rng(11)
    for original, back in zip(tables[::2], loaded[::2], strict=True):
        assert back.n_regions == original.n_regions and back.extra["build_note"]
        for theta in rng.uniform(-0.05, 1.05, size=(2000, 2)):
            u, v = original.evaluate(theta), back.evaluate(theta)
            assert (u is None) == (v is None)
            if u is not None and v is not None:
                assert u.tobytes() == v.tobytes()
                assert back.locate(theta) == original.locate(theta)


def test_arrays_are_aligned_and_little_endian(toy_bytes: bytes) -> None:
    meta, payload_at = parts(toy_bytes)
    assert payload_at % 8 == 0
    arrays = meta["axes"][0]["arrays"]
    assert all(spec["offset"] % 8 == 0 for spec in arrays.values())
    spec = arrays["b"]
    b = struct.unpack_from("<3d", toy_bytes, payload_at + spec["offset"])
    assert b == (1.0, 1.0, 1.5)


def test_table_api_load(tmp_path: Path, toy_bytes: bytes) -> None:
    path = tmp_path / "toy.mcat"
    path.write_bytes(toy_bytes)
    table = Table.load(path, expect_config=CFG)
    assert table.axes == ["yaw"] and table.path == path and table.config == CFG.to_dict()
    assert table.config_hash == CFG.hash and table.producer.startswith("mca ")
    law = table.axis("yaw")
    assert law.n_regions == 3 and law.parameter_names == ["theta"] and law.input_names == ["u"]
    assert set(law.mpqp) == {"H", "F", "f", "A", "b", "S", "theta_min", "theta_max"}
    with pytest.raises(TableError, match=r"no axis 'sway' in the table \(axes: yaw\)"):
        table.axis("sway")
    with pytest.raises(TableError, match="was built from config"):
        Table.load(path, expect_config=config.default())
    with pytest.raises(TableError, match="cannot read table"):
        Table.load(tmp_path / "missing.mcat")


def test_newer_minor_and_unknown_keys_are_accepted(toy_bytes: bytes) -> None:
    out = bytearray(toy_bytes)
    struct.pack_into("<H", out, 10, 7)
    assert table_io.read_bytes(recrc(out))[0].format_minor == 7

    def add(meta: dict[str, Any]) -> None:
        meta["future_key"] = [1, 2]
        meta["axes"][0]["future_axis_key"] = {"x": 1}

    table_io.read_bytes(with_meta(toy_bytes, add))


def load_regen_golden() -> Any:
    spec = importlib.util.spec_from_file_location(
        "regen_golden", ROOT / "tools" / "regen_golden.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_golden_files_match_a_fresh_build(capsys: pytest.CaptureFixture[str]) -> None:
    assert (GOLDEN / "toy.mcat").read_bytes() == table_io.write_bytes([toy_table()], CFG)
    assert load_regen_golden().main(["--check"]) == 0  # rebuilds heave_small.mcat in memory
    out = capsys.readouterr().out
    assert "toy.mcat: identical" in out and "heave_small.mcat: " in out and "SKIP" not in out


# ----------------------------------------------------------------------------- corruption


def expected_flip_error(pos: int) -> str:
    if pos < 8:
        return "bad magic"
    if pos < 10:
        return "unsupported format version"
    if 12 <= pos < 24:
        return "truncated|trailing bytes"
    return "CRC mismatch"


def test_every_flipped_byte_is_rejected(toy_bytes: bytes) -> None:
    for pos in range(len(toy_bytes)):
        out = bytearray(toy_bytes)
        out[pos] ^= 0xFF
        with pytest.raises(TableError, match=expected_flip_error(pos)):
            table_io.read_bytes(bytes(out))


@pytest.mark.parametrize("length", [0, 3, 8, 20, 71, 75, 76, 100, 2000, -5, -4, -1])
def test_truncated(toy_bytes: bytes, length: int) -> None:
    cut = toy_bytes[:length] if length >= 0 else toy_bytes[: len(toy_bytes) + length]
    pattern = "truncated" if len(cut) < 76 else rf"truncated: expected {len(toy_bytes)} bytes"
    reject(cut, pattern + rf".*file is {len(cut)} bytes")


def test_trailing_bytes(toy_bytes: bytes) -> None:
    reject(toy_bytes + b"\0", r"trailing bytes: .* \(1 extra\)")
    reject(toy_bytes + b"12345678", r"trailing bytes: .* \(8 extra\)")


def test_wrong_magic_and_version(toy_bytes: bytes) -> None:
    reject(b"\x89PNG\r\n\x1a\n" + toy_bytes[8:], "bad magic")
    reject(b"hello", "bad magic")
    out = bytearray(toy_bytes)
    struct.pack_into("<HH", out, 8, 2, 0)
    reject(recrc(out), r"unsupported format version 2\.0")
    struct.pack_into("<HH", out, 8, 0, 0)
    reject(recrc(out), r"unsupported format version 0\.0")


def test_crc_field_itself(toy_bytes: bytes) -> None:
    reject(toy_bytes[:-4] + b"\0\0\0\0", r"CRC mismatch: stored 0x00000000")


def test_bad_header_fields(toy_bytes: bytes) -> None:
    out = bytearray(toy_bytes)
    out[56:72] = b"mca \xff".ljust(16, b"\0")
    reject(recrc(out), "bad producer")
    out = bytearray(toy_bytes)
    out[24] ^= 1
    reject(recrc(out), "config_hash .* differs from the header")


def test_bad_metadata(toy_bytes: bytes) -> None:
    reject(with_meta(toy_bytes, raw=b"{not json"), "bad metadata JSON")
    reject(with_meta(toy_bytes, raw=b"\xff\xfe{}"), "bad metadata: not UTF-8")
    reject(with_meta(toy_bytes, raw=b"[1, 2]"), "not an object")
    reject(with_meta(toy_bytes, raw=b'{"x": NaN}'), "bad metadata JSON: non-finite number NaN")
    reject(with_meta(toy_bytes, lambda m: m.pop("config")), "key 'config' missing")
    reject(
        with_meta(toy_bytes, lambda m: m["config"]["mpc"].update(horizon=9)), "config hash mismatch"
    )
    reject(with_meta(toy_bytes, lambda m: m.update(producer="other 1.0")), "producer")
    reject(with_meta(toy_bytes, lambda m: m["axes"][0].pop("horizon")), "key 'horizon' missing")
    reject(with_meta(toy_bytes, lambda m: m["axes"][0].update(n_theta=2)), "n_theta / n_u")
    reject(
        with_meta(toy_bytes, lambda m: m["axes"][0].update(tree_depth=9)),
        "tree_depth / max_tests = 9 / 4, the tree gives 2 / 4",
    )
    reject(with_meta(toy_bytes, lambda m: m["axes"].append(m["axes"][0])), "duplicate axis")
    reject(with_meta(toy_bytes, lambda m: m["axes"][0].update(model="3dof")), "model '3dof'")
    reject(
        with_meta(toy_bytes, lambda m: m["axes"][0].update(name="pitch")),
        "name 'pitch' is not one of surge, sway, heave, yaw",
    )
    reject(with_meta(toy_bytes, lambda m: m.update(axes=[])), "'axes' is empty")


def _arrays(meta: dict[str, Any]) -> dict[str, Any]:
    arrays: dict[str, Any] = meta["axes"][0]["arrays"]
    return arrays


def test_bad_array_descriptions(toy_bytes: bytes) -> None:
    reject(with_meta(toy_bytes, lambda m: _arrays(m).pop("laws")), "missing array 'laws'")
    reject(
        with_meta(toy_bytes, lambda m: _arrays(m)["laws"].update(dtype="f32")),
        "array 'laws' has dtype 'f32', expected 'f64'",
    )
    reject(
        with_meta(toy_bytes, lambda m: _arrays(m)["laws"].update(shape=[3, 1, 3])),
        r"array 'laws' has shape \[3, 1, 3\], expected \[3, 1, 2\]",
    )
    reject(
        with_meta(toy_bytes, lambda m: m["axes"][0].update(n_regions=4)),
        "array 'region_facet_offsets' has shape",
    )
    reject(
        with_meta(toy_bytes, lambda m: _arrays(m)["laws"].update(offset=4)),
        "offset 4 is not a non-negative multiple of 8",
    )
    reject(
        with_meta(toy_bytes, lambda m: _arrays(m)["laws"].update(offset=1 << 20)),
        "array 'laws' offset out of bounds",
    )
    reject(
        with_meta(toy_bytes, lambda m: _arrays(m)["F"].update(offset=0)), "overlap in the payload"
    )


@pytest.mark.parametrize(
    ("array", "index", "value", "pattern"),
    [
        (
            "leaf_regions",
            0,
            3,
            r"'leaf_regions'\[0\] = 3 is out of range: region index must be < 3",
        ),
        ("active", 1, 3, r"'active'\[1\] = 3 is out of range: constraint index"),
        ("tree_children", 1, -4, r"'tree_children'\[0, 1\] = -4 is out of range"),
        ("tree_children", 0, 2, r"'tree_children'\[0, 0\] = 2 is out of range"),
        ("tree_children", 2, 1, "tree node 1 has 2 parents"),
        ("tree_children", 0, 0, "points back to the root"),
        ("region_facet_offsets", 1, 5, "'region_facet_offsets' is not monotone"),
        ("region_facet_offsets", 3, 5, "'region_facet_offsets' ends at 5 but 'facets' has 6"),
        ("region_facet_offsets", 0, 1, "'region_facet_offsets' starts at 1"),
        ("leaf_offsets", 1, 0, "not strictly increasing"),
        ("region_active_offsets", 3, 1, "'region_active_offsets' ends at 1 but 'active' has 2"),
        ("laws", 2, float("nan"), "'laws' holds a non-finite number nan at index"),
        ("facets", 0, float("inf"), "'facets' holds a non-finite number inf"),
        ("H", 0, float("-inf"), "'H' holds a non-finite number"),
        ("theta_min", 0, 5.0, r"theta_min\[0\] = 5.0 > theta_max\[0\] = 3.0"),
    ],
)
def test_bad_array_contents(
    toy_bytes: bytes, array: str, index: int, value: float, pattern: str
) -> None:
    reject(with_array_value(toy_bytes, array, index, value), pattern)


def test_writer_refuses_a_bad_table() -> None:
    bad = replace(toy_table(), leaf_regions=np.array([2, 0, 7], dtype=np.uint32))
    with pytest.raises(TableError, match="out of range"):
        table_io.write_bytes([bad], CFG)
    bad = replace(toy_table(), laws=np.full((3, 1, 2), np.nan))
    with pytest.raises(TableError, match="non-finite"):
        table_io.write_bytes([bad], CFG)
    bad = replace(toy_table(), leaf_regions=np.array([2.0, 0.0, 1.0]))
    with pytest.raises(TableError, match="expected an integer array"):
        table_io.write_bytes([bad], CFG)
    bad = replace(toy_table(), active=np.array([0, -1], dtype=np.int64))
    with pytest.raises(TableError, match="does not fit u32"):
        table_io.write_bytes([bad], CFG)
    with pytest.raises(TableError, match="duplicate axis"):
        table_io.write_bytes([toy_table(), toy_table()], CFG)
    cyclic = replace(  # nodes 1 and 2 point at each other, unreachable from the root
        toy_table(),
        tree_hyperplanes=np.ones((3, 2)),
        tree_children=np.array([[-1, -2], [2, -3], [1, -4]], dtype=np.int32),
        leaf_offsets=np.arange(5, dtype=np.uint32),
        leaf_regions=np.array([2, 0, 1, 0], dtype=np.uint32),
    )
    with pytest.raises(TableError, match="2 tree nodes are not reachable from the root"):
        table_io.write_bytes([cyclic], CFG)
    with pytest.raises(TableError, match="at least one axis"):
        table_io.write_bytes([], CFG)


def test_leaf_facet_skip_is_optional_and_checked(tmp_path: Path) -> None:
    """Format 1.1's ``leaf_facet_skip``: a file without it (1.0) reads with no masks; masks
    naming a facet the region does not have, or of the wrong count, are rejected by both
    readers and by the writer."""
    from mca_server import _core

    toy = toy_table()
    n_facets = np.diff(toy.region_facet_offsets.astype(np.int64))[toy.leaf_regions]
    good = replace(toy, leaf_facet_skip=np.array([1, 0, 0], dtype=np.uint64))
    data = table_io.write_bytes([good], CFG)
    _, _, (axis,) = table_io.read_bytes(data)
    np.testing.assert_array_equal(axis.leaf_facet_skip, [1, 0, 0])
    old = with_meta(data, lambda m: _arrays(m).pop("leaf_facet_skip"))
    _, _, (axis,) = table_io.read_bytes(old)
    assert axis.leaf_facet_skip.shape == (0,)
    bit = 1 << int(n_facets[0])  # one past the facets of the first candidate
    bad = with_array_value(data, "leaf_facet_skip", 0, bit)
    reject(bad, r"leaf_facet_skip\[0\] = 0x[0-9a-f]+ names a facet its region")
    short = with_meta(data, lambda m: _arrays(m)["leaf_facet_skip"].update(shape=[2]))
    reject(short, "array 'leaf_facet_skip' has 2 masks, expected 0 or one per leaf_regions")
    with pytest.raises(TableError, match="names a facet its region"):
        table_io.write_bytes([replace(toy, leaf_facet_skip=np.array([bit, 0, 0]))], CFG)
    for blob, ok in ((old, True), (bad, False), (short, False)):
        path = tmp_path / "t.mcat"
        path.write_bytes(blob)
        if ok:
            _core.Table(path)
        else:
            with pytest.raises(TableError, match="leaf_facet_skip"):
                _core.Table(path)


# ----------------------------------------------------------------------------- Rust agrees


def assert_rust_agrees(path: Path, seed: int) -> None:
    """The Rust reader loads ``path`` and locates / evaluates exactly like the Python one."""
    from mca_server import _core

    rust = _core.Table(path)
    header, _, axes = table_io.read(path)
    assert rust.axes == [a.name for a in axes] and rust.config_hash == header.config_hash
    rng = np.random.default_rng(seed)
    for py in axes:
        assert rust.n_regions(py.name) == py.n_regions
        assert rust.max_tests(py.name) == py.extra["max_tests"]
        lo, hi = py.theta_min, py.theta_max
        for theta in rng.uniform(lo, hi + 0.1 * (hi - lo), size=(500, py.n_theta)):
            region, inside, tests = rust.locate(py.name, theta)
            assert (region, inside) == py.locate(theta) and tests <= py.extra["max_tests"]
            u = rust.evaluate(py.name, theta)
            assert np.allclose(u, py.law_at(region, theta), rtol=1e-14, atol=1e-14)


def test_rust_reader_agrees_with_python(tmp_path: Path) -> None:
    from mca_server import _core

    path = tmp_path / "two.mcat"
    table_io.write(path, [grid_table(7, seed=4, name="surge"), toy_table()], CFG)
    assert_rust_agrees(path, seed=9)
    assert_rust_agrees(GOLDEN / "toy.mcat", seed=10)
    assert_rust_agrees(GOLDEN / "heave_small.mcat", seed=11)
    data = path.read_bytes()
    for pos in range(0, len(data), 97):
        out = bytearray(data)
        out[pos] ^= 0x55
        bad = tmp_path / "bad.mcat"
        bad.write_bytes(bytes(out))
        with pytest.raises(TableError):
            _core.Table(bad)


def test_golden_content_comparison_uses_its_tolerances() -> None:
    spec = importlib.util.spec_from_file_location(
        "regen_golden", ROOT / "tools" / "regen_golden.py"
    )
    assert spec is not None and spec.loader is not None
    regen = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(regen)
    stored = (GOLDEN / "heave_small.mcat").read_bytes()
    header, cfg_dict, (axis,) = table_io.read_bytes(stored)

    def variant(**arrays: Any) -> bytes:
        return table_io.encode([replace(axis, **arrays)], cfg_dict, header.config_hash)

    assert regen.compare(stored, variant(laws=axis.laws * (1 + 1e-12))) == []
    assert regen.compare(stored, variant(H=axis.H * (1 + 1e-13))) == []
    problems = regen.compare(stored, variant(laws=axis.laws + 1e-3))
    assert any("law of region" in p for p in problems)
    assert any("mp-QP array b" in p for p in regen.compare(stored, variant(b=axis.b + 1e-6)))
