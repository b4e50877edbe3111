"""Baselines run side by side with the explicit MPC.

* ``washout``: the classical washout of the seed's Table 1, in the core
  (``cue(..., algorithm="washout")``).
* ``implicit``: an implicit MPC of exactly the same formulation -- the table's own mp-QP
  ``min ½zᵀHz + (Fθ+f)ᵀz s.t. Az ≤ b + Sθ`` (``AxisTable.mpqp``) solved online with Clarabel
  at every tick (tight tolerances, then active-set polishing) -- with the same θ
  construction, box clamp, saturation and integration as the core: the core's own tick with
  its first move taken from the online solve (``_core.Cueing.run_with_law``). Where θ is
  outside the mp-QP's feasible set (no QP solution), the explicit law's documented fallback
  region is used and the tick counted.
* ``law_agreement``: the explicit and the implicit law evaluated at the *same* θ sequence
  as the explicit (core) run produced -- θ reconstructed from the core's output rows (state
  at the tick) and the zero-order-held reference -- and the largest difference of the
  first move.
* ``adaptive``: the Nahon-Reid adaptive washout of the seed's eq. (2) (``adaptive.py``).
* ``optimal``: the Sivan / Telban LQ optimal filter with vestibular models (``optimal.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from mca_server import _core
from mca_server.config import Config
from mca_server.offline.qp import QpSolver
from mca_server.offline.qp import polish as qp_polish
from mca_server.table.axis import AxisTable

FloatArray = NDArray[np.float64]
G_M_S2 = 9.80665


def _axis_tables(table_path: str | Path) -> dict[str, AxisTable]:
    from mca_server.table.view import Table

    t = Table.load(table_path)
    return {name: t.axis(name) for name in t.axes}


class ImplicitLaw:
    """The table's mp-QP solved online by Clarabel (tight tolerances) at each call."""

    def __init__(self, tables: dict[str, AxisTable], polish: bool = True) -> None:
        self.tables = tables
        self.polish = polish
        self.solvers = {a: QpSolver(t.H, t.A, tight=True) for a, t in tables.items()}
        self.solves = 0
        self.infeasible = 0

    def solve(self, axis: str, theta: FloatArray, polish: bool | None = None) -> FloatArray | None:
        """First move of the QP at θ, or None if it has no solution.

        With ``polish`` (default: the instance's setting) Clarabel's interior-point solution
        is replaced by the exact optimum the verification certifies (``offline.qp.polish``:
        active rows guessed from the multipliers and slacks, then subsets of the nearly
        active rows; the equality-constrained KKT system solved and certified primal and
        dual feasible), and kept as Clarabel's where no guess is certified. Near region
        boundaries the interior point stops ~1e-7 from the vertex, and near degenerate
        corners (the rail at its limit, a weakly active row) even the tight solve can stop
        at a point 1e-2 off the optimum; the certified polish removes both.
        """
        t = self.tables[axis]
        q = t.F @ theta + t.f
        b = t.b + t.S @ theta
        res = self.solvers[axis].solve(q, b)
        self.solves += 1
        if not res.optimal:
            return None
        if self.polish if polish is None else polish:
            res = qp_polish(t.H, q, t.A, b, res) or res
        return np.asarray(res.x, dtype=np.float64)[: t.n_u].copy()

    def __call__(self, axis: str, theta: FloatArray) -> tuple[FloatArray, bool]:
        u = self.solve(axis, theta)
        if u is None:  # the explicit law's documented fallback region answers there
            self.infeasible += 1
            t = self.tables[axis]
            region, _inside = t.locate(theta)
            return t.law_at(region, theta), False
        return u, True


def washout(cfg: Config, vehicle: FloatArray) -> FloatArray:
    """The core's classical washout (Table 1) on ``vehicle``."""
    from mca_server.online.cue import cue

    return cue(cfg, vehicle, algorithm="washout")


@dataclass
class ImplicitStats:
    """Counts of one implicit-MPC run."""

    ticks: int = 0
    infeasible: int = 0  # online solves at θ where the mp-QP is infeasible


