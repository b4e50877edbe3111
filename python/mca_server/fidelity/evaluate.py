"""Drives x algorithms x configs -> a metrics table, as pure jobs on every local core.

A job is ``(config, drive label, drive array, algorithm)`` in and a flat metrics row out
(``Job`` -> ``dict``); nothing else is shared, so the same jobs can be handed to a cluster
engine unchanged. ``run_jobs`` runs them with ``concurrent.futures.ProcessPoolExecutor``
(one worker per core by default). Tables are built once per config before the jobs start
(``build.cached_table_path``), so workers only read them.

Algorithms: ``mpc`` (the explicit MPC in the core), ``washout`` (the classical washout of
Table 1 in the core), ``washout_tuned`` (the same washout with the parameters of
``mca tune --washout``, ``tuned_washout``; the packaged file unless a job names others),
``implicit`` (the same MPC solved online by Clarabel every tick,
``baselines.implicit``; slow -- Python loop), ``adaptive`` (Nahon-Reid, ``adaptive``),
``optimal`` (Sivan / Telban LQ filter, ``optimal``).
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from typing import TypeVar

import numpy as np
from numpy.typing import NDArray

from mca_server.config import Config
from mca_server.errors import McaError
from mca_server.fidelity import metrics

FloatArray = NDArray[np.float64]
T = TypeVar("T")
R = TypeVar("R")
ALGORITHMS = ("mpc", "washout", "washout_tuned", "implicit", "adaptive", "optimal")
#: Default algorithms of ``mca evaluate`` (the implicit MPC is slow; ask for it).
DEFAULT_ALGORITHMS = ("mpc", "washout", "washout_tuned", "adaptive", "optimal")
#: Tuned washout parameters ``{axis: {key: value}}`` (``tuned_washout.load``).
WashoutParams = Mapping[str, Mapping[str, float]]


@dataclass(frozen=True)
class Job:
    """One evaluation: pure data in (picklable), a metrics row out."""

    config: Config
    config_label: str
    drive_label: str
    drive: FloatArray
    algorithm: str
    #: ``washout_tuned``: its parameters (None = the packaged tuned file).
    washout: WashoutParams | None = None


def tuned(cfg: Config, washout: WashoutParams | None = None) -> Config:
    """``cfg`` with the tuned washout (``washout`` or the packaged file), its table file in
    the cache (re-labelled from ``cfg``'s: the washout reads no table region)."""
    from mca_server.fidelity import tuned_washout

    t = tuned_washout.with_washout(cfg, washout if washout is not None else tuned_washout.load())
    tuned_washout.cached_table(t, cfg)
    return t


def simulate(
    cfg: Config, vehicle: FloatArray, algorithm: str, washout: WashoutParams | None = None
) -> FloatArray:
    """The simulator output (m, 19) of ``algorithm`` on ``vehicle``."""
    from mca_server.online.cue import cue

    if algorithm == "mpc":
        return cue(cfg, vehicle, algorithm="mpc")
    if algorithm == "washout":
        return cue(cfg, vehicle, algorithm="washout")
    if algorithm == "washout_tuned":
        return cue(tuned(cfg, washout), vehicle, algorithm="washout")
    if algorithm == "implicit":
        from mca_server.fidelity import baselines
        from mca_server.offline.table_builder import cached_table_path

        return baselines.implicit(cfg, vehicle, cached_table_path(cfg))
    if algorithm == "adaptive":
        from mca_server.fidelity import adaptive

        return adaptive.run(cfg, vehicle)
    if algorithm == "optimal":
        from mca_server.fidelity import optimal

        return optimal.run(cfg, vehicle)
    raise McaError(f"unknown algorithm '{algorithm}' (known: {', '.join(ALGORITHMS)})")


def core_run(cfg: Config, vehicle: FloatArray, algorithm: str) -> tuple[FloatArray, FloatArray]:
    """The core's output *and* its per-tick diagnostics (``_core.TICK_COLUMNS`` rows).

    Ticks one at a time through ``_core.Cueing.push/step`` with the zero-order hold of
    ``cue_drive`` (at tick time t_k every sample with t <= t_k is handed over first), so the
    output equals ``cue()``'s (checked in tests) and the saturation bound that clamped each
    DOF is known per tick.
    """
    from mca_server import _core
    from mca_server.online.cue import TICK_RATE_HZ, check_vehicle, table_for

    rows = check_vehicle(vehicle)
    c = _core.Cueing(str(table_for(cfg)), algorithm, TICK_RATE_HZ, False)
    dt = 1.0 / TICK_RATE_HZ
    t0 = float(rows[0, 0])
    n = int((rows[-1, 0] - t0) / dt + 1e-9) + 1
    out = np.empty((n, 19))
    ticks = np.empty((n, len(_core.TICK_COLUMNS)))
    nxt = 0
    for k in range(n):
        due = t0 + k * dt + 1e-9 * dt
        while nxt < len(rows) and rows[nxt, 0] <= due:
            c.push([float(nxt + 1), *rows[nxt].tolist()])
            nxt += 1
        out[k] = c.step(None)
        out[k, 0] = t0 + k * dt
        ticks[k] = c.last_tick
    return out, ticks


def measure(
    cfg: Config, drive: FloatArray, algorithm: str, washout: WashoutParams | None = None
) -> tuple[FloatArray, dict[str, object]]:
    """Simulate ``algorithm`` on ``drive`` and compute every metric: (output, flat metrics).

    The core's algorithms run tick by tick (``core_run``) so that the saturation bounds
    come from the core's own diagnostics; the others report only output-based bounds.
    """
    from mca_server.fidelity import transitions

    t0 = time.perf_counter()
    ticks = None
    core = {"mpc": (cfg, "mpc"), "washout": (cfg, "washout")}
    if algorithm == "washout_tuned":
        core[algorithm] = (tuned(cfg, washout), "washout")
    if algorithm in core:
        sim, ticks = core_run(core[algorithm][0], drive, core[algorithm][1])
    else:
        sim = simulate(cfg, drive, algorithm)
    elapsed = time.perf_counter() - t0
    row: dict[str, object] = dict(metrics.flatten(metrics.evaluate(drive, sim, cfg)))
    row.update(transitions.overshoot_metrics(drive, sim, cfg))
    if ticks is not None:
        row.update(metrics.core_bounds(ticks))
        row.update(transitions.transition_metrics(core[algorithm][0], drive, core[algorithm][1]))
    row["cue_time_s"] = elapsed
    return sim, row


def run_job(job: Job) -> dict[str, object]:
    """Run one job: simulate, then every metric. Pure (config + drive in, metrics out)."""
    _, metrics_row = measure(job.config, job.drive, job.algorithm, job.washout)
    row: dict[str, object] = {
        "config": job.config_label,
        "config_hash": job.config.hash[:12],
        "drive": job.drive_label,
        "algorithm": job.algorithm,
    }
    row.update(metrics_row)
    return row


def num(row: dict[str, object], key: str) -> float:
    """A numeric metric of a row (``McaError`` if it is missing or not a number)."""
    v = row.get(key)
    if not isinstance(v, int | float):
        raise McaError(f"metric '{key}' is missing or not a number in row {row.get('drive')}")
    return float(v)


def default_workers() -> int:
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else 1)


