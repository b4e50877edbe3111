"""Baselines run side by side with the explicit MPC.

* ``washout``: the classical washout of the seed's Table 1, in the core
  (``cue(..., algorithm="washout")``).
* ``implicit``: an implicit MPC of exactly the same formulation -- the table's own mp-QP
  ``min ½zᵀHz + (Fθ+f)ᵀz s.t. Az ≤ b + Sθ`` (``AxisTable.mpqp``) solved online with Clarabel
  at every tick -- with the same θ construction, box clamp, saturation and integration as
  the core (``online_ref``). Where θ is outside the mp-QP's feasible set (no QP solution),
  the explicit law's documented fallback region is used and the tick counted.
* ``law_agreement``: the explicit and the implicit law evaluated at the *same* θ sequence
  as the explicit (core) run produced -- θ reconstructed from the core's output rows (state
  at the tick) and the zero-order-held reference -- and the largest difference of the
  first move.
* ``adaptive``: the Nahon-Reid adaptive washout of the seed's eq. (2) (``adaptive.py``).
* ``optimal``: the Sivan / Telban LQ optimal filter with vestibular models (``optimal.py``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from mca_server import online_ref
from mca_server.axis_table import AxisTable
from mca_server.config import Config
from mca_server.errors import McaError
from mca_server.qp import QpSolver

FloatArray = NDArray[np.float64]
G_M_S2 = 9.80665


def _axis_tables(table_path: str | Path) -> dict[str, AxisTable]:
    from mca_server.table import Table

    t = Table.load(table_path)
    return {name: t.axis(name) for name in t.axes}


class ExplicitLaw:
    """The explicit law of the table in Python (``AxisTable.locate``: same as the core)."""

    def __init__(self, tables: dict[str, AxisTable]) -> None:
        self.tables = tables

    def __call__(self, axis: str, theta: FloatArray) -> tuple[FloatArray, bool]:
        t = self.tables[axis]
        region, inside = t.locate(theta)
        return t.law_at(region, theta), inside


class ImplicitLaw:
    """The table's mp-QP solved online by Clarabel (tight tolerances) at each call."""

    def __init__(self, tables: dict[str, AxisTable]) -> None:
        self.tables = tables
        self.explicit = ExplicitLaw(tables)
        self.solvers = {a: QpSolver(t.H, t.A, tight=True) for a, t in tables.items()}
        self.solves = 0
        self.infeasible = 0

    def solve(self, axis: str, theta: FloatArray) -> FloatArray | None:
        """First move of the QP at θ, or None if it has no solution."""
        t = self.tables[axis]
        res = self.solvers[axis].solve(t.F @ theta + t.f, t.b + t.S @ theta)
        self.solves += 1
        if not res.optimal:
            return None
        return np.asarray(res.x[: t.n_u], dtype=np.float64)

    def __call__(self, axis: str, theta: FloatArray) -> tuple[FloatArray, bool]:
        u = self.solve(axis, theta)
        if u is None:
            self.infeasible += 1
            return self.explicit(axis, theta)[0], False
        return u, True


def boxes(tables: dict[str, AxisTable]) -> dict[str, tuple[FloatArray, FloatArray]]:
    return {a: (t.theta_min, t.theta_max) for a, t in tables.items()}


def washout(cfg: Config, vehicle: FloatArray) -> FloatArray:
    """The core's classical washout (Table 1) on ``vehicle``."""
    from mca_server.cue import cue

    return cue(cfg, vehicle, algorithm="washout")


def implicit(
    cfg: Config,
    vehicle: FloatArray,
    table_path: str | Path,
    stats: online_ref.RunStats | None = None,
) -> FloatArray:
    """Closed-loop implicit MPC (Clarabel every tick) on ``vehicle``; 19-column rows."""
    tables = _axis_tables(table_path)
    _require_mpc(cfg, tables)
    return online_ref.run(cfg, vehicle, ImplicitLaw(tables), boxes(tables), stats=stats)


def explicit_reference(cfg: Config, vehicle: FloatArray, table_path: str | Path) -> FloatArray:
    """The Python reference loop with the explicit law (reproduces the core)."""
    tables = _axis_tables(table_path)
    _require_mpc(cfg, tables)
    return online_ref.run(cfg, vehicle, ExplicitLaw(tables), boxes(tables))


def _require_mpc(cfg: Config, tables: dict[str, AxisTable]) -> None:
    missing = [a for a in online_ref.AXES if a not in tables]
    if missing:
        raise McaError(
            f"the implicit-MPC baseline needs an MPC table on every axis; missing {missing}"
        )
    del cfg


@dataclass
class Agreement:
    """Explicit vs implicit first move at the θ sequence of an explicit run."""

    points: int = 0
    infeasible: int = 0  # θ where the QP has no solution (explicit uses its fallback)
    max_abs_diff: float = 0.0
    per_axis: dict[str, float] = field(default_factory=dict)


def thetas_of_run(cfg: Config, vehicle: FloatArray, sim: FloatArray, axis: str) -> FloatArray:
    """θ of every tick of a core run: the state at the tick and the held reference."""
    from mca_server.metrics import resample_vehicle

    g = cfg.mpc.gravity_m_s2
    veh = resample_vehicle(vehicle, sim[:, 0])
    if axis == "surge":
        return np.column_stack([sim[:, 1], sim[:, 7], -sim[:, 5], -sim[:, 14], veh[:, 1]])
    if axis == "sway":
        return np.column_stack([sim[:, 2], sim[:, 8], sim[:, 4], sim[:, 13], veh[:, 2]])
    if axis == "heave":
        return np.column_stack([sim[:, 3], sim[:, 9], veh[:, 3] - g])
    return np.column_stack([sim[:, 6], sim[:, 15], veh[:, 6]])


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
            u_imp = law.solve(axis, theta)
            region, inside = t.locate(theta)
            if u_imp is None or not inside:
                out.infeasible += 1
                continue
            d = float(np.max(np.abs(t.law_at(region, theta) - u_imp)))
            worst = max(worst, d)
            out.points += 1
        out.per_axis[axis] = worst
        out.max_abs_diff = max(out.max_abs_diff, worst)
    return out
