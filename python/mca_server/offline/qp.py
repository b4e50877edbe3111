"""Clarabel wrappers: QP at a parameter, LP, Chebyshev ball. The only module importing clarabel.

Every problem has inequality constraints only (``A x ≤ b``, Clarabel's nonnegative cone on
the slack ``s = b − A x``). ``QpSolver`` builds the solver once for fixed ``H, A`` and then
only updates ``q`` and ``b`` (one solve of the 4-variable mp-QP costs ~40 µs this way).
"""

from __future__ import annotations

from dataclasses import dataclass

import clarabel
import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

F64 = NDArray[np.float64]

_SOLVED = ("Solved", "AlmostSolved")
_INFEASIBLE = ("PrimalInfeasible", "AlmostPrimalInfeasible")


def _settings(tight: bool) -> clarabel.DefaultSettings:
    s = clarabel.DefaultSettings()
    s.verbose = False
    s.presolve_enable = False  # keep every row so multipliers line up with A
    if tight:
        s.tol_gap_abs = 1e-12
        s.tol_gap_rel = 1e-12
        s.tol_feas = 1e-12
        s.tol_ktratio = 1e-10
        s.max_iter = 400
    return s


@dataclass
class QpResult:
    """Outcome of one solve. ``status`` is ``"optimal"``, ``"infeasible"`` or ``"failed"``."""

    status: str
    x: F64
    multipliers: F64  # λ ≥ 0 of every inequality row
    slack: F64  # b − A x
    detail: str = ""

    @property
    def optimal(self) -> bool:
        return self.status == "optimal"


def _status(raw: object) -> str:
    name = str(raw)
    if name in _SOLVED:
        return "optimal"
    if name in _INFEASIBLE:
        return "infeasible"
    return "failed"


class QpSolver:
    """``min ½xᵀHx + qᵀx s.t. A x ≤ b`` for fixed ``H, A`` and changing ``q, b``."""

    def __init__(self, H: F64, A: F64, *, tight: bool = True) -> None:
        self.n = int(H.shape[0])
        self.m = int(A.shape[0])
        self._P = sp.triu(sp.csc_matrix(H), format="csc")
        self._A = sp.csc_matrix(A)
        self._cones = [clarabel.NonnegativeConeT(self.m)]
        self._settings = _settings(tight)
        self._solver: clarabel.DefaultSolver | None = None
        self.solves = 0

    def solve(self, q: F64, b: F64) -> QpResult:
        q = np.ascontiguousarray(q, dtype=np.float64)
        b = np.ascontiguousarray(b, dtype=np.float64)
        self.solves += 1
        if self._solver is None:
            self._solver = clarabel.DefaultSolver(
                self._P, q, self._A, b, self._cones, self._settings
            )
        else:
            self._solver.update(q=q, b=b)
        sol = self._solver.solve()
        status = _status(sol.status)
        x = np.asarray(sol.x, dtype=np.float64)
        return QpResult(
            status,
            x,
            np.asarray(sol.z, dtype=np.float64),
            np.asarray(sol.s, dtype=np.float64),
            str(sol.status),
        )


def solve_qp(H: F64, q: F64, A: F64, b: F64, *, tight: bool = True) -> QpResult:
    """One-off QP solve (builds a fresh solver)."""
    return QpSolver(H, A, tight=tight).solve(q, b)


@dataclass
class LpResult:
    status: str  # "optimal" | "infeasible" | "failed"
    x: F64
    value: float


class LpCounter:
    """Counts LP solves (for the build statistics)."""

    lps = 0


_ZERO: dict[int, sp.csc_matrix] = {}


def _zero_csc(n: int) -> sp.csc_matrix:
    if n not in _ZERO:
        _ZERO[n] = sp.csc_matrix((n, n))
    return _ZERO[n]