def prepare_tables(configs: Iterable[Config]) -> None:
    """Build (or find in the cache) the table of every config, before the jobs run."""
    from mca_server.offline.table_builder import cached_table_path

    for cfg in configs:
        cached_table_path(cfg)


def _pool_map(fn: Callable[[T], R], items: Sequence[T], workers: int | None) -> list[R]:
    """``fn`` over ``items`` on ``workers`` processes (default: every core), in order."""
    n = min(workers or default_workers(), len(items))
    if n <= 1:
        return [fn(x) for x in items]
    with ProcessPoolExecutor(max_workers=n) as pool:
        return list(pool.map(fn, items))


def run_jobs(jobs: Sequence[Job], workers: int | None = None) -> list[dict[str, object]]:
    """Run ``jobs`` on ``workers`` processes (default: every core); rows in job order."""
    prepare_tables({j.config.hash: j.config for j in jobs}.values())
    for j in {j.config.hash: j for j in jobs if j.algorithm == "washout_tuned"}.values():
        tuned(j.config, j.washout)  # its table, written once before the workers read it
    return _pool_map(run_job, jobs, workers)


def _bound_of(job: Job) -> float:
    from mca_server.fidelity.bound import drive_bound

    return drive_bound(job.config, job.drive)["rmse_sf_bound"]


def add_bounds(
    rows: list[dict[str, object]], jobs: Sequence[Job], workers: int | None = None
) -> None:
    """Add ``rmse_sf_bound`` (``mca_server.fidelity.bound``: no algorithm within the config's
    limits tracks better) to each row, one solve per (config, drive), on a process pool."""
    first = {(j.config_label, j.drive_label): j for j in jobs}
    bound = dict(zip(first, _pool_map(_bound_of, list(first.values()), workers), strict=True))
    for row, job in zip(rows, jobs, strict=True):
        row["rmse_sf_bound"] = bound[(job.config_label, job.drive_label)]


def make_jobs(
    configs: Sequence[tuple[str, Config]],
    drives: Sequence[tuple[str, FloatArray]],
    algorithms: Sequence[str],
    washout: WashoutParams | None = None,
) -> list[Job]:
    for a in algorithms:
        if a not in ALGORITHMS:
            raise McaError(f"unknown algorithm '{a}' (known: {', '.join(ALGORITHMS)})")
    return [
        Job(cfg, clabel, dlabel, drive, a, washout)
        for clabel, cfg in configs
        for dlabel, drive in drives
        for a in algorithms
    ]


#: Columns shown by ``format_table`` (all columns go to CSV/JSON).
SHOWN = (
    "config", "drive", "algorithm", "rmse_sf", "rmse_sf_bound", "rmse_sf_perceived",
    "surge.rmse", "sway.rmse", "surge.delay_s", "sway.delay_s", "sway.false_cue_s",
    "surge.excess_max", "sway.excess_max",
    "surge.pos_use", "sway.pos_use", "sway.tilt_rate_use", "violations", "engage.sf_dev",
    "park.sf_start", "park.sf_max", "park.sf_floor", "park.tilt_rate_deg_s",
    "sway.return_overshoot",
)  # fmt: skip


def format_table(rows: Sequence[dict[str, object]], columns: Sequence[str] = SHOWN) -> str:
    """A fixed-width text table of ``rows``."""
    cols = [c for c in columns if any(c in r for r in rows)]

    def cell(v: object) -> str:
        if isinstance(v, float):
            return f"{v:.4g}"
        return str(v)

    table = [[c for c in cols]] + [[cell(r.get(c, "")) for c in cols] for r in rows]
    widths = [max(len(line[i]) for line in table) for i in range(len(cols))]
    return "\n".join(
        "  ".join(x.rjust(w) for x, w in zip(line, widths, strict=True)) for line in table
    )


def write_csv(path: str, rows: Sequence[dict[str, object]]) -> None:
    import csv

    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in r.items()})


def write_json(path: str, rows: Sequence[dict[str, object]]) -> None:
    import json
    import math

    def clean(v: object) -> object:
        return None if isinstance(v, float) and not math.isfinite(v) else v

    with open(path, "w", encoding="utf-8") as fh:
        json.dump([{k: clean(v) for k, v in r.items()} for r in rows], fh, indent=1)
