"""Offline cueing (contract): a whole vehicle drive in, platform commands at 1 kHz out.

    commands = mca_server.cue("rig.toml", vehicle)          # (m, 19), COMMAND_COLUMNS order
    vehicle = read_vehicle_csv("drive.csv")                 # (n, 7) [t, ax, ay, az, p, q, r]
    write_command_csv("cued.csv", commands)

The table of a config is built on first use and cached by the config hash
(``mca_server.offline.table_builder.cached_table_path``), or given with ``table=``. The
computation is ``_core.Cueing.run``: zero-order hold of the input to the tick rate, one Rust
tick per row, GIL released. CSV rules are in docs/offline-cueing.md.
"""

from __future__ import annotations

import io
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mca_server import _core
from mca_server.config import Config, resolve
from mca_server.errors import InputError, TableError
from mca_server.files import TEXT_LIMIT_BYTES, decode_text, read_input

F64 = NDArray[np.float64]

#: Input columns (contract), in array order.
VEHICLE_COLUMNS: tuple[str, ...] = ("t", "ax", "ay", "az", "p", "q", "r")
#: Output columns (contract), in array order.
COMMAND_COLUMNS: tuple[str, ...] = tuple(_core.COMMAND_COLUMNS)
#: Tick rate of offline cueing (contract: output at 1 kHz).
TICK_RATE_HZ = 1000.0
#: Algorithms ``cue`` accepts.
ALGORITHMS = ("mpc", "washout")


#: Most memory the commands of one ``cue`` may take (bytes): 4 GiB, 7.8 h of drive at 1 kHz;
#: the core's bound (``mca_core::drive::MAX_OUTPUT_BYTES``), which ``Cueing.run`` enforces too.
MAX_OUTPUT_BYTES: int = _core.Cueing.MAX_OUTPUT_BYTES
#: Bytes of one output row (19 float64).
ROW_BYTES: int = _core.Cueing.ROW_BYTES


@dataclass(frozen=True)
class CueResult:
    """Commands of a drive and what happened to its samples (the core's counters)."""

    commands: F64
    counters: dict[str, int]

    @property
    def rejected(self) -> int:
        c = self.counters
        return c["rejected_nonfinite"] + c["rejected_range"] + c["rejected_order"]


def cue(
    config: Config | str | Path | None,
    vehicle: ArrayLike,
    *,
    algorithm: str = "mpc",
    table: str | Path | None = None,
) -> F64:
    """Cue a drive: ``vehicle`` (n, 7) ``[t, ax, ay, az, p, q, r]`` at any rate → (m, 19).

    ``config`` is a TOML path, a loaded ``Config`` or None (the default config). ``table``
    is a ``.mcat`` built from that config (TableError if it was built from another one);
    without it the cached table of the config is used, built on first use.
    Raises InputError for a malformed drive (shape, non-finite values, t not increasing),
    one whose commands would take more than ``MAX_OUTPUT_BYTES``, or one whose every sample
    the supervisor rejects (``cue_counted`` says how many were rejected).
    """
    return cue_counted(config, vehicle, algorithm=algorithm, table=table).commands


def cue_counted(
    config: Config | str | Path | None,
    vehicle: ArrayLike,
    *,
    algorithm: str = "mpc",
    table: str | Path | None = None,
) -> CueResult:
    """``cue`` with the counters of the run (samples accepted, rejected by reason)."""
    if algorithm not in ALGORITHMS:
        raise InputError(f"algorithm must be one of {', '.join(ALGORITHMS)}, got {algorithm!r}")
    rows = check_vehicle(vehicle)
    check_output_size(rows)
    path = table_for(config, table)
    cueing = _core.Cueing(str(path), algorithm, TICK_RATE_HZ, False)
    result = CueResult(cueing.run(rows), cueing.run_counters)
    if result.counters["accepted"] == 0:
        raise InputError(f"no usable sample: {rejections(result.counters, rows.shape[0])}")
    return result


def check_output_size(rows: F64) -> None:
    """InputError, before any allocation, if the commands of ``rows`` would not fit."""
    span_s = float(rows[-1, 0] - rows[0, 0])
    ticks = int(span_s * TICK_RATE_HZ) + 1
    need = ticks * ROW_BYTES
    if need > MAX_OUTPUT_BYTES:
        raise InputError(
            f"the drive spans {span_s:.6g} s: {ticks} commands at {TICK_RATE_HZ:g} Hz would "
            f"take {need / 2**30:.1f} GiB, more than the {MAX_OUTPUT_BYTES / 2**30:g} GiB "
            "cue allows; check column 't' (seconds) or cut the drive"
        )


def rejections(counters: dict[str, int], n_samples: int) -> str:
    """``"k of n samples rejected (a out of range, b non-finite, c out of order)"``."""
    parts = [
        f"{counters[key]} {why}"
        for key, why in (
            ("rejected_range", "out of range (supervisor.max_specific_force_m_s2 / "
             "max_angular_rate_rad_s)"),
            ("rejected_nonfinite", "non-finite"),
            ("rejected_order", "out of order"),
        )
        if counters[key]
    ]  # fmt: skip
    rejected = n_samples - counters["accepted"]
    return f"{rejected} of {n_samples} samples rejected ({', '.join(parts) or 'none'})"


