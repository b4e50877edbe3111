"""Fresh Clarabel solutions of an mp-QP at many points, the reference ``verify`` compares
the explicit law with (``verify`` module docstring): solved in fixed blocks of
``SOLVE_BLOCK`` points, on worker processes or in a background process while the table is
built, polished by their KKT systems where certified."""

from __future__ import annotations

import contextlib
import functools
import multiprocessing
import os
import time
import weakref
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mca_server.offline.orphans import die_with_parent
from mca_server.offline.qp import (
    QpResult,
    QpSolver,
    kkt_certify_batch,
    polish,
)

F64 = NDArray[np.float64]
BOOL = NDArray[np.bool_]

# points per Clarabel solver object: an updated solver's results depend (in the last bits)
# on the data it was created with, so fixed blocks make them independent of the workers
SOLVE_BLOCK = 1024

# status codes of the batched solves
OPTIMAL, INFEASIBLE, _FAILED = 0, 1, 2
_CODE = {"optimal": OPTIMAL, "infeasible": INFEASIBLE, "failed": _FAILED}


_Solved = tuple[NDArray[np.int8], F64, F64, F64, dict[int, str]]
QpData = tuple[F64, F64, F64, F64, F64, F64]  # H, F, f, A, b, S of the mp-QP


@dataclass
class Reference:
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


def _polish_all(qp: QpData, Q: F64, R: F64, solved: _Solved, solve_time_s: float) -> Reference:
    """KKT polish: the first guess (λ > s) of every optimal point in one batch, the scalar
    polish and the tight solver where the batch does not certify it."""
    H, A = qp[0], qp[3]
    codes, X, LAM, SL, details = solved
    n_pts = Q.shape[0]
    status = codes.copy()
    Xs = X.copy()
    Xpol = np.full((n_pts, H.shape[0]), np.nan)
    polished = np.zeros(n_pts, dtype=bool)
    opt = np.flatnonzero(codes == OPTIMAL)
    if opt.size:
        ok, x_ok = kkt_certify_batch(H, Q[opt], A, R[opt], LAM[opt] > SL[opt])
        Xpol[opt[ok]] = x_ok[ok]
        polished[opt[ok]] = True
    tight_solver: QpSolver | None = None
    for i in np.flatnonzero(~polished & (codes != INFEASIBLE)):
        q, rhs = Q[i], R[i]
        pol: QpResult | None = None
        if codes[i] == OPTIMAL:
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
    return Reference(status, Xs, Xpol, polished, details, solve_time_s)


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


def _reference(qp: QpData, pts: F64) -> Reference:
    """Solve and polish every row of pts in this process."""
    Q, R = _qp_rows(qp, pts)
    t0 = time.perf_counter()
    blocks = [(Q[lo:hi], R[lo:hi]) for lo, hi in _block_bounds(Q.shape[0])]
    solved = _join(_solve_blocks(qp[0], qp[3], blocks))
    return _polish_all(qp, Q, R, solved, time.perf_counter() - t0)


def _concat(refs: list[Reference]) -> Reference:
    """The references of consecutive point groups as one."""
    offs = np.cumsum([0] + [r.status.shape[0] for r in refs])
    details = {
        int(o) + i: d for o, r in zip(offs, refs, strict=False) for i, d in r.details.items()
    }
    return Reference(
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
    init = functools.partial(_worker_init, os.getpid(), background)
    try:
        return ProcessPoolExecutor(max_workers=processes, mp_context=_FORK, initializer=init)
    except OSError:
        return None


BACKGROUND_NICE = 10  # niceness added to the background reference solvers


def _worker_init(parent_pid: int, background: bool) -> None:
    """First thing in a worker: die with the build, then lower the priority if asked."""
    die_with_parent(parent_pid)
    if background:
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


def references_now(qp: QpData, groups: list[F64], workers: int) -> tuple[Reference, int]:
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
        self._pending: list[Future[Reference] | None] = []
        self._done: list[Reference | None] = []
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
        fut: Future[Reference] | None = None
        if self._pool is not None:
            try:
                fut = self._pool.submit(_reference, self.qp, pts)
            except (RuntimeError, BrokenProcessPool):
                fut = None
        self._pending.append(fut)
        self._done.append(None)

    def results(self) -> Reference:
        """The references of every submitted group, in order (waits for the background,
        then stops the background process: groups submitted later are solved here)."""
        for k in range(len(self.groups)):
            if self._done[k] is None:
                self._done[k] = self._collect(k)
        self.close()
        refs = [r for r in self._done if r is not None]
        return _concat(refs) if refs else _reference(self.qp, np.zeros((0, self.qp[1].shape[1])))

    def _collect(self, k: int) -> Reference:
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
