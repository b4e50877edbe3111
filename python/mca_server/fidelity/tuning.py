"""Tuning sweeps: a grid of config variants, each built and evaluated on the drives.

``sweep`` makes one config per grid point (the base TOML with the swept keys replaced),
builds their tables in parallel (pure jobs: config in, table path out), then evaluates the
explicit MPC on every drive (pure jobs) plus the classical washout of the base config as
the reference. Per config: fidelity = mean over drives of ``rmse_sf / rmse_sf(washout)``
(lower is better), worst ratio, and workspace use = the mean over drives of the largest
share of the rail position limit used (surge or sway; the tilt is at its limit on every
sustained drive for every tuning, so it does not discriminate). The Pareto front minimises
both the mean ratio and the workspace use; configs with limit violations are never on it.
"""

from __future__ import annotations

import itertools
import math
import tomllib
from collections.abc import Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mca_server import config
from mca_server.errors import ConfigError
from mca_server.fidelity import evaluate

FloatArray = NDArray[np.float64]

#: The default sweep: the braking time T (table and online law), the braking deceleration
#: u_thd of table 2 (online law only) and the tilt-rate weight, on surge and sway together.
DEFAULT_GRID: dict[str, list[float]] = {
    "cueing.xy.braking_time_s": [0.8, 1.5],
    "cueing.xy.braking_decel": [0.5, 3.0],
    "cueing.xy.weights.tilt_rate": [0.1, 0.5],
}


def _number(text: str) -> float:
    """A grid value: an integer literal stays an int (integer keys such as
    ``mpc.horizon`` accept only those), anything else is a float."""
    text = text.strip()
    try:
        return int(text)
    except ValueError:
        return float(text)


def parse_grid(items: Sequence[str]) -> dict[str, list[float]]:
    grid: dict[str, list[float]] = {}
    for item in items:
        key, sep, values = item.partition("=")
        if not sep or not values:
            raise ConfigError(f"--grid '{item}': expected KEY=V1,V2,...")
        try:
            grid[key.strip()] = [_number(v) for v in values.split(",")]
        except ValueError:
            raise ConfigError(f"--grid '{item}': values must be numbers") from None
    return grid


def _set(doc: dict[str, Any], dotted: str, value: float) -> None:
    parts = dotted.split(".")
    if len(parts) > 2 and parts[0] == "cueing" and parts[1] == "xy":
        for axis in ("surge", "sway"):
            _set(doc, ".".join(["cueing", axis, *parts[2:]]), value)
        return
    node = doc
    for p in parts[:-1]:
        node = node.setdefault(p, {})
        if not isinstance(node, dict):
            raise ConfigError(f"--grid key '{dotted}': '{p}' is not a table")
    node[parts[-1]] = value


def variants(
    base: str | Path | None, grid: Mapping[str, Sequence[float]]
) -> list[tuple[str, config.Config]]:
    """(label, config) of every grid point; errors name the key."""
    text = Path(base).read_text(encoding="utf-8") if base else config.default_text()
    keys = list(grid)
    out = []
    for combo in itertools.product(*(grid[k] for k in keys)):
        doc = tomllib.loads(text)
        for k, v in zip(keys, combo, strict=True):
            _set(doc, k, v)
        label = " ".join(f"{k.split('.')[-1]}={v:g}" for k, v in zip(keys, combo, strict=True))
        out.append((label, config.from_dict(doc, source=label)))
    return out


def build_job(cfg: config.Config) -> str | None:
    """Pure: build the table of ``cfg`` into the cache; None if fine, else the error."""
    from mca_server.errors import McaError
    from mca_server.offline.table_builder import cached_table_path

    try:
        cached_table_path(cfg)
    except McaError as exc:
        return f"{type(exc).__name__}: {exc}"
    return None


@dataclass
class Point:
    label: str
    mean_ratio: float
    worst_ratio: float
    workspace_use: float
    violations: float
    pareto: bool = False
    error: str = ""  # why the table of this variant did not build

    def row(self) -> dict[str, object]:
        return dict(self.__dict__)


def sweep(
    base: str | Path | None,
    grid: Mapping[str, Sequence[float]],
    drives: Sequence[tuple[str, FloatArray]],
    workers: int | None = None,
) -> list[Point]:
    cfgs = variants(base, grid)
    ref_cfg = config.load(base) if base else config.default()
    n = workers or evaluate.default_workers()
    with ProcessPoolExecutor(max_workers=n) as pool:
        errors = list(pool.map(build_job, [c for _, c in cfgs] + [ref_cfg]))
    if errors[-1] is not None:
        raise ConfigError(f"the base config's table does not build: {errors[-1]}")
    failed = [
        Point(label, math.nan, math.nan, math.nan, math.nan, error=err)
        for (label, _), err in zip(cfgs, errors[:-1], strict=True)
        if err is not None
    ]
    cfgs = [(label, c) for (label, c), err in zip(cfgs, errors[:-1], strict=True) if err is None]
    jobs = evaluate.make_jobs([("washout", ref_cfg)], drives, ["washout"])
    jobs += evaluate.make_jobs(cfgs, drives, ["mpc"])
    rows = evaluate.run_jobs(jobs, workers=n)
    ref = {r["drive"]: evaluate.num(r, "rmse_sf") for r in rows if r["algorithm"] == "washout"}
    points = []
    for label, _ in cfgs:
        mine = [r for r in rows if r["config"] == label and r["algorithm"] == "mpc"]
        ratios = [evaluate.num(r, "rmse_sf") / max(ref[r["drive"]], 1e-12) for r in mine]
        use = float(
            np.mean([max(evaluate.num(r, "surge.pos_use"), evaluate.num(r, "sway.pos_use"))
                     for r in mine])
        )  # fmt: skip
        viol = sum(evaluate.num(r, "violations") for r in mine)
        points.append(Point(label, float(np.mean(ratios)), max(ratios), use, viol))
    mark_pareto(points)
    return points + failed


def mark_pareto(points: Sequence[Point]) -> None:
    """Flag the points no other (violation-free) point beats on both objectives."""
    ok = [p for p in points if p.violations == 0]
    for p in ok:
        p.pareto = not any(
            q is not p
            and q.mean_ratio <= p.mean_ratio
            and q.workspace_use <= p.workspace_use
            and (q.mean_ratio < p.mean_ratio or q.workspace_use < p.workspace_use)
            for q in ok
        )


def format_points(points: Sequence[Point]) -> str:
    lines = [
        f"{'':2}{'config':60} {'mean mpc/washout':>17} {'worst':>7} {'rail use':>9} {'viol':>5}"
    ]
    for p in sorted(points, key=lambda p: (p.error != "", p.mean_ratio)):
        if p.error:
            lines.append(f"  {p.label:60} table build failed: {p.error[:120]}")
            continue
        lines.append(
            f"{'*' if p.pareto else ' ':2}{p.label:60} {p.mean_ratio:17.3f} {p.worst_ratio:7.3f} "
            f"{p.workspace_use:9.2f} {int(p.violations):5d}"
        )
    return "\n".join(lines)
