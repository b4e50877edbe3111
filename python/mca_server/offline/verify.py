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

Batched: one Clarabel solver object is reused for every block of ``SOLVE_BLOCK`` points
(only ``q`` and ``b`` change), the blocks run on up to ``workers`` processes, the first KKT
polish guess of all points is certified with one factorisation per distinct active set
(``qp.kkt_certify_batch``), and the table is evaluated at all points at once
(``evaluate_all``: the same tree descent and the same sequential sums as
``AxisTable.locate``/``law_at``, bit for bit). Points the batch does not settle go through
the scalar path (``qp.polish``, tight tolerances).

The solves and their polish depend on the QP and the points only, not on the table:
``ReferenceSolves`` runs them in a background process while the table is being built
(the random points from the start, the Chebyshev centres once the mp-QP is solved), and
``verify_table(..., references=...)`` then only evaluates the table and compares. The
results are the same arithmetic either way, for any number of workers.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mca_server.errors import BuildError
from mca_server.offline.qp import (
    kkt_certify,
    solve_lp,
)
from mca_server.offline.reference_solves import (
    INFEASIBLE,
    OPTIMAL,
    Reference,
    ReferenceSolves,
    qp_data,
    random_points,
    references_now,
)
from mca_server.table.axis import INSIDE_TOL, AxisTable

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]
BOOL = NDArray[np.bool_]

REL_TOL = 1e-6
BAND_TOL = 1e-7
_CHUNK_ELEMS = 2_000_000  # points × facet rows evaluated at once in a leaf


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
    solve_time_s: float = 0.0  # Clarabel solves at default tolerances (all workers, wall)
    workers: int = 1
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
            "verify_solve_time_s": self.solve_time_s,
            "verify_workers": self.workers,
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


# -- the explicit law at many points ---------------------------------------------------


def _dot_rows_many(rows: F64, pts: F64) -> F64:
    """``[p, r] = Σ_i rows[r, i]·pts[p, i]`` summed left to right like ``dot_rows``."""
    s = pts[:, 0, None] * rows[None, :, 0]
    for i in range(1, pts.shape[1]):
        s = s + pts[:, i, None] * rows[None, :, i]
    return np.asarray(s, dtype=np.float64)


def leaves_of(table: AxisTable, pts: F64) -> I64:
    """``AxisTable.leaf_of`` for every row of ``pts``: all points descend together."""
    n_pts, n = pts.shape[0], table.n_theta
    leaf = np.zeros(n_pts, dtype=np.int64)
    if table.tree_hyperplanes.shape[0] == 0:
        return leaf
    todo = np.arange(n_pts)
    node = np.zeros(n_pts, dtype=np.int64)
    children = table.tree_children.astype(np.int64)
    while todo.size:
        rows = table.tree_hyperplanes[node]
        p = pts[todo]
        s = rows[:, 0] * p[:, 0]
        for i in range(1, n):
            s = s + rows[:, i] * p[:, i]
        child = children[node, np.where(s <= rows[:, n], 0, 1)]
        done = child < 0
        leaf[todo[done]] = -child[done] - 1
        todo, node = todo[~done], child[~done]
    return leaf


