"""Write and read region table files (``.mcat``) exactly as docs/table-format.md says.

``write_bytes`` / ``write`` encode axis tables with the resolved config; ``read_bytes`` /
``read`` check every field and raise ``TableError`` naming what is wrong. Arrays are
little-endian, 8-byte aligned and bit-exact; arrays read back are read-only views of the
file's bytes.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import struct
import zlib
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from mca_server.config import Config
from mca_server.errors import TableError
from mca_server.files import read_input
from mca_server.table.axis import ARRAY_FIELDS, OPTIONAL_ARRAYS, WALK_ARRAYS, AxisTable
from mca_server.table.check import (
    DTYPES,
    check_axis,
    counts_of,
    expected_shapes,
    shape_str,
    tree_stats,
)
from mca_server.version import __version__

MAGIC = b"\x89MCAT\r\n\x1a"
FORMAT_MAJOR = 1
FORMAT_MINOR = 2  # 1.2: the neighbour lists of the walk
BASE_MINOR = 1  # a file without neighbour lists is written as 1.1 (the cell masks)
# magic, format_major, format_minor, meta_len, payload_len, config_hash, producer
HEADER = struct.Struct("<8sHHIQ32s16s")
HEADER_LEN = HEADER.size  # 72
CRC_LEN = 4

#: Scalar fields of an axis in the metadata (name -> accepted JSON types).
_AXIS_FIELDS: dict[str, tuple[type, ...]] = {
    "name": (str,),
    "model": (str,),
    "tracked": (str,),
    "tilt": (str, type(None)),
    "tilt_sign": (int, float),
    "sample_time_s": (int, float),
    "horizon": (int,),
    "control_horizon": (int,),
    "parameter_names": (list,),
    "input_names": (list,),
}
_COUNTS = (
    "n_theta",
    "n_u",
    "n_z",
    "n_constraints",
    "n_regions",
    "n_facets",
    "n_nodes",
    "n_leaves",
    "tree_depth",
    "max_tests",
)


@dataclass(frozen=True)
class TableHeader:
    """What the fixed header and the metadata say about the file as a whole."""

    format_major: int
    format_minor: int
    producer: str
    config_hash: str  # 64 hex chars


def producer_name() -> str:
    """The producer string of files written by this version, e.g. ``mca 0.1.0``."""
    return f"mca {__version__}"


def align8(n: int) -> int:
    return (n + 7) & ~7


def config_hash_of(config: dict[str, Any]) -> str:
    """SHA-256 hex of a resolved config dict, the same as ``Config.hash``."""
    blob = json.dumps(config, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()


# ----------------------------------------------------------------------------- writing


def write_bytes(tables: list[AxisTable], cfg: Config) -> bytes:
    """Encode ``tables`` (one per axis) with the resolved ``cfg`` into a table file."""
    return encode(tables, cfg.to_dict(), cfg.hash)


def write(path: str | Path, tables: list[AxisTable], cfg: Config) -> None:
    """Write a table file (not atomic; see ``build.build_to_file`` for that)."""
    Path(path).write_bytes(write_bytes(tables, cfg))


def encode(
    tables: list[AxisTable], config: dict[str, Any], config_hash: str, producer: str | None = None
) -> bytes:
    """Encode axis tables with a config dict and its hash (hex)."""
    producer = producer_name() if producer is None else producer
    if not tables:
        raise TableError("a table file needs at least one axis")
    names = [t.name for t in tables]
    if len(set(names)) != len(names):
        raise TableError(f"duplicate axis names {names}")
    try:
        raw_hash, producer_raw = bytes.fromhex(config_hash), producer.encode("ascii")
    except ValueError:
        raw_hash, producer_raw = b"", b""
    if len(raw_hash) != 32 or not 0 < len(producer_raw) <= 16:
        raise TableError(f"bad config hash {config_hash!r} or producer {producer!r}")
    payload = bytearray()
    axes_meta = []
    for table in tables:
        axis = normalised(table)
        check_axis(axis)
        arrays = {}
        for name, dtype in ARRAY_FIELDS:
            arr = getattr(axis, name)
            if name in WALK_ARRAYS and arr.size == 0:
                continue
            payload.extend(b"\0" * (align8(len(payload)) - len(payload)))
            arrays[name] = {"offset": len(payload), "dtype": dtype, "shape": list(arr.shape)}
            payload.extend(arr.tobytes(order="C"))
        axes_meta.append(_axis_meta(axis, arrays))
    payload.extend(b"\0" * (align8(len(payload)) - len(payload)))
    meta = {"producer": producer, "config_hash": config_hash, "config": config, "axes": axes_meta}
    try:
        text = json.dumps(meta, separators=(",", ":"), allow_nan=False, default=_json_default)
    except (TypeError, ValueError) as exc:
        raise TableError(f"cannot write the table metadata: {exc}") from None
    meta_raw = text.encode("utf-8")
    walks = any(t.neighbour_offsets.size for t in tables)
    head = HEADER.pack(
        MAGIC,
        FORMAT_MAJOR,
        FORMAT_MINOR if walks else BASE_MINOR,
        len(meta_raw),
        len(payload),
        raw_hash,
        producer_raw.ljust(16, b"\0"),
    )
    pad = b"\0" * (align8(HEADER_LEN + len(meta_raw)) - HEADER_LEN - len(meta_raw))
    body = head + meta_raw + pad + bytes(payload)
    return body + struct.pack("<I", zlib.crc32(body))


def normalised(axis: AxisTable) -> AxisTable:
    """``axis`` with every array in its file dtype (lossless conversions only) and C order."""
    out: dict[str, Any] = {}
    for name, dtype in ARRAY_FIELDS:
        arr = np.asarray(getattr(axis, name))
        want = DTYPES[dtype]
        if dtype == "f64" and arr.dtype.kind not in "fiu":
            raise TableError(
                f"axis '{axis.name}': array '{name}' has dtype {arr.dtype}, expected a float array"
            )
        if dtype != "f64":
            if arr.size == 0 and arr.dtype.kind == "f":
                arr = arr.astype(want)
            if arr.dtype.kind not in "iu":
                raise TableError(
                    f"axis '{axis.name}': array '{name}' has dtype {arr.dtype}, "
                    f"expected an integer array ({dtype})"
                )
            info = np.iinfo(want)
            if arr.size and (int(arr.min()) < info.min or int(arr.max()) > info.max):
                raise TableError(f"axis '{axis.name}': array '{name}' does not fit {dtype}")
        out[name] = np.ascontiguousarray(arr, dtype=want)
    return replace(
        axis,
        tilt_sign=float(axis.tilt_sign),
        sample_time_s=float(axis.sample_time_s),
        horizon=int(axis.horizon),
        control_horizon=int(axis.control_horizon),
        parameter_names=list(axis.parameter_names),
        input_names=list(axis.input_names),
        **out,
    )


def _axis_meta(axis: AxisTable, arrays: dict[str, Any]) -> dict[str, Any]:
    depth, max_tests = tree_stats(axis)
    claimed = (axis.extra.get("tree_depth", depth), axis.extra.get("max_tests", max_tests))
    if claimed != (depth, max_tests):
        raise TableError(
            f"axis '{axis.name}': the builder reports tree_depth / max_tests = {claimed[0]} / "
            f"{claimed[1]}, the arrays give {depth} / {max_tests}"
        )
    meta: dict[str, Any] = {k: getattr(axis, k) for k in _AXIS_FIELDS}
    meta.update(counts_of(axis))
    meta["tree_depth"], meta["max_tests"] = depth, max_tests
    stats = {k: v for k, v in axis.extra.items() if k not in ("tree_depth", "max_tests")}
    if stats:
        meta["stats"] = stats
    meta["arrays"] = arrays
    return meta


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating):
        return float(obj)
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"cannot store {type(obj).__name__} in the table metadata")


# ----------------------------------------------------------------------------- reading


def read(path: str | Path) -> tuple[TableHeader, dict[str, Any], list[AxisTable]]:
    """Read and check a table file: (header, resolved config dict, axis tables)."""
    p = Path(path)
    data = read_input(p, "table", TableError, check_head=framing)
    try:
        return read_bytes(data)
    except TableError as exc:
        raise TableError(f"{p}: {exc}") from None


def read_bytes(data: bytes) -> tuple[TableHeader, dict[str, Any], list[AxisTable]]:
    """Check and decode a whole table file held in memory; every failure is a TableError."""
    try:
        return _read_bytes(bytes(data))
    except (RecursionError, OverflowError, MemoryError) as exc:
        # a last guard: nesting, sizes or counts too large for Python to hold
        raise TableError(f"bad table: {type(exc).__name__}: {exc}") from None


def framing(head: bytes, size: int) -> int:
    """Magic, version and the file length the header declares (returned), checked against
    the file's ``size``: ``head`` is the whole file or at least its first ``HEADER_LEN +
    CRC_LEN`` bytes, so ``read`` refuses a file of the wrong size before reading it."""
    if head[: len(MAGIC)] != MAGIC[: min(len(head), len(MAGIC))]:
        raise TableError(f"bad magic {head[:8]!r}, expected {MAGIC!r} (not an .mcat table)")
    if min(size, len(head)) < HEADER_LEN + CRC_LEN:
        raise TableError(
            f"truncated: file is {min(size, len(head))} bytes, shorter than the "
            f"{HEADER_LEN + CRC_LEN}-byte header and CRC"
        )
    _, major, minor, meta_len, payload_len, _, _ = HEADER.unpack_from(head)
    if major != FORMAT_MAJOR:
        raise TableError(
            f"unsupported format version {major}.{minor} (this reader reads {FORMAT_MAJOR}.x)"
        )
    expected: int = align8(HEADER_LEN + meta_len) + payload_len + CRC_LEN
    if size < expected:
        raise TableError(
            f"truncated: expected {expected} bytes (from the header), file is {size} bytes"
        )
    if size > expected:
        raise TableError(
            f"trailing bytes: expected {expected} bytes (from the header), "
            f"file is {size} bytes ({size - expected} extra)"
        )
    return expected


def _read_bytes(data: bytes) -> tuple[TableHeader, dict[str, Any], list[AxisTable]]:
    expected = framing(data, len(data))
    _, major, minor, meta_len, payload_len, raw_hash, raw_producer = HEADER.unpack_from(data)
    payload_at = align8(HEADER_LEN + meta_len)
    (stored_crc,) = struct.unpack_from("<I", data, expected - CRC_LEN)
    crc = zlib.crc32(memoryview(data)[: expected - CRC_LEN])
    if crc != stored_crc:
        raise TableError(
            f"CRC mismatch: stored 0x{stored_crc:08x}, computed 0x{crc:08x} (the file is corrupt)"
        )
    producer = _producer(raw_producer)
    if any(data[HEADER_LEN + meta_len : payload_at]):
        raise TableError("bad padding: the bytes between metadata and payload must be zero")
    meta = _metadata(data[HEADER_LEN : HEADER_LEN + meta_len])
    header = TableHeader(major, minor, producer, raw_hash.hex())
    _check_meta_header(meta, header)
    payload = memoryview(data)[payload_at : payload_at + payload_len]
    axes = [_axis(a, i, payload) for i, a in enumerate(meta["axes"])]
    names = [a.name for a in axes]
    if len(set(names)) != len(names):
        raise TableError(f"bad metadata: duplicate axis names {names}")
    return header, meta["config"], axes


def _producer(raw: bytes) -> str:
    text = raw.rstrip(b"\0")
    if not text or b"\0" in text or not all(0x20 <= c < 0x7F for c in text):
        raise TableError(f"bad producer field {raw!r}: must be printable ASCII, NUL-padded")
    return text.decode("ascii")


def _reject_constant(name: str) -> Any:
    raise ValueError(f"non-finite number {name} in JSON")


def _metadata(raw: bytes) -> dict[str, Any]:
    try:
        meta = json.loads(raw.decode("utf-8"), parse_constant=_reject_constant)
    except UnicodeDecodeError as exc:
        raise TableError(f"bad metadata: not UTF-8 ({exc.reason} at byte {exc.start})") from None
    except RecursionError:
        raise TableError("bad metadata JSON: nested too deeply") from None
    except ValueError as exc:
        raise TableError(f"bad metadata JSON: {exc}") from None
    if not isinstance(meta, dict):
        raise TableError("bad metadata: the JSON is not an object")
    for key, kind in (("producer", str), ("config_hash", str), ("config", dict), ("axes", list)):
        if not isinstance(meta.get(key), kind):
            raise TableError(f"bad metadata: key '{key}' missing or not a {kind.__name__}")
    if not meta["axes"]:
        raise TableError("bad metadata: 'axes' is empty")
    return meta


def _check_meta_header(meta: dict[str, Any], header: TableHeader) -> None:
    if meta["producer"] != header.producer:
        raise TableError(
            f"bad metadata: producer {meta['producer']!r} differs from the "
            f"header's {header.producer!r}"
        )
    if meta["config_hash"] != header.config_hash:
        raise TableError(
            f"bad metadata: config_hash {meta['config_hash']!r} differs from the "
            f"header's {header.config_hash}"
        )
    actual = config_hash_of(meta["config"])
    if actual != header.config_hash:
        raise TableError(
            f"config hash mismatch: header says {header.config_hash}, the stored "
            f"config hashes to {actual}"
        )


def _axis(meta: Any, index: int, payload: memoryview) -> AxisTable:
    where = f"axis {index}"
    if not isinstance(meta, dict):
        raise TableError(f"bad metadata: {where} is not an object")
    if isinstance(meta.get("name"), str):
        where = f"axis '{meta['name']}'"
    for key, kinds in _AXIS_FIELDS.items():
        if key not in meta or not isinstance(meta[key], kinds) or isinstance(meta[key], bool):
            raise TableError(
                f"bad metadata: {where}: key '{key}' missing or of the wrong type "
                f"({meta.get(key)!r})"
            )
    for key in _COUNTS:
        v = meta.get(key)
        if not isinstance(v, int) or isinstance(v, bool) or v < 0:
            raise TableError(f"bad metadata: {where}: '{key}' = {v!r} is not a count")
    counts = {k: meta[k] for k in _COUNTS[:8]}
    if counts["n_theta"] != len(meta["parameter_names"]) or counts["n_u"] != len(
        meta["input_names"]
    ):
        raise TableError(f"bad metadata: {where}: n_theta / n_u do not match the names")
    arrays = meta.get("arrays")
    if not isinstance(arrays, dict):
        raise TableError(f"bad metadata: {where}: 'arrays' missing or not an object")
    shapes = expected_shapes(counts)
    out = {
        name: _array(where, name, dtype, arrays.get(name), shapes[name], payload)
        for name, dtype in ARRAY_FIELDS
        if name in arrays or name not in OPTIONAL_ARRAYS
    }
    _check_overlap(where, arrays)
    stats = meta.get("stats", {})
    extra = {
        **(stats if isinstance(stats, dict) else {}),
        "tree_depth": meta["tree_depth"],
        "max_tests": meta["max_tests"],
    }
    axis = AxisTable(
        name=meta["name"],
        model=meta["model"],
        tracked=meta["tracked"],
        tilt=meta["tilt"],
        tilt_sign=float(meta["tilt_sign"]),
        sample_time_s=float(meta["sample_time_s"]),
        horizon=meta["horizon"],
        control_horizon=meta["control_horizon"],
        parameter_names=list(meta["parameter_names"]),
        input_names=list(meta["input_names"]),
        extra=extra,
        **out,
    )
    check_axis(axis)
    depth, max_tests = tree_stats(axis)
    if (depth, max_tests) != (meta["tree_depth"], meta["max_tests"]):
        raise TableError(
            f"bad metadata: {where}: tree_depth / max_tests = "
            f"{meta['tree_depth']} / {meta['max_tests']}, the tree gives "
            f"{depth} / {max_tests}"
        )
    return axis


def _array(
    where: str, name: str, dtype: str, spec: Any, want: tuple[int, ...], payload: memoryview
) -> Any:
    if spec is None:
        raise TableError(f"{where}: missing array '{name}'")
    if not isinstance(spec, dict):
        raise TableError(f"bad metadata: {where}: array '{name}' is not an object")
    if spec.get("dtype") != dtype:
        raise TableError(
            f"{where}: array '{name}' has dtype {spec.get('dtype')!r}, expected {dtype!r}"
        )
    shape = spec.get("shape")
    if not isinstance(shape, list) or not all(
        isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in shape
    ):
        raise TableError(
            f"bad metadata: {where}: array '{name}' shape {shape!r} is not a list of counts"
        )
    if len(shape) != len(want) or any(w not in (-1, s) for w, s in zip(want, shape, strict=True)):
        raise TableError(
            f"{where}: array '{name}' has shape {shape_str(shape)}, expected "
            f"{shape_str(want).replace('-1', 'any')}"
        )
    offset = spec.get("offset")
    if not isinstance(offset, int) or isinstance(offset, bool) or offset < 0 or offset % 8:
        raise TableError(
            f"{where}: array '{name}' offset {offset!r} is not a non-negative multiple of 8"
        )
    count = math.prod(shape)  # exact: an absurd shape cannot overflow
    nbytes = count * DTYPES[dtype].itemsize
    if offset + nbytes > len(payload):
        raise TableError(
            f"{where}: array '{name}' offset out of bounds: bytes [{offset}, "
            f"{offset + nbytes}) past the {len(payload)}-byte payload"
        )
    arr = np.frombuffer(payload, dtype=DTYPES[dtype], count=count, offset=offset)
    return arr.reshape(shape)


def _check_overlap(where: str, arrays: dict[str, Any]) -> None:
    spans = []
    for name, dtype in ARRAY_FIELDS:
        if name not in arrays:  # an optional array absent (checked by the caller)
            continue
        spec = arrays[name]
        nbytes = math.prod(spec["shape"]) * DTYPES[dtype].itemsize
        if nbytes:
            spans.append((spec["offset"], spec["offset"] + nbytes, name))
    spans.sort()
    for (_, end, a), (start, _, b) in itertools.pairwise(spans):
        if start < end:
            raise TableError(
                f"{where}: arrays '{a}' and '{b}' overlap in the payload (non-monotone offsets)"
            )


def table_hash(path: str | Path) -> str:
    """SHA-256 of the table file (hex)."""
    return hashlib.sha256(read_input(path, "table", TableError)).hexdigest()
