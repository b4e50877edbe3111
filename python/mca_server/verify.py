"""Verification of an explicit law against fresh Clarabel solves of the same QP.

At ``n_points`` seeded uniform random θ in the box plus every region's Chebyshev centre:

* the QP ``min ½zᵀHz + (Fθ+f)ᵀz s.t. Az ≤ b + Sθ`` is solved with Clarabel (default
  tolerances, then 1e-12 if the polish fails), and the solution is polished by its KKT
  system (``qp.polish``; the active set comes from Clarabel's multipliers/slacks, not from
  the table) and certified;
* where Clarabel finds the QP feasible, ``AxisTable.evaluate(θ)`` must return a first move
  within ``REL_TOL`` of Clarabel's: ``max_i |u_i − u*_i| / u_scale_i ≤ REL_TOL`` with
  ``u_scale_i = max(1, |u*_i|, input limit i)`` — relative to the input range;
* ``evaluate`` may return ``None`` only where Clarabel says infeasible;
* disagreements on feasibility are tolerated only in a band ``|margin| ≤ BAND_TOL`` around
  the boundary of the feasible set, where ``margin = max {s : Az + s ≤ b + Sθ}`` (rows of
  unit norm) is computed by a Clarabel LP; their number is reported.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mca_server.axis_table import AxisTable
from mca_server.errors import BuildError
from mca_server.qp import QpSolver, kkt_certify, polish, solve_lp

F64 = NDArray[np.float64]

REL_TOL = 1e-6
BAND_TOL = 1e-7


@dataclass
class VerifyReport:
    points: int = 0
    feasible: int = 0
    infeasible: int = 0
    band: int = 0  # feasibility disagreements inside the boundary band
    polished: int = 0  # comparisons against a KKT-certified optimum (incl. the next-but-one)
    unpolished: int = 0  # compared with Clarabel's raw solution
    certified_by_table_active_set: int = 0  # polish failed; table's active set KKT-certified
    max_error: float = 0.0  # max scaled error against the (polished) Clarabel solution
    max_raw_error: float = 0.0  # the same against Clarabel's raw interior-point solution
    time_s: float = 0.0
    failures: list[str] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        return {
            "verify_points": self.points,
            "verify_feasible": self.feasible,
            "verify_infeasible": self.infeasible,
            "verify_band": self.band,
            "verify_polished": self.polished,
            "verify_unpolished": self.unpolished,
            "verify_certified_by_table_active_set": self.certified_by_table_active_set,
            "verify_max_error": self.max_error,
            "verify_max_raw_error": self.max_raw_error,
            "verify_time_s": self.time_s,
        }


def feasibility_margin(table: AxisTable, theta: F64) -> float:
    """max {s : A z + s ≤ b + Sθ, s ≤ 1}: > 0 strictly feasible, < 0 infeasible."""
    A, rhs = table.A, table.b + table.S @ theta
    nz = A.shape[1]
    norms = np.linalg.norm(A, axis=1)
    G = np.hstack([A / norms[:, None], np.ones((A.shape[0], 1))])
    G = np.vstack([G, np.eye(1, nz + 1, nz)])
    res = solve_lp(-np.eye(1, nz + 1, nz)[0], G, np.concatenate([rhs / norms, [1.0]]))
    return -res.value if res.status == "optimal" else float("-inf")


def verify_table(
    table: AxisTable,
    *,
    n_points: int = 10_000,
    seed: int = 0,
    extra_points: F64 | None = None,
    input_scale: F64 | None = None,
    raise_on_failure: bool = True,
) -> VerifyReport:
    """Check ``table.evaluate`` against Clarabel; raise ``BuildError`` naming a failing θ."""
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    n = table.n_theta
    pts = rng.uniform(table.theta_min, table.theta_max, (n_points, n))
    if extra_points is not None and extra_points.size:
        pts = np.vstack([pts, extra_points])
    scale_u = np.ones(table.n_u) if input_scale is None else np.asarray(input_scale)
    solver = QpSolver(table.H, table.A, tight=True)
    fallback = QpSolver(table.H, table.A, tight=False)
    rep = VerifyReport()
    for theta in pts:
        rep.points += 1
        q = table.F @ theta + table.f
        rhs = table.b + table.S @ theta
        # default tolerances first (the KKT polish makes the comparison exact); the tight
        # solver when the polish cannot certify the default solution
        res = fallback.solve(q, rhs)
        pol = polish(table.H, q, table.A, rhs, res) if res.status == "optimal" else None
        if res.status == "failed" or (res.status == "optimal" and pol is None):
            tight = solver.solve(q, rhs)
            if tight.status != "failed":
                res = tight
                pol = polish(table.H, q, table.A, rhs, res) if res.status == "optimal" else None
        u_tab = table.evaluate(theta)
        if res.status == "optimal":
            rep.feasible += 1
            if u_tab is None:
                m = feasibility_margin(table, theta)
                if abs(m) <= BAND_TOL:
                    rep.band += 1
                    continue
                rep.failures.append(
                    f"theta={theta.tolist()}: QP feasible (margin {m:.3g}) "
                    "but the table says infeasible"
                )
                continue
            if pol is None:
                # Clarabel's point is too inexact to guess the active set: certify the table's
                # active set at θ with the KKT conditions instead (an independent proof of
                # optimality from the QP data; the stored law is still compared against it)
                region, _ = table.locate(theta)
                act = np.array(table.region_active_set(region), dtype=np.int64)
                pol = kkt_certify(table.H, q, table.A, rhs, act)
                if pol is not None:
                    rep.certified_by_table_active_set += 1
            u_raw = res.x[: table.n_u]
            scale = np.maximum.reduce([np.ones(table.n_u), np.abs(u_raw), scale_u])
            raw_err = float(np.max(np.abs(u_tab - u_raw) / scale))
            rep.max_raw_error = max(rep.max_raw_error, raw_err)
            if pol is not None:
                rep.polished += 1
                err = float(np.max(np.abs(u_tab - pol.x[: table.n_u]) / scale))
            else:
                rep.unpolished += 1
                err = raw_err
            rep.max_error = max(rep.max_error, err)
            if err > REL_TOL:
                rep.failures.append(
                    f"theta={theta.tolist()}: table u={u_tab.tolist()} vs "
                    f"Clarabel u={u_raw.tolist()} (error {err:.3g})"
                )
        elif res.status == "infeasible":
            rep.infeasible += 1
            if u_tab is not None:
                m = feasibility_margin(table, theta)
                if abs(m) <= BAND_TOL:
                    rep.band += 1
                    continue
                rep.failures.append(
                    f"theta={theta.tolist()}: QP infeasible (margin {m:.3g}) "
                    "but the table returns a move"
                )
        else:
            rep.failures.append(f"theta={theta.tolist()}: Clarabel failed ({res.detail})")
    rep.time_s = time.perf_counter() - t0
    if rep.failures and raise_on_failure:
        more = f" (and {len(rep.failures) - 1} more)" if len(rep.failures) > 1 else ""
        raise BuildError(f"axis '{table.name}': verification failed at {rep.failures[0]}{more}")
    return rep