def locate_all(table: AxisTable, pts: F64) -> tuple[I64, BOOL]:
    """``AxisTable.locate`` for every row of ``pts``: (region, inside), identical results."""
    pts = np.ascontiguousarray(pts, dtype=np.float64)
    n_pts, n = pts.shape[0], table.n_theta
    region = np.full(n_pts, -1, dtype=np.int64)
    inside = np.zeros(n_pts, dtype=bool)
    leaf = leaves_of(table, pts)
    order = np.argsort(leaf, kind="stable")
    bounds = np.flatnonzero(np.diff(leaf[order])) + 1
    offs = table.region_facet_offsets.astype(np.int64)
    for group in np.split(order, bounds):
        if group.size == 0:
            continue
        lf = int(leaf[group[0]])
        regs = table.leaf_regions[table.leaf_offsets[lf] : table.leaf_offsets[lf + 1]].astype(
            np.int64
        )
        if regs.size == 0:
            continue
        counts = offs[regs + 1] - offs[regs]
        rows_idx = np.concatenate([np.arange(offs[r], offs[r + 1]) for r in regs])
        rows = table.facets[rows_idx]
        nonempty = counts > 0
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]])[nonempty]
        step = max(1, _CHUNK_ELEMS // max(1, rows.shape[0]))
        for c0 in range(0, group.size, step):
            idx = group[c0 : c0 + step]
            viol_rows = _dot_rows_many(rows, pts[idx]) - rows[None, :, n]
            viol = np.full((idx.size, regs.size), -np.inf)
            if starts.size:
                viol[:, nonempty] = np.maximum.reduceat(viol_rows, starts, axis=1)
            ok = viol <= INSIDE_TOL
            hit = ok.any(axis=1)
            first = np.argmax(ok, axis=1)
            best = np.argmin(viol, axis=1)  # the first least-violated candidate
            region[idx] = regs[np.where(hit, first, best)]
            inside[idx] = hit
    return region, inside


def evaluate_all(table: AxisTable, pts: F64) -> tuple[F64, BOOL]:
    """``AxisTable.evaluate`` for every row of ``pts``: (u [p, n_u], defined [p]); rows of
    ``u`` where ``defined`` is false (``evaluate`` gives None) are NaN. Bit-identical."""
    pts = np.ascontiguousarray(pts, dtype=np.float64)
    n = table.n_theta
    if pts.ndim != 2 or pts.shape[1] != n:
        raise ValueError(f"points must have shape (p, {n}), got {pts.shape}")
    region, inside = locate_all(table, pts)
    in_box = np.all(pts >= table.theta_min, axis=1) & np.all(pts <= table.theta_max, axis=1)
    defined = in_box & inside
    u = np.full((pts.shape[0], table.n_u), np.nan)
    idx = np.flatnonzero(defined)
    if idx.size:
        laws = table.laws[region[idx]]  # [p, n_u, n+1]
        p = pts[idx]
        s = laws[:, :, 0] * p[:, 0, None]
        for i in range(1, n):
            s = s + laws[:, :, i] * p[:, i, None]
        u[idx] = s + laws[:, :, n]
    return u, defined


# -- reference solutions: Clarabel solves and KKT polish (independent of the table) ------


# -- the check ---------------------------------------------------------------------------


def verify_table(
    table: AxisTable,
    *,
    n_points: int = 10_000,
    seed: int = 0,
    extra_points: F64 | None = None,
    input_scale: F64 | None = None,
    raise_on_failure: bool = True,
    workers: int = 1,
    references: ReferenceSolves | None = None,
) -> VerifyReport:
    """Check ``table.evaluate`` against Clarabel; raise ``BuildError`` naming a failing θ.

    ``workers``: processes (started by fork) for the default-tolerance Clarabel solves
    (the results do not depend on it: ``SOLVE_BLOCK``). The pool costs ~20 ms; two
    workers halve the solve time only when a second core is idle, hence the default 1;
    ``ReferenceSolves`` uses the second core while the table is being built instead.
    ``references``: the same solves started earlier in the background (``ReferenceSolves``,
    of this table's QP and of exactly the points drawn here, else ``ValueError``);
    ``workers`` is then unused."""
    t0 = time.perf_counter()
    groups = [random_points(table.theta_min, table.theta_max, n_points, seed)]
    if extra_points is not None and extra_points.size:
        groups.append(np.asarray(extra_points, dtype=np.float64).reshape(-1, table.n_theta))
    pts = np.vstack(groups)
    rep = VerifyReport(points=pts.shape[0])

    # 1.–2. fresh Clarabel solves at every point, KKT-polished
    if references is None:
        ref, rep.workers = references_now(qp_data(table), groups, max(1, int(workers)))
    else:
        if not references.matches(qp_data(table), groups):
            raise ValueError("the references are not of this table's QP and points")
        ref, rep.workers = references.results(), max(1, references.processes)
    rep.solve_time_s = ref.solve_time_s

    # 3. the explicit law at every point
    u_tab, defined = evaluate_all(table, pts)

    # 4. outcomes (failures in point order, as a scalar loop would list them)
    issues = _feasibility_issues(table, pts, ref, defined, rep)
    issues += _law_issues(table, pts, ref, u_tab, defined, input_scale, rep)
    issues.sort(key=lambda item: item[0])
    rep.failures = [msg for _, msg in issues]
    rep.time_s = time.perf_counter() - t0
    if rep.failures and raise_on_failure:
        more = f" (and {len(rep.failures) - 1} more)" if len(rep.failures) > 1 else ""
        raise BuildError(f"axis '{table.name}': verification failed at {rep.failures[0]}{more}")
    return rep


def _feasibility_issues(
    table: AxisTable, pts: F64, ref: Reference, defined: BOOL, rep: VerifyReport
) -> list[tuple[int, str]]:
    """Disagreements on feasibility outside the boundary band, and failed solves."""
    is_opt = ref.status == OPTIMAL
    is_inf = ref.status == INFEASIBLE
    rep.feasible = int(is_opt.sum())
    rep.infeasible = int(is_inf.sum())
    issues: list[tuple[int, str]] = []
    disagreements = (
        (is_opt & ~defined, "QP feasible (margin {m:.3g}) but the table says infeasible"),
        (is_inf & defined, "QP infeasible (margin {m:.3g}) but the table returns a move"),
    )
    for mask, what in disagreements:
        for i in np.flatnonzero(mask):
            m = feasibility_margin(table, pts[i])
            if abs(m) <= BAND_TOL:
                rep.band += 1
            else:
                issues.append((int(i), f"theta={pts[i].tolist()}: " + what.format(m=m)))
    for i in np.flatnonzero(~is_opt & ~is_inf):
        detail = ref.details.get(int(i), "failed")
        issues.append((int(i), f"theta={pts[i].tolist()}: Clarabel failed ({detail})"))
    return issues


def _law_issues(
    table: AxisTable,
    pts: F64,
    ref: Reference,
    u_tab: F64,
    defined: BOOL,
    input_scale: F64 | None,
    rep: VerifyReport,
) -> list[tuple[int, str]]:
    """Points where the table's first move differs from Clarabel's by more than REL_TOL."""
    n_u = table.n_u
    scale_u = np.ones(n_u) if input_scale is None else np.asarray(input_scale)
    Xpol, polished = ref.x_polished.copy(), ref.polished.copy()
    cmp_idx = np.flatnonzero((ref.status == OPTIMAL) & defined)
    for i in cmp_idx[~polished[cmp_idx]]:
        # Clarabel's point is too inexact to guess the active set: certify the table's
        # active set at θ with the KKT conditions instead (an independent proof of
        # optimality from the QP data; the stored law is still compared against it)
        region, _ = table.locate(pts[i])
        act = np.array(table.region_active_set(region), dtype=np.int64)
        q, rhs = table.F @ pts[i] + table.f, table.b + table.S @ pts[i]
        cert = kkt_certify(table.H, q, table.A, rhs, act)
        if cert is not None:
            rep.certified_by_table_active_set += 1
            Xpol[i], polished[i] = cert.x, True
    issues: list[tuple[int, str]] = []
    if not cmp_idx.size:
        return issues
    ut = u_tab[cmp_idx]
    u_raw = ref.x[cmp_idx, :n_u]
    scale = np.maximum(np.maximum(1.0, np.abs(u_raw)), scale_u[None, :])
    raw_err = np.max(np.abs(ut - u_raw) / scale, axis=1)
    pol_ok = polished[cmp_idx]
    u_ref = np.where(pol_ok[:, None], Xpol[cmp_idx, :n_u], u_raw)
    err = np.max(np.abs(ut - u_ref) / scale, axis=1)
    rep.polished = int(pol_ok.sum())
    rep.unpolished = int(cmp_idx.size - rep.polished)
    rep.max_raw_error = max(0.0, float(np.max(raw_err)))
    rep.max_error = max(0.0, float(np.max(err)))
    for k in np.flatnonzero(~(err <= REL_TOL)):
        j = int(cmp_idx[k])
        issues.append(
            (
                j,
                f"theta={pts[j].tolist()}: table u={ut[k].tolist()} vs "
                f"Clarabel u={u_raw[k].tolist()} (error {err[k]:.3g})",
            )
        )
    return issues
