"""Build the region table of a config (every MPC axis), write it atomically, cache it.

``build_table`` runs the offline pipeline (``builder.build_axis``: formulation, mp-QP,
tree, verification) for every cueing axis whose model is ``2dof`` or ``1dof``; axes cued
by ``washout`` or ``off`` have no table entry. An axis whose mp-QP equals one already
built (surge and sway of a symmetric platform; ``same_mp_qp``) gets a renamed copy of that
table instead of a second, identical build and verification. ``cached_table_path`` builds
a config's table once and keeps it under ``$MCA_CACHE_DIR`` (default ``~/.cache/mca``) as
``<config hash>.mcat``; an entry that does not load cleanly is rebuilt, never trusted.
"""

from __future__ import annotations

import copy
import dataclasses
import logging
import os
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from mca_server.config import CUEING_AXES, Config
from mca_server.errors import BuildError, TableError
from mca_server.offline.problem import MpQp
from mca_server.offline.verify_walk import verify_walk
from mca_server.table import file_format as table_io
from mca_server.table.axis import AxisTable

log = logging.getLogger(__name__)

#: Cueing models that have an explicit-MPC table.
TABLE_MODELS = ("2dof", "1dof")

#: Called after each axis is built and verified: (axis table, build time in seconds).
OnAxis = Callable[[AxisTable, float], None]


def table_axes(cfg: Config) -> list[str]:
    """The cueing axes of ``cfg`` that get a table, in file order."""
    return [a for a in CUEING_AXES if cfg.cueing[a].model in TABLE_MODELS]


def build_table(
    cfg: Config,
    *,
    progress: bool = False,
    verify_points: int = 10_000,
    on_axis: OnAxis | None = None,
    verify_workers: int = 1,
) -> list[AxisTable]:
    """Build and verify the explicit law of every MPC axis of ``cfg`` (raises BuildError).
    Axes with the same mp-QP (e.g. surge and sway of a symmetric platform) are built once
    (``same_mp_qp``). ``verify_workers``: processes for the verification's Clarabel solves
    (``builder.build_axis``; they are forked, so 1 in a process with other threads)."""
    from mca_server.offline.axis_builder import build_axis  # the heavy pipeline, imported on use
    from mca_server.offline.problem import build_problem

    if not table_axes(cfg):
        raise BuildError(
            f"config '{cfg.source}' has no explicit-MPC axis (every cueing axis is washout or "
            "off): there is no table to build"
        )
    tables: list[AxisTable] = []
    problems: list[MpQp] = []
    for axis in table_axes(cfg):
        t0 = time.perf_counter()
        p = build_problem(cfg, axis)
        twin = next((t for t, q in zip(tables, problems, strict=True) if same_mp_qp(p, q)), None)
        if twin is None:
            table = build_axis(
                cfg,
                axis,
                progress=progress,
                verify_points=verify_points,
                seed=0,
                verify_workers=verify_workers,
            )
        else:
            table = reuse_table(twin, p)
        if on_axis is not None:
            on_axis(table, time.perf_counter() - t0)
        tables.append(table)
        problems.append(p)
    return tables


#: ``MpQp`` fields that only name the axis (they do not enter the mp-QP or its solution).
_AXIS_ONLY = ("axis", "tilt", "tilt_sign")


def same_mp_qp(p: MpQp, q: MpQp) -> bool:
    """True if ``p`` and ``q`` are the same mp-QP with the same metadata except the axis
    naming (``_AXIS_ONLY``): the build is then deterministic and gives the same table."""
    for f in dataclasses.fields(p):
        if f.name in _AXIS_ONLY:
            continue
        a, b = getattr(p, f.name), getattr(q, f.name)
        if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
            if not (np.shape(a) == np.shape(b) and np.array_equal(a, b)):
                return False
        elif a != b:
            return False
    return True


def reuse_table(twin: AxisTable, p: MpQp) -> AxisTable:
    """The table of an axis whose mp-QP equals the one ``twin`` was built and verified
    from (``same_mp_qp``): a copy of ``twin`` renamed for ``p``'s axis (``build_axis`` is
    deterministic in the mp-QP and the seed, so building and verifying again would give
    the same arrays and the same verification result)."""
    table = copy.deepcopy(twin)
    table.name, table.tilt, table.tilt_sign = p.axis, p.tilt, float(p.tilt_sign)
    timings = {k: 0.0 for k in table.extra if k.endswith("_time_s")}
    table.extra.update(timings)
    table.extra["reused_from_axis"] = twin.name
    return table


def build_to_file(
    cfg: Config,
    path: str | Path,
    *,
    progress: bool = False,
    verify_points: int = 10_000,
    on_axis: OnAxis | None = None,
    verify_workers: int = 1,
) -> list[AxisTable]:
    """Build every axis and write the table file atomically (nothing is written on error;
    the walk of the axes with neighbour lists is verified on the file before the rename)."""
    tables = build_table(
        cfg,
        progress=progress,
        verify_points=verify_points,
        on_axis=on_axis,
        verify_workers=verify_workers,
    )
    walks = any(t.neighbour_offsets.size for t in tables)
    write_atomic(
        path,
        table_io.write_bytes(tables, cfg),
        check=(lambda tmp: verify_walk(tmp, tables)) if walks else None,
    )
    return tables


def write_atomic(
    path: str | Path, data: bytes, *, check: Callable[[Path], object] | None = None
) -> None:
    """Write ``data`` to ``path`` via a temporary file in the same directory and a rename;
    ``check`` (if given) runs on the temporary file first and may raise to keep ``path``."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        if check is not None:
            check(Path(tmp))
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def cache_dir() -> Path:
    """``$MCA_CACHE_DIR`` or ``~/.cache/mca``."""
    env = os.environ.get("MCA_CACHE_DIR")
    return Path(env) if env else Path.home() / ".cache" / "mca"


def cached_table_path(cfg: Config, *, progress: bool = False, verify_points: int = 10_000) -> Path:
    """The path of ``cfg``'s table in the cache, building it first if needed."""
    path = cache_dir() / f"{cfg.hash}.mcat"
    if path.exists():
        problem = _cache_problem(path, cfg)
        if problem is None:
            return path
        log.warning("rebuilding cached table %s: %s", path, problem)
    build_to_file(cfg, path, progress=progress, verify_points=verify_points)
    return path


def _cache_problem(path: Path, cfg: Config) -> str | None:
    """Why a cached file cannot be used, or None if it can."""
    try:
        header, _, axes = table_io.read(path)
    except TableError as exc:
        return str(exc)
    if header.config_hash != cfg.hash:
        return f"config hash {header.config_hash} != {cfg.hash}"
    if header.producer != table_io.producer_name():
        return f"written by {header.producer}, this is {table_io.producer_name()}"
    if header.format_minor < table_io.BASE_MINOR:  # e.g. 1.0: no cell masks, older tree
        old, new = f"{header.format_major}.{header.format_minor}", f"1.{table_io.BASE_MINOR}"
        return f"format {old} is older than {new}"
    if [a.name for a in axes] != table_axes(cfg):
        return f"axes {[a.name for a in axes]} != {table_axes(cfg)}"
    for a in axes:
        if cfg.cueing[a.name].reference_trend_s > 0.0 and a.neighbour_offsets.size == 0:
            return f"axis '{a.name}' has no neighbour lists (built before format 1.2)"
    return None
