"""What a reference predictor with a trend would cue, before its table can be built.

    python tools/implicit_trend.py [--variant V.toml]... [--sets @test] [--jobs N]

For every config variant (default: the built-in default) and drive: the implicit MPC of the
variant's own formulation against the tuned washout, as ``rmse_sf`` ratios (mean, worst,
drives at or below 0.9, per drive). The implicit MPC is the core's tick
(``_core.Cueing.run_with_law``: θ, box clamp, saturation, supervisor, integration) on the
table of the variant without its trend (surge and sway 5-D, heave and yaw as built), with
the first move of every axis whose ``reference_trend_s`` is > 0 solved online by Clarabel
(its default tolerances) on that axis's trend mp-QP (``offline.problem.build_problem``: θ
plus the reference's rate, estimated as the core does, ``cueing/reference_rate.rs``). So
it needs no 6-D table, which at the default horizon does not build in minutes
(docs/fidelity.md, third study). A θ where the QP has no solution takes the table's law and
is counted. Slow: ~10-130 s per drive.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from mca_server import _core, config
from mca_server.config import Config
from mca_server.drives import library
from mca_server.fidelity import evaluate, metrics
from mca_server.fidelity.baselines import ReferenceRate, _axis_tables
from mca_server.offline.problem import MpQp, build_problem
from mca_server.offline.qp import QpSolver
from mca_server.offline.table_builder import cached_table_path
from mca_server.table.axis import AxisTable

FloatArray = NDArray[np.float64]


def without_trend(cfg: Config) -> Config:
    """``cfg`` with every ``reference_trend_s`` at 0 (its table is 5-D / 3-D)."""
    cueing = {a: dataclasses.replace(c, reference_trend_s=0.0) for a, c in cfg.cueing.items()}
    return dataclasses.replace(cfg, cueing=cueing)


class TrendLaw:
    """First moves of the trend axes from Clarabel, of the others from the table."""

    def __init__(self, cfg: Config, tables: dict[str, AxisTable]) -> None:
        self.tables = tables
        dt_s = 1.0 / cfg.engine.tick_rate_hz
        self.qp: dict[str, tuple[MpQp, QpSolver, ReferenceRate]] = {}
        for axis in tables:
            cue = cfg.cueing[axis]
            if cue.reference_trend_s > 0.0:
                p = build_problem(cfg, axis)
                rate = ReferenceRate(dt_s, cue.reference_rate_filter_s)
                self.qp[axis] = (p, QpSolver(p.H, p.A, tight=False), rate)
        self.infeasible = 0  # solves without a solution (any status but optimal)

    def __call__(self, axis: str, theta: FloatArray) -> tuple[FloatArray, bool]:
        t = self.tables[axis]
        if axis in self.qp:
            p, solver, estimate = self.qp[axis]
            rate = estimate.update(float(theta[-1]))
            full = np.append(theta, np.clip(rate, p.theta_min[-1], p.theta_max[-1]))
            res = solver.solve(p.F @ full + p.f, p.b + p.S @ full)
            if res.optimal:
                return np.asarray(res.x[: p.n_u], dtype=np.float64), True
            self.infeasible += 1
        region, inside = t.locate(theta)
        return t.law_at(region, theta), inside


@dataclass(frozen=True)
class Job:
    label: str
    cfg: Config
    drive_label: str
    drive: FloatArray


def run(job: Job) -> tuple[str, str, float, float, int]:
    """(variant, drive, implicit rmse_sf, tuned washout rmse_sf, infeasible θ)."""
    path = cached_table_path(without_trend(job.cfg))
    law = TrendLaw(job.cfg, _axis_tables(path))
    cueing = _core.Cueing(str(path), "mpc", tick_rate_hz=job.cfg.engine.tick_rate_hz)
    rows, _ = cueing.run_with_law(np.ascontiguousarray(job.drive, dtype=np.float64), law)
    mine = metrics.summary(job.drive, rows, job.cfg)["rmse_sf"]
    tuned = evaluate.simulate(without_trend(job.cfg), job.drive, "washout_tuned")
    ref = metrics.summary(job.drive, tuned, job.cfg)["rmse_sf"]
    return job.label, job.drive_label, mine, ref, law.infeasible


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variant", action="append", default=[], metavar="V.toml")
    ap.add_argument("--sets", default="@test", help="comma-separated drive sets/names")
    ap.add_argument("--jobs", type=int, default=0, help="worker processes (default: cores)")
    args = ap.parse_args()
    t0 = time.perf_counter()
    variants = [(p, config.load(p)) for p in args.variant] or [("default", config.default())]
    drives = library.expand([s.strip() for s in args.sets.split(",") if s.strip()])
    for _, cfg in variants:  # tables (without the trend) and the tuned washout, once
        cached_table_path(without_trend(cfg))
        evaluate.tuned(without_trend(cfg))
    jobs = [Job(label, cfg, name, d) for label, cfg in variants for name, d in drives]
    rows = evaluate._pool_map(run, jobs, args.jobs or None)
    for label, _ in variants:
        mine = [r for r in rows if r[0] == label]
        ratios = np.array([m / max(ref, 1e-12) for _, _, m, ref, _ in mine])
        print(f"{label}: mean {ratios.mean():.3f} worst {ratios.max():.3f} "
              f"<=0.9 {int(np.sum(ratios <= 0.9))}/{len(ratios)}")  # fmt: skip
        for (_, name, m, ref, bad), q in zip(mine, ratios, strict=True):
            print(f"    {name:24s} implicit {m:6.3f} tuned {ref:6.3f} ratio {q:6.3f} "
                  f"infeasible θ {bad}")  # fmt: skip
    print(f"({len(jobs)} drives, {time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
