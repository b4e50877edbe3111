"""``mca tune --washout``: tune the classical washout (seed Table 1 structure) on a set of drives.

Free parameters per axis (the ``washout.<axis>`` keys): surge and sway ``gain``,
``hp_omega_rad_s``, ``hp_zeta``, ``washout_omega_rad_s``, ``tilt_omega_rad_s``,
``tilt_zeta``; heave the first four; yaw ``gain`` and ``rate_omega_rad_s``. The platform
limits, the saturation and the tilt-rate law are the config's and the core keeps them on
every tick, so every candidate keeps every limit (the result's violations are counted and
reported).

Cost of an axis: the mean over the drives of that axis's RMSE (``metrics.rmse`` of the
simulator's specific force, or yaw rate, against the vehicle's zero-order-held signal),
i.e. least mean error. The axes are independent channels of the washout, so each axis has
its own seeded Nelder-Mead search (``nelder_mead``) in log coordinates, clamped into the
keys' ranges; the searches run in lockstep and each round cues every drive once with all
axes' candidates at once. A round's cue runs are pure jobs (config + table path + drive
index in, per-axis RMSEs out) on a process pool, one worker per core.
"""

from __future__ import annotations

import dataclasses
import math
import shutil
import tempfile
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from mca_server import config_keys as keys
from mca_server.config import Config, Washout
from mca_server.fidelity import metrics, tuned_washout
from mca_server.fidelity.nelder_mead import NelderMead

FloatArray = NDArray[np.float64]

#: The tuned keys of each axis.
FREE: dict[str, tuple[str, ...]] = {
    "surge": ("gain", "hp_omega_rad_s", "hp_zeta", "washout_omega_rad_s", "tilt_omega_rad_s",
              "tilt_zeta"),
    "sway": ("gain", "hp_omega_rad_s", "hp_zeta", "washout_omega_rad_s", "tilt_omega_rad_s",
             "tilt_zeta"),
    "heave": ("gain", "hp_omega_rad_s", "hp_zeta", "washout_omega_rad_s"),
    "yaw": ("gain", "rate_omega_rad_s"),
}  # fmt: skip
#: Metric column (simulator output) and vehicle column of each axis.
_SIGNAL = {"surge": ("fx", 1), "sway": ("fy", 2), "heave": ("fz", 3), "yaw": ("yaw_rate", 6)}
#: Initial simplex step in log coordinates (a factor of e^0.5 = 1.65 on each key).
LOG_STEP = 0.5
#: Keys whose range starts at 0 are searched from this floor up (log coordinates).
FLOOR = 1e-3

_DRIVES: list[FloatArray] = []


def _init_worker(drives: list[FloatArray]) -> None:
    _DRIVES[:] = drives


def axis_errors(cfg: Config, table: str, index: int) -> dict[str, float]:
    """Pure job: the washout of ``cfg`` (table file ``table``) on drive ``index`` of the
    worker's drives -> per-axis RMSE and the tick count beyond any limit."""
    from mca_server.online.cue import cue

    drive = _DRIVES[index]
    sim = cue(cfg, drive, algorithm="washout", table=table)
    veh = metrics.resample_vehicle(drive, sim[:, 0])
    col = {c: i for i, c in enumerate(metrics.OUT_COLUMNS)}
    out = {a: metrics.rmse(sim[:, col[c]], veh[:, j]) for a, (c, j) in _SIGNAL.items()}
    dt = float(np.median(np.diff(sim[:, 0])))
    out["violations"] = sum(
        metrics.workspace(a, sim, cfg, dt)["violations"] for a in ("surge", "sway", "heave", "yaw")
    )
    return out


def _bounds(key: str) -> tuple[float, float]:
    k = keys.WASHOUT[key]
    assert k.lo is not None and k.hi is not None
    return max(k.lo, FLOOR), k.hi


def to_params(axis: str, z: FloatArray) -> dict[str, float]:
    """Search coordinates (log) -> key values, clamped into the keys' ranges."""
    out = {}
    for k, zi in zip(FREE[axis], z, strict=True):
        lo, hi = _bounds(k)
        out[k] = float(min(max(math.exp(float(zi)), lo), hi))
    return out


def to_coords(axis: str, w: Washout) -> FloatArray:
    return np.array([math.log(max(getattr(w, k), _bounds(k)[0])) for k in FREE[axis]])


def probe_config(cfg: Config) -> Config:
    """``cfg`` with only the heave axis on the MPC: its table is small, and the washout
    run reads no table region (every axis is on the washout), so the output is the same."""
    cueing = {a: dataclasses.replace(c, model="washout", tilt=None) for a, c in cfg.cueing.items()}
    cueing["heave"] = dataclasses.replace(cfg.cueing["heave"], model="1dof")
    return dataclasses.replace(cfg, cueing=cueing, source=f"{cfg.source} (washout probe)")