def table_for(config: Config | str | Path | None, table: str | Path | None = None) -> Path:
    """The table file to cue ``config`` with: ``table`` (checked) or the cached one."""
    if table is None:
        from mca_server.offline.table_builder import (
            cached_table_path,  # the builder, imported on use
        )

        return cached_table_path(resolve(config))
    path = Path(table)
    loaded = _core.Table(str(path))  # TableError for a missing or corrupt file
    if config is not None:
        cfg = resolve(config)
        if loaded.config_hash != cfg.hash:
            raise TableError(
                f"table '{path}' was built from config {loaded.config_hash[:12]}…, not from "
                f"'{cfg.source}' ({cfg.hash[:12]}…); rebuild it with `mca build`"
            )
    return path


def check_vehicle(vehicle: ArrayLike, *, first_line: int | None = None) -> F64:
    """``vehicle`` as a C-contiguous float64 (n, 7) array, or InputError saying what is wrong.

    With ``first_line`` (the file line of row 0) the messages name file lines, not rows.
    """

    def row(i: int) -> str:
        return f"row {i}" if first_line is None else f"line {i + first_line}"

    try:
        rows = np.ascontiguousarray(vehicle, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"vehicle is not a numeric array: {exc}") from None
    if rows.ndim != 2 or rows.shape[1] != len(VEHICLE_COLUMNS):
        raise InputError(
            f"vehicle must have shape (n, 7) with columns {','.join(VEHICLE_COLUMNS)}, "
            f"got shape {rows.shape}"
        )
    if rows.shape[0] == 0:
        raise InputError("vehicle has no rows")
    bad = ~np.isfinite(rows)
    if bad.any():
        i, j = (int(v) for v in np.argwhere(bad)[0])
        raise InputError(
            f"vehicle {row(i)}, column '{VEHICLE_COLUMNS[j]}' is not finite ({rows[i, j]}); "
            f"{int(bad.sum())} non-finite value(s) in all"
        )
    steps = np.diff(rows[:, 0])
    if (steps <= 0).any():
        i = int(np.argmax(steps <= 0)) + 1
        raise InputError(
            f"vehicle column 't' must be strictly increasing: {row(i)} has t = "
            f"{float(rows[i, 0])!r} after {float(rows[i - 1, 0])!r}"
        )
    return rows


def read_vehicle_csv(path: str | Path) -> F64:
    """Read a drive CSV: a header naming at least t,ax,ay,az,p,q,r (any order; other columns
    are ignored), then one numeric row per sample. InputError names the file, line and column.
    """
    path = Path(path)
    text = decode_text(
        read_input(path, "drive", InputError, TEXT_LIMIT_BYTES), path, "drive", InputError
    )
    header_line, _, body = text.partition("\n")
    header = [h.strip() for h in header_line.strip().split(",")]
    if not header_line.strip():
        raise InputError(
            f"{path}: empty file (a header line {','.join(VEHICLE_COLUMNS)} is required)"
        )
    _check_header(path, header)
    if not body.strip():
        raise InputError(f"{path}: no data rows after the header")
    usecols = [header.index(c) for c in VEHICLE_COLUMNS]
    try:
        with warnings.catch_warnings():  # "input contained no data": said below, in one line
            warnings.simplefilter("ignore", UserWarning)
            rows = np.loadtxt(
                io.StringIO(body), delimiter=",", usecols=usecols, ndmin=2, dtype=np.float64
            )
    except ValueError as exc:  # numpy names the data row (0 = line 2) and the column
        raise InputError(f"{path}: {exc} (data rows counted from 0 after the header)") from None
    if rows.shape[0] == 0:
        raise InputError(f"{path}: no data rows after the header (only comments or blanks)")
    try:
        return check_vehicle(rows, first_line=2)
    except InputError as exc:
        raise InputError(f"{path}: {exc}") from None


def _check_header(path: Path, header: Sequence[str]) -> None:
    if all(_is_number(h) for h in header):
        raise InputError(
            f"{path}: the first line must be a header naming {','.join(VEHICLE_COLUMNS)}"
        )
    missing = [c for c in VEHICLE_COLUMNS if c not in header]
    if missing:
        raise InputError(
            f"{path}: header lacks column(s) {','.join(missing)} "
            f"(required: {','.join(VEHICLE_COLUMNS)}; found: {','.join(header)})"
        )
    dupes = sorted({c for c in header if header.count(c) > 1 and c in VEHICLE_COLUMNS})
    if dupes:
        raise InputError(f"{path}: column(s) {','.join(dupes)} appear more than once in the header")


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def write_command_csv(
    path: str | Path, rows: ArrayLike, columns: Sequence[str] = COMMAND_COLUMNS
) -> None:
    """Write commands (m, 19) with the contract header (or ``columns``, e.g. with a hexapod's
    actuator columns after them); floats round-trip exactly (%.17g)."""
    data = np.asarray(rows, dtype=np.float64)
    if data.ndim != 2 or data.shape[1] != len(columns):
        raise InputError(f"commands must have shape (m, {len(columns)}), got {data.shape}")
    path = Path(path)
    try:
        np.savetxt(path, data, delimiter=",", fmt="%.17g", header=",".join(columns), comments="")
    except OSError as exc:
        raise InputError(f"{path}: cannot write: {exc.strerror or exc}") from None
