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

import contextlib
import multiprocessing
import os
import time
import weakref
from concurrent.futures import Future, ProcessPoolExecutor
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
# points per Clarabel solver object: an updated solver's results depend (in the last bits)
# on the data it was created with, so fixed blocks make them independent of the workers
SOLVE_BLOCK = 1024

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


# -- reference solutions: Clarabel solves and KKT polish (independent of the table) ------


_Solved = tuple[NDArray[np.int8], F64, F64, F64, dict[int, str]]
QpData = tuple[F64, F64, F64, F64, F64, F64]  # H, F, f, A, b, S of the mp-QP


@dataclass
class _Reference:
    """Fresh Clarabel solutions at a list of points (rows), polished where certified."""

    status: NDArray[np.int8]  # after the tight re-solve where the polish failed
    x: F64  # Clarabel's solution (raw, or tight where re-solved)
    x_polished: F64  # NaN where not polished
    polished: BOOL
    details: dict[int, str]  # Clarabel's status text where the default solve failed
    solve_time_s: float  # default-tolerance solves (summed over processes)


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


def _qp_rows(qp: QpData, pts: F64) -> tuple[F64, F64]:
    """(Q, R): the linear term and the right-hand side of the QP at every row of pts."""
    _H, F, f, _A, b, S = qp
    return pts @ F.T + f, b + pts @ S.T


def _polish_all(qp: QpData, Q: F64, R: F64, solved: _Solved, solve_time_s: float) -> _Reference:
    """KKT polish: the first guess (λ > s) of every optimal point in one batch, the scalar
    polish and the tight solver where the batch does not certify it."""
    H, A = qp[0], qp[3]
    codes, X, LAM, SL, details = solved
    n_pts = Q.shape[0]
    status = codes.copy()
    Xs = X.copy()
    Xpol = np.full((n_pts, H.shape[0]), np.nan)
    polished = np.zeros(n_pts, dtype=bool)
    opt = np.flatnonzero(codes == _OPTIMAL)
    if opt.size:
        ok, x_ok = kkt_certify_batch(H, Q[opt], A, R[opt], LAM[opt] > SL[opt])
        Xpol[opt[ok]] = x_ok[ok]
        polished[opt[ok]] = True
    tight_solver: QpSolver | None = None
    for i in np.flatnonzero(~polished & (codes != _INFEASIBLE)):
        q, rhs = Q[i], R[i]
        pol: QpResult | None = None
        if codes[i] == _OPTIMAL:
            pol = polish(H, q, A, rhs, QpResult("optimal", X[i], LAM[i], SL[i]))
        if pol is None:
            if tight_solver is None:
                tight_solver = QpSolver(H, A, tight=True)
            tight = tight_solver.solve(q, rhs)
            if tight.status != "failed":
                status[i] = _CODE[tight.status]
                Xs[i] = tight.x if tight.x.shape == Xs[i].shape else np.nan
                if tight.status == "optimal":
                    pol = polish(H, q, A, rhs, tight)
        if pol is not None:
            Xpol[i], polished[i] = pol.x, True
    return _Reference(status, Xs, Xpol, polished, details, solve_time_s)


def _block_bounds(n_pts: int) -> list[tuple[int, int]]:
    """Row ranges of the solve blocks of a point group (each gets a fresh solver)."""
    return [(lo, min(n_pts, lo + SOLVE_BLOCK)) for lo in range(0, max(n_pts, 1), SOLVE_BLOCK)]


def _solve_blocks(H: F64, A: F64, blocks: list[tuple[F64, F64]]) -> list[_Solved]:
    """``_solve_chunk`` of every (Q, R) block, a fresh solver each."""
    return [_solve_chunk(H, A, q, r, False) for q, r in blocks]


def _join(outs: list[_Solved]) -> _Solved:
    """Consecutive solved blocks as one."""
    offs = np.cumsum([0] + [o[0].shape[0] for o in outs])
    codes, X, lam, slack = (np.concatenate([o[i] for o in outs]) for i in range(4))
    details = {int(off) + i: d for off, o in zip(offs, outs, strict=False) for i, d in o[4].items()}
    return codes, X, lam, slack, details


def _reference(qp: QpData, pts: F64) -> _Reference:
    """Solve and polish every row of pts in this process."""
    Q, R = _qp_rows(qp, pts)
    t0 = time.perf_counter()
    blocks = [(Q[lo:hi], R[lo:hi]) for lo, hi in _block_bounds(Q.shape[0])]
    solved = _join(_solve_blocks(qp[0], qp[3], blocks))
    return _polish_all(qp, Q, R, solved, time.perf_counter() - t0)