@dataclass
class Result:
    """The tuned parameters, the cost history and the figures before/after."""

    params: dict[str, Washout]
    table1_cost: dict[str, float]
    tuned_cost: dict[str, float]
    evaluations: int
    rounds: int
    violations: float
    history: list[dict[str, float]] = field(default_factory=list)


class _Runner:
    """Evaluates candidate configs on every drive: writes each candidate's table into a
    scratch directory (re-labelled from the probe table) and maps the jobs on the pool."""

    def __init__(self, probe: Config, pool: ProcessPoolExecutor, n_drives: int) -> None:
        from mca_server.offline.table_builder import cached_table_path

        self.probe, self.pool, self.n = probe, pool, n_drives
        self.base_table = cached_table_path(probe)
        self.dir = Path(tempfile.mkdtemp(prefix="mca-washout-tune-"))
        self.count = 0

    def costs(self, cfgs: Sequence[Config]) -> list[dict[str, float]]:
        """Per candidate: the mean over drives of each axis's RMSE, and total violations."""
        tables = []
        for c in cfgs:
            self.count += 1
            dest = self.dir / f"{self.count}.mcat"
            tables.append(str(tuned_washout.twin_table(c, self.base_table, dest)))
        args = [(c, t, i) for c, t in zip(cfgs, tables, strict=True) for i in range(self.n)]
        rows = list(self.pool.map(_job, args))
        for t in tables:
            Path(t).unlink()
        out = []
        for j in range(len(cfgs)):
            mine = rows[j * self.n : (j + 1) * self.n]
            cost = {a: float(np.mean([r[a] for r in mine])) for a in FREE}
            cost["violations"] = float(sum(r["violations"] for r in mine))
            out.append(cost)
        return out

    def close(self) -> None:
        shutil.rmtree(self.dir, ignore_errors=True)


def _job(arg: tuple[Config, str, int]) -> dict[str, float]:
    return axis_errors(*arg)


def tune(
    cfg: Config,
    drives: Sequence[FloatArray],
    *,
    max_rounds: int = 150,
    seed: int = 0,
    workers: int | None = None,
    progress: Callable[[int, Mapping[str, float]], None] | None = None,
) -> Result:
    """Tune ``cfg``'s washout on ``drives`` (least mean RMSE per axis, limits kept)."""
    from mca_server.fidelity.evaluate import default_workers

    probe = probe_config(cfg)
    searches = {
        a: NelderMead(to_coords(a, cfg.washout[a]), [LOG_STEP] * len(FREE[a]), seed=seed + i)
        for i, a in enumerate(FREE)
    }
    n = workers or default_workers()
    with ProcessPoolExecutor(n, initializer=_init_worker, initargs=(list(drives),)) as pool:
        runner = _Runner(probe, pool, len(drives))
        try:
            table1 = runner.costs([probe])[0]
            history = []
            rounds = 0
            for rounds in range(1, max_rounds + 1):
                asks = {a: s.ask() for a, s in searches.items()}
                width = max(len(v) for v in asks.values())
                cands = []
                for j in range(width):
                    params = {
                        a: to_params(a, pts[j] if j < len(pts) else searches[a].best_x)
                        for a, pts in asks.items()
                    }
                    cands.append(tuned_washout.with_washout(probe, params))
                costs = runner.costs(cands)
                for a, s in searches.items():
                    s.tell([c[a] for c in costs[: len(asks[a])]])
                best = {a: s.best_cost for a, s in searches.items()}
                history.append(best)
                if progress is not None:
                    progress(rounds, best)
                if all(s.spread < 1e-3 for s in searches.values()):
                    break
            best_params = {a: to_params(a, s.best_x) for a, s in searches.items()}
            final = tuned_washout.with_washout(probe, best_params)
            tuned = runner.costs([final])[0]
        finally:
            runner.close()
    return Result(
        params={a: final.washout[a] for a in FREE},
        table1_cost={a: table1[a] for a in FREE},
        tuned_cost={a: tuned[a] for a in FREE},
        evaluations=sum(s.evaluations for s in searches.values()),
        rounds=rounds,
        violations=tuned["violations"],
        history=history,
    )


def format_result(r: Result) -> str:
    lines = [f"{'axis':6} {'Table 1 mean RMSE':>18} {'tuned':>10} {'ratio':>7}  parameters"]
    for a in FREE:
        p = r.params[a]
        vals = " ".join(f"{k}={getattr(p, k):.4g}" for k in FREE[a])
        t1, tu = r.table1_cost[a], r.tuned_cost[a]
        lines.append(f"{a:6} {t1:18.4f} {tu:10.4f} {tu / max(t1, 1e-12):7.3f}  {vals}")
    lines.append(
        f"{r.rounds} rounds, {r.evaluations} axis evaluations, violations {r.violations:g}"
    )
    return "\n".join(lines)
