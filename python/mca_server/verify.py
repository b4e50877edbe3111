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

Batched: one Clarabel solver object is reused for every point (only ``q`` and ``b`` change),
the solves run in chunks on up to ``workers`` processes, the first KKT polish guess of all
points is certified with one factorisation per distinct active set (``qp.kkt_certify_batch``),
and the table is evaluated at all points at once (``evaluate_all``: the same tree descent
and the same sequential sums as ``AxisTable.locate``/``law_at``, bit for bit). Points the
batch does not settle go through the scalar path (``qp.polish``, tight tolerances).
"""

from __future__ import annotations

import multiprocessing
import time
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mca_server.axis_table import INSIDE_TOL, AxisTable
from mca_server.errors import BuildError
from mca_server.qp import QpResult, QpSolver, kkt_certify, kkt_certify_batch, polish, solve_lp

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]
BOOL = NDArray[np.bool_]

REL_TOL = 1e-6
BAND_TOL = 1e-7
_CHUNK_ELEMS = 2_000_000  # points × facet rows evaluated at once in a leaf

# status codes of the batched solves
_OPTIMAL, _INFEASIBLE, _FAILED = 0, 1, 2
_CODE = {"optimal": _OPTIMAL, "infeasible": _INFEASIBLE, "failed": _FAILED}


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


# -- Clarabel solves in chunks -----------------------------------------------------------


_Solved = tuple[NDArray[np.int8], F64, F64, F64, dict[int, str]]


def _solve_chunk(H: F64, A: F64, Q: F64, R: F64, tight: bool) -> _Solved:
    """Status code, x, multipliers, slacks of ``min ½xᵀHx + qᵀx s.t. Ax ≤ r`` for every
    row pair of (Q, R), and Clarabel's status text where it failed; one solver object is
    updated between solves."""
    solver = QpSolver(H, A, tight=tight)
    k = Q.shape[0]
    codes = np.zeros(k, dtype=np.int8)
    X = np.zeros((k, H.shape[0]))
    lam = np.zeros((k, A.shape[0]))
    slack = np.zeros((k, A.shape[0]))
    details: dict[int, str] = {}
    for i in range(k):
        res = solver.solve(Q[i], R[i])
        codes[i] = _CODE[res.status]
        if res.status == "failed":
            details[i] = res.detail
        if res.x.shape == X[i].shape:
            X[i], lam[i], slack[i] = res.x, res.multipliers, res.slack
    return codes, X, lam, slack, details


def _can_fork() -> bool:
    """Worker processes are started by fork (no re-import of ``__main__``, ~10 ms each);
    a daemonic process may not have children."""
    methods = multiprocessing.get_all_start_methods()
    return "fork" in methods and not multiprocessing.current_process().daemon


def _solve_all(table: AxisTable, Q: F64, R: F64, workers: int) -> tuple[_Solved, int]:
    """The default-tolerance solves of every point and the number of processes used."""
    if workers <= 1 or not _can_fork():
        return _solve_chunk(table.H, table.A, Q, R, False), 1
    parts = [p for p in np.array_split(np.arange(Q.shape[0]), workers) if p.size]
    ctx = multiprocessing.get_context("fork")
    try:
        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
            futs = [pool.submit(_solve_chunk, table.H, table.A, Q[p], R[p], False) for p in parts]
            outs = [f.result() for f in futs]
    except (OSError, BrokenProcessPool):  # no processes to be had: solve here
        return _solve_chunk(table.H, table.A, Q, R, False), 1
    codes, X, lam, slack = (np.concatenate([o[i] for o in outs]) for i in range(4))
    details = {int(p[0]) + i: d for p, o in zip(parts, outs, strict=True) for i, d in o[4].items()}
    return (codes, X, lam, slack, details), len(parts)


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
) -> VerifyReport:
    """Check ``table.evaluate`` against Clarabel; raise ``BuildError`` naming a failing θ.

    ``workers``: processes (started by fork) for the default-tolerance Clarabel solves.
    The pool costs ~20 ms; two workers halve the solve time only when a second core is
    idle (on the shared 2-core build machine they gained nothing), hence the default 1."""
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    n, n_u = table.n_theta, table.n_u
    pts = rng.uniform(table.theta_min, table.theta_max, (n_points, n))
    if extra_points is not None and extra_points.size:
        pts = np.vstack([pts, extra_points])
    n_pts = pts.shape[0]
    scale_u = np.ones(n_u) if input_scale is None else np.asarray(input_scale)
    Q = pts @ table.F.T + table.f
    R = table.b + pts @ table.S.T
    rep = VerifyReport(points=n_pts)
    want = max(1, int(workers))

    # 1. default-tolerance Clarabel solves (one solver object per process)
    t1 = time.perf_counter()
    (codes, X, LAM, SL, details), rep.workers = _solve_all(table, Q, R, want)
    rep.solve_time_s = time.perf_counter() - t1

    # 2. KKT polish: the first guess (λ > s) of every optimal point in one batch, the
    #    scalar polish and the tight solver where the batch does not certify it
    status = codes.copy()
    Xs = X.copy()  # the solution compared against (Clarabel's raw, tight where re-solved)
    Xpol = np.full((n_pts, table.n_z), np.nan)
    polished = np.zeros(n_pts, dtype=bool)
    opt = np.flatnonzero(codes == _OPTIMAL)
    if opt.size:
        ok, x_ok = kkt_certify_batch(table.H, Q[opt], table.A, R[opt], LAM[opt] > SL[opt])
        Xpol[opt[ok]] = x_ok[ok]
        polished[opt[ok]] = True
    rest = np.flatnonzero(~polished & (codes != _INFEASIBLE))
    tight_solver: QpSolver | None = None
    for i in rest:
        q, rhs = Q[i], R[i]
        pol: QpResult | None = None
        if codes[i] == _OPTIMAL:
            raw = QpResult("optimal", X[i], LAM[i], SL[i])
            pol = polish(table.H, q, table.A, rhs, raw)
        if pol is None:
            if tight_solver is None:
                tight_solver = QpSolver(table.H, table.A, tight=True)
            tight = tight_solver.solve(q, rhs)
            if tight.status != "failed":
                status[i] = _CODE[tight.status]
                Xs[i] = tight.x if tight.x.shape == Xs[i].shape else np.nan
                if tight.status == "optimal":
                    pol = polish(table.H, q, table.A, rhs, tight)
        if pol is not None:
            Xpol[i], polished[i] = pol.x, True

    # 3. the explicit law at every point
    u_tab, defined = evaluate_all(table, pts)

    # 4. outcomes (failures in point order, as a scalar loop would list them)
    is_opt = status == _OPTIMAL
    is_inf = status == _INFEASIBLE
    rep.feasible = int(is_opt.sum())
    rep.infeasible = int(is_inf.sum())
    issues: list[tuple[int, str]] = []
    for i in np.flatnonzero(is_opt & ~defined):
        m = feasibility_margin(table, pts[i])
        if abs(m) <= BAND_TOL:
            rep.band += 1
        else:
            issues.append(
                (
                    int(i),
                    f"theta={pts[i].tolist()}: QP feasible (margin {m:.3g}) "
                    "but the table says infeasible",
                )
            )
    for i in np.flatnonzero(is_inf & defined):
        m = feasibility_margin(table, pts[i])
        if abs(m) <= BAND_TOL:
            rep.band += 1
        else:
            issues.append(
                (
                    int(i),
                    f"theta={pts[i].tolist()}: QP infeasible (margin {m:.3g}) "
                    "but the table returns a move",
                )
            )
    for i in np.flatnonzero(~is_opt & ~is_inf):
        detail = details.get(int(i), "failed")
        issues.append((int(i), f"theta={pts[i].tolist()}: Clarabel failed ({detail})"))
    cmp_idx = np.flatnonzero(is_opt & defined)
    for i in cmp_idx[~polished[cmp_idx]]:
        # Clarabel's point is too inexact to guess the active set: certify the table's
        # active set at θ with the KKT conditions instead (an independent proof of
        # optimality from the QP data; the stored law is still compared against it)
        region, _ = table.locate(pts[i])
        act = np.array(table.region_active_set(region), dtype=np.int64)
        cert = kkt_certify(table.H, Q[i], table.A, R[i], act)
        if cert is not None:
            rep.certified_by_table_active_set += 1
            Xpol[i], polished[i] = cert.x, True
    if cmp_idx.size:
        ut = u_tab[cmp_idx]
        u_raw = Xs[cmp_idx, :n_u]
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
    issues.sort(key=lambda item: item[0])
    rep.failures = [msg for _, msg in issues]
    rep.time_s = time.perf_counter() - t0
    if rep.failures and raise_on_failure:
        more = f" (and {len(rep.failures) - 1} more)" if len(rep.failures) > 1 else ""
        raise BuildError(f"axis '{table.name}': verification failed at {rep.failures[0]}{more}")
    return rep