def _dense_csc(A: F64) -> sp.csc_matrix:
    """``sp.csc_matrix(A)`` for a dense A (explicit zeros dropped, rows sorted), built
    directly from the column-major nonzeros: the same arrays at a fraction of the cost."""
    At = np.asarray(A, dtype=np.float64).T
    nz = At != 0
    indptr = np.zeros(At.shape[0] + 1, dtype=np.int32)
    np.cumsum(nz.sum(axis=1), out=indptr[1:])
    rows = np.nonzero(nz)[1].astype(np.int32)
    return sp.csc_matrix((At[nz], rows, indptr), shape=(At.shape[1], At.shape[0]))


def solve_lp(c: F64, A: F64, b: F64) -> LpResult:
    """``min cᵀx s.t. A x ≤ b`` with Clarabel."""
    LpCounter.lps += 1
    n = int(c.shape[0])
    P = _zero_csc(n)
    solver = clarabel.DefaultSolver(
        P,
        np.ascontiguousarray(c, dtype=np.float64),
        _dense_csc(A),
        np.ascontiguousarray(b, dtype=np.float64),
        [clarabel.NonnegativeConeT(A.shape[0])],
        _settings(True),
    )
    sol = solver.solve()
    status = _status(sol.status)
    x = np.asarray(sol.x, dtype=np.float64)
    return LpResult(status, x, float(c @ x) if status == "optimal" else float("nan"))


def chebyshev_ball(G: F64, w: F64, r_max: float = 1.0) -> tuple[F64, float] | None:
    """Centre and radius of the largest ball in ``{x : G x ≤ w}`` (radius capped at
    ``r_max``), or ``None`` if the polytope is empty. Rows need not be normalised."""
    norms = np.linalg.norm(G, axis=1)
    n = G.shape[1]
    Aub = np.zeros((G.shape[0] + 2, n + 1))
    Aub[:-2, :n] = G
    Aub[:-2, n] = norms
    Aub[-2, n] = -1.0  # r ≥ 0
    Aub[-1, n] = 1.0  # r ≤ r_max
    bub = np.concatenate([w, [0.0, r_max]])
    c = np.zeros(n + 1)
    c[n] = -1.0
    res = solve_lp(c, Aub, bub)
    if res.status != "optimal":
        return None
    return res.x[:n], float(res.x[n])


def polish(H: F64, q: F64, A: F64, b: F64, res: QpResult, tol: float = 1e-9) -> QpResult | None:
    """Exact optimum from an interior-point solution: guess the active rows from Clarabel's
    multipliers and slacks, solve the equality-constrained KKT system and certify it (primal
    feasible, multipliers ≥ 0 by NNLS, stationarity). None if no guess is certified.

    Interior-point solutions converge slowly near weakly active constraints (errors of 1e-5
    at tolerance 1e-10 were seen); the KKT certificate makes the comparison exact."""
    lam, s = res.multipliers, res.slack
    scale = 1.0 + float(np.max(np.abs(b)))
    guesses = [np.nonzero(lam > s)[0]]
    for thr in (1e-8, 1e-6, 1e-4):
        guesses.append(np.nonzero(s < thr * scale)[0])
    tried: set[tuple[int, ...]] = set()
    for act in guesses:
        key = tuple(int(i) for i in act)
        if key in tried:
            continue
        tried.add(key)
        out = kkt_certify(H, q, A, b, act, tol)
        if out is not None:
            return out
    # near-degenerate points: every subset (up to n rows) of the nearly active rows
    from itertools import combinations

    near = [int(i) for i in np.argsort(s)[:POLISH_NEAR] if s[i] < 1e-2 * scale]
    for size in range(1, min(len(near), H.shape[0]) + 1):
        for combo in combinations(near, size):
            key = tuple(sorted(combo))
            if key in tried:
                continue
            tried.add(key)
            out = kkt_certify(H, q, A, b, np.array(key, dtype=np.int64), tol)
            if out is not None:
                return out
    return None


POLISH_NEAR = 8  # nearly active rows whose subsets the polish tries as a last resort