def implicit(
    cfg: Config,
    vehicle: FloatArray,
    table_path: str | Path,
    stats: ImplicitStats | None = None,
) -> FloatArray:
    """Closed-loop implicit MPC (Clarabel every tick) on ``vehicle``; 19-column rows. The
    core runs the tick (θ, clamps, integration) at the tick rate of ``cfg``; only the first
    move of each MPC axis comes from the online solve."""
    tables = _axis_tables(table_path)
    cueing = _core.Cueing(str(table_path), "mpc", tick_rate_hz=cfg.engine.tick_rate_hz)
    rows, infeasible = cueing.run_with_law(
        np.ascontiguousarray(vehicle, dtype=np.float64), ImplicitLaw(tables)
    )
    if stats is not None:
        stats.ticks += rows.shape[0]
        stats.infeasible += infeasible
    return rows


@dataclass
class Agreement:
    """Explicit vs implicit first move at the θ sequence of an explicit run."""

    points: int = 0
    infeasible: int = 0  # θ where the QP has no solution (explicit uses its fallback)
    max_abs_diff: float = 0.0  # against the polished Clarabel solution
    max_abs_diff_raw: float = 0.0  # against Clarabel's interior-point solution as returned
    per_axis: dict[str, float] = field(default_factory=dict)


class ReferenceRate:
    """The core's estimate of the reference's rate, one tick at a time
    (``cueing/reference_rate.rs``): the finite difference through a first-order low-pass of
    time constant ``filter_s``, 0 at the first tick."""

    def __init__(self, dt_s: float, filter_s: float) -> None:
        self.dt_s = dt_s
        self.gain = -math.expm1(-dt_s / filter_s)
        self.previous: float | None = None
        self.rate = 0.0

    def update(self, reference: float) -> float:
        if self.previous is not None:
            self.rate += self.gain * ((reference - self.previous) / self.dt_s - self.rate)
        self.previous = reference
        return self.rate


def reference_rate(reference: FloatArray, dt_s: float, filter_s: float) -> FloatArray:
    """``ReferenceRate`` over a whole reference sequence, tick by tick."""
    estimate = ReferenceRate(dt_s, filter_s)
    return np.array([estimate.update(float(r)) for r in reference], dtype=np.float64)


def thetas_of_run(cfg: Config, vehicle: FloatArray, sim: FloatArray, axis: str) -> FloatArray:
    """θ of every tick of a core run: the state at the tick and the held reference (and its
    filtered rate, for a table with a trend parameter)."""
    from mca_server.fidelity.metrics import resample_vehicle

    g = cfg.mpc.gravity_m_s2
    veh = resample_vehicle(vehicle, sim[:, 0])
    if axis == "surge":
        cols = [sim[:, 1], sim[:, 7], -sim[:, 5], -sim[:, 14], veh[:, 1]]
    elif axis == "sway":
        cols = [sim[:, 2], sim[:, 8], sim[:, 4], sim[:, 13], veh[:, 2]]
    elif axis == "heave":
        cols = [sim[:, 3], sim[:, 9], veh[:, 3] - g]
    else:
        cols = [sim[:, 6], sim[:, 15], veh[:, 6]]
    cue = cfg.cueing[axis]
    if cue.reference_trend_s > 0.0:
        dt_s = 1.0 / cfg.engine.tick_rate_hz
        cols.append(reference_rate(cols[-1], dt_s, cue.reference_rate_filter_s))
    return np.column_stack(cols)


def law_agreement(
    cfg: Config,
    vehicle: FloatArray,
    sim: FloatArray,
    table_path: str | Path,
    stride: int = 1,
) -> Agreement:
    """Largest |u_explicit(θ) − u_implicit(θ)| over the θ of the explicit run ``sim``."""
    tables = _axis_tables(table_path)
    law = ImplicitLaw(tables)
    out = Agreement()
    for axis, t in tables.items():
        thetas = thetas_of_run(cfg, vehicle, sim, axis)[::stride]
        thetas = np.minimum(np.maximum(thetas, t.theta_min), t.theta_max)
        worst = 0.0
        for theta in thetas:
            u_raw = law.solve(axis, theta, polish=False)
            u_imp = law.solve(axis, theta, polish=True)
            region, inside = t.locate(theta)
            if u_imp is None or u_raw is None or not inside:
                out.infeasible += 1
                continue
            u_exp = t.law_at(region, theta)
            worst = max(worst, float(np.max(np.abs(u_exp - u_imp))))
            out.max_abs_diff_raw = max(out.max_abs_diff_raw, float(np.max(np.abs(u_exp - u_raw))))
            out.points += 1
        out.per_axis[axis] = worst
        out.max_abs_diff = max(out.max_abs_diff, worst)
    return out