def _concat(refs: list[_Reference]) -> _Reference:
    """The references of consecutive point groups as one."""
    offs = np.cumsum([0] + [r.status.shape[0] for r in refs])
    details = {
        int(o) + i: d for o, r in zip(offs, refs, strict=False) for i, d in r.details.items()
    }
    return _Reference(
        np.concatenate([r.status for r in refs]),
        np.concatenate([r.x for r in refs]),
        np.concatenate([r.x_polished for r in refs]),
        np.concatenate([r.polished for r in refs]),
        details,
        float(sum(r.solve_time_s for r in refs)),
    )


def _can_fork() -> bool:
    """Worker processes are started by fork (no re-import of ``__main__``, ~10 ms each);
    a daemonic process may not have children."""
    methods = multiprocessing.get_all_start_methods()
    return "fork" in methods and not multiprocessing.current_process().daemon


def _pool(processes: int, *, background: bool = False) -> ProcessPoolExecutor | None:
    """A pool of forked processes, or None if there are none to be had. ``background``:
    the processes run at a lower priority (``BACKGROUND_NICE``), so that they take only
    what the build leaves of the cores."""
    if processes < 1 or not _can_fork():
        return None
    init = _lower_priority if background else None
    try:
        return ProcessPoolExecutor(max_workers=processes, mp_context=_FORK, initializer=init)
    except OSError:
        return None


BACKGROUND_NICE = 10  # niceness added to the background reference solvers


def _lower_priority() -> None:
    with contextlib.suppress(OSError, AttributeError):
        os.nice(BACKGROUND_NICE)


_FORK = (
    multiprocessing.get_context("fork")
    if "fork" in multiprocessing.get_all_start_methods()
    else None
)


def _solve_split(
    qp: QpData, blocks: list[tuple[F64, F64]], workers: int
) -> tuple[list[_Solved], float, int]:
    """The default-tolerance solves of every block on up to ``workers`` processes:
    (solved blocks, wall time, processes used). Every block has its own solver, so the
    results do not depend on how the blocks are spread over the processes."""
    H, A = qp[0], qp[3]
    t0 = time.perf_counter()
    parts = [p for p in np.array_split(np.arange(len(blocks)), workers) if p.size]
    pool = _pool(workers) if len(parts) > 1 else None
    if pool is None:
        return _solve_blocks(H, A, blocks), time.perf_counter() - t0, 1
    try:
        with pool:
            futs = [pool.submit(_solve_blocks, H, A, [blocks[i] for i in p]) for p in parts]
            outs = [solved for f in futs for solved in f.result()]
    except (OSError, BrokenProcessPool):  # no processes to be had: solve here
        return _solve_blocks(H, A, blocks), time.perf_counter() - t0, 1
    return outs, time.perf_counter() - t0, len(parts)


def _references_now(qp: QpData, groups: list[F64], workers: int) -> tuple[_Reference, int]:
    """The references of every point group, solved now on up to ``workers`` processes and
    polished here group by group: the same arithmetic, hence the same results, as
    ``ReferenceSolves`` and as any other number of workers."""
    rows = [_qp_rows(qp, pts) for pts in groups]
    blocks: list[tuple[F64, F64]] = []
    owner: list[int] = []
    for k, (Q, R) in enumerate(rows):
        for lo, hi in _block_bounds(Q.shape[0]):
            blocks.append((Q[lo:hi], R[lo:hi]))
            owner.append(k)
    solved, wall_s, used = _solve_split(qp, blocks, workers)
    refs = []
    for k, (Q, R) in enumerate(rows):
        mine = _join([sol for sol, o in zip(solved, owner, strict=True) if o == k])
        refs.append(_polish_all(qp, Q, R, mine, 0.0))
    out = _concat(refs)
    out.solve_time_s = wall_s
    return out, used