def kkt_certify(
    H: F64, q: F64, A: F64, b: F64, act: NDArray[np.int64], tol: float = 1e-9
) -> QpResult | None:
    """The optimum if the rows ``act`` are an optimal active set (KKT verified), else None."""
    from scipy.optimize import nnls

    n = H.shape[0]
    k = act.shape[0]
    kkt = np.zeros((n + k, n + k))
    kkt[:n, :n] = H
    kkt[:n, n:] = A[act].T
    kkt[n:, :n] = A[act]
    rhs = np.concatenate([-q, b[act]])
    try:
        sol = np.linalg.solve(kkt, rhs)
        regular = bool(np.all(np.isfinite(sol)))
    except np.linalg.LinAlgError:
        regular = False
    if not regular:  # dependent active rows (LICQ fails): z is still unique
        sol = np.linalg.lstsq(kkt, rhs, rcond=None)[0]
    x = sol[:n]
    row_tol = tol * (1.0 + np.abs(b))  # per row: a large rhs elsewhere must not loosen it
    slack = b - A @ x
    if np.any(slack < -row_tol) or (k and np.any(np.abs(slack[act]) > row_tol[act])):
        return None
    grad = H @ x + q
    lam = np.zeros(A.shape[0])
    if k and regular and np.all(sol[n:] >= -tol):
        lam[act] = np.maximum(sol[n:], 0.0)
        resid = float(np.linalg.norm(grad + A[act].T @ lam[act]))
    elif k:
        lam_a, resid = nnls(A[act].T, -grad)
        lam[act] = lam_a
    else:
        resid = float(np.linalg.norm(grad))
    if resid > tol * (1.0 + float(np.linalg.norm(q))):
        return None
    return QpResult("optimal", x, lam, slack, "polished")


def kkt_certify_batch(
    H: F64, Q: F64, A: F64, B: F64, active: NDArray[np.bool_], tol: float = 1e-9
) -> tuple[NDArray[np.bool_], F64]:
    """``kkt_certify`` for many QPs sharing ``H, A``: rows of ``Q`` and ``B`` are the ``q``
    and ``b`` of each QP, rows of the mask ``active`` the active set to certify.

    Returns (certified [p], x [p, n]). A point is certified only where ``kkt_certify`` would
    certify it by the same route (regular KKT system, multipliers ≥ −tol, primal feasible,
    stationary); the KKT matrix is factorised once per distinct active set. Points left
    uncertified may still be certifiable by ``kkt_certify`` (NNLS or least-squares routes)."""
    p, n = Q.shape
    ok = np.zeros(p, dtype=bool)
    X = np.full((p, n), np.nan)
    if p == 0:
        return ok, X
    keys, inverse = np.unique(active, axis=0, return_inverse=True)
    inverse = np.asarray(inverse).reshape(-1)
    order = np.argsort(inverse, kind="stable")
    bounds = np.flatnonzero(np.diff(inverse[order])) + 1
    for idx in np.split(order, bounds):
        act = np.flatnonzero(keys[inverse[idx[0]]])
        k = act.size
        kkt = np.zeros((n + k, n + k))
        kkt[:n, :n] = H
        kkt[:n, n:] = A[act].T
        kkt[n:, :n] = A[act]
        q, b = Q[idx], B[idx]
        rhs = np.hstack([-q, b[:, act]]).T
        try:
            sol = np.linalg.solve(kkt, rhs)
        except np.linalg.LinAlgError:
            continue  # dependent active rows: the scalar path decides
        good = np.all(np.isfinite(sol), axis=0)
        x = sol[:n].T
        row_tol = tol * (1.0 + np.abs(b))
        slack = b - x @ A.T
        good &= ~np.any(slack < -row_tol, axis=1)
        grad = x @ H.T + q
        if k:
            good &= ~np.any(np.abs(slack[:, act]) > row_tol[:, act], axis=1)
            mult = sol[n:].T
            good &= np.all(mult >= -tol, axis=1)
            resid = np.linalg.norm(grad + np.maximum(mult, 0.0) @ A[act], axis=1)
        else:
            resid = np.linalg.norm(grad, axis=1)
        good &= resid <= tol * (1.0 + np.linalg.norm(q, axis=1))
        ok[idx[good]] = True
        X[idx[good]] = x[good]
    return ok, X