class ReferenceSolves:
    """Fresh Clarabel solutions (and their KKT polish) at verification points, computed in
    a background process while the caller builds the table: the solves do not depend on
    the table, only on the QP. ``verify_table(..., references=this)`` then compares the
    table against them. Usage (the groups must be the points ``verify_table`` draws)::

        ... solve the mp-QP ...
        refs = start_references(p, n_points=n_points, seed=seed, extra_points=centres,
                                workers=2)
        ... build the tree and the table ...
        verify_table(table, n_points=n_points, seed=seed, extra_points=centres,
                     references=refs)

    ``workers`` counts the calling process: ``workers − 1`` background processes (the
    caller is busy building meanwhile); with ``workers ≤ 1`` (or no fork) nothing runs in
    the background and the points are solved here when the results are asked for."""

    def __init__(self, qp: QpData, *, workers: int = 2) -> None:
        self.qp: QpData = tuple(  # type: ignore[assignment]
            np.array(a, dtype=np.float64, copy=True) for a in qp
        )
        self.groups: list[F64] = []
        self._pending: list[Future[_Reference] | None] = []
        self._done: list[_Reference | None] = []
        self.processes = max(1, int(workers) - 1) if int(workers) > 1 else 0
        self._pool = _pool(self.processes, background=True)
        if self._pool is None:
            self.processes = 0
        else:  # not left running if the caller fails before asking for the results
            weakref.finalize(self, self._pool.shutdown, wait=False, cancel_futures=True)

    def submit(self, pts: F64) -> None:
        """Start solving the rows of ``pts`` (the next point group)."""
        pts = np.array(pts, dtype=np.float64, copy=True).reshape(-1, self.qp[1].shape[1])
        self.groups.append(pts)
        fut: Future[_Reference] | None = None
        if self._pool is not None:
            try:
                fut = self._pool.submit(_reference, self.qp, pts)
            except (RuntimeError, BrokenProcessPool):
                fut = None
        self._pending.append(fut)
        self._done.append(None)

    def results(self) -> _Reference:
        """The references of every submitted group, in order (waits for the background,
        then stops the background process: groups submitted later are solved here)."""
        for k in range(len(self.groups)):
            if self._done[k] is None:
                self._done[k] = self._collect(k)
        self.close()
        refs = [r for r in self._done if r is not None]
        return _concat(refs) if refs else _reference(self.qp, np.zeros((0, self.qp[1].shape[1])))

    def _collect(self, k: int) -> _Reference:
        """Group k from the background, or solved here if it was not (or the worker died)."""
        fut, self._pending[k] = self._pending[k], None
        if fut is not None:
            try:
                return fut.result()
            except (OSError, BrokenProcessPool):
                pass
        return _reference(self.qp, self.groups[k])

    def matches(self, qp: QpData, groups: list[F64]) -> bool:
        """True if these references are of this QP and exactly these point groups."""
        same_qp = all(np.array_equal(a, b) for a, b in zip(self.qp, qp, strict=True))
        return (
            same_qp
            and len(groups) == len(self.groups)
            and all(np.array_equal(a, b) for a, b in zip(self.groups, groups, strict=True))
        )

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = None

    def __enter__(self) -> ReferenceSolves:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def start_references(
    p: Any, *, n_points: int, seed: int, extra_points: F64 | None = None, workers: int
) -> ReferenceSolves:
    """``ReferenceSolves`` of the mp-QP ``p`` (an ``MpQp``) at the points of
    ``verify_table(n_points=n_points, seed=seed, extra_points=extra_points)``."""
    refs = ReferenceSolves(qp_data(p), workers=workers)
    refs.submit(random_points(p.theta_min, p.theta_max, n_points, seed))
    if extra_points is not None and extra_points.size:
        refs.submit(extra_points)
    return refs


def qp_data(obj: Any) -> QpData:
    """(H, F, f, A, b, S) of an ``MpQp`` or an ``AxisTable``."""
    return (obj.H, obj.F, obj.f, obj.A, obj.b, obj.S)


def random_points(theta_min: F64, theta_max: F64, n_points: int, seed: int) -> F64:
    """The seeded uniform verification points of ``verify_table``."""
    rng = np.random.default_rng(seed)
    return rng.uniform(theta_min, theta_max, (n_points, np.asarray(theta_min).shape[0]))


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
        ref, rep.workers = _references_now(qp_data(table), groups, max(1, int(workers)))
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
    table: AxisTable, pts: F64, ref: _Reference, defined: BOOL, rep: VerifyReport
) -> list[tuple[int, str]]:
    """Disagreements on feasibility outside the boundary band, and failed solves."""
    is_opt = ref.status == _OPTIMAL
    is_inf = ref.status == _INFEASIBLE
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
    ref: _Reference,
    u_tab: F64,
    defined: BOOL,
    input_scale: F64 | None,
    rep: VerifyReport,
) -> list[tuple[int, str]]:
    """Points where the table's first move differs from Clarabel's by more than REL_TOL."""
    n_u = table.n_u
    scale_u = np.ones(n_u) if input_scale is None else np.asarray(input_scale)
    Xpol, polished = ref.x_polished.copy(), ref.polished.copy()
    cmp_idx = np.flatnonzero((ref.status == _OPTIMAL) & defined)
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
