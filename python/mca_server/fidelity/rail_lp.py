"""What the convex programmes over a rail's motion at the tick rate share (``bound``,
``park_floor``, ``swing_floor``): the exact double integrator of the core, the platform's
limit rows over the common variable layout, and the Clarabel solve.

The layout: z = [a (n), s (n), v (n+1), p (n+1), then each programme's own variables], with
``a`` the rail's acceleration, ``s = g·sin(tilt)`` the tilt's share of the felt force, and
``v``, ``p`` the rail's velocity and position.
"""

from __future__ import annotations

import clarabel
import numpy as np
import scipy.sparse as sp


def double_integrator(n: int, dt_s: float, ia: int, iv: int, ip: int, nz: int) -> sp.csc_matrix:
    """Rows ``v_{k+1} − v_k − a_k·dt = 0`` then ``p_{k+1} − p_k − v_k·dt − a_k·dt²/2 = 0``
    (k < n) over variables z of width ``nz``, with a_k at ``ia + k``, v_k at ``iv + k`` and
    p_k at ``ip + k`` (v and p have n + 1 entries)."""
    k = np.arange(n)
    rows = np.concatenate([k, k, k, n + k, n + k, n + k, n + k])
    cols = np.concatenate([iv + k + 1, iv + k, ia + k, ip + k + 1, ip + k, iv + k, ia + k])
    vals = np.concatenate(
        [np.ones(n), -np.ones(n), np.full(n, -dt_s), np.ones(n), -np.ones(n),
         np.full(n, -dt_s), np.full(n, -0.5 * dt_s * dt_s)]
    )  # fmt: skip
    return sp.csc_matrix((vals, (rows, cols)), shape=(2 * n, nz))


def first_differences(n: int, i0: int, nz: int) -> sp.csc_matrix:
    """Rows ``x_k − x_{k−1}`` (k = 1 … n−1) plus ``x_0`` as row 0, for x_k at ``i0 + k``."""
    k = np.arange(n)
    return sp.csc_matrix(
        (np.concatenate([np.ones(n), -np.ones(n - 1)]),
         (np.concatenate([k, k[1:]]), np.concatenate([i0 + k, i0 + k[:-1]]))),
        shape=(n, nz),
    )  # fmt: skip


def limit_rows(
    n: int,
    nz: int,
    limits: tuple[float, float, float, float, float],
    s_start: float = 0.0,
) -> tuple[sp.csc_matrix, np.ndarray, np.ndarray]:
    """The limits over the layout (width ``nz``) as ``(G, hi, lo)`` with ``−lo ≤ G z ≤ hi``:
    ``limits`` = (acceleration, tilt force, velocity, position, tilt force step) bounds
    ``|a_k|``, ``|s_k|``, ``|v_k|``, ``|p_k|`` and ``|s_k − s_{k−1}|`` with
    ``s_{−1} = s_start``."""
    acc, tilt_force, vel, pos, step = limits
    ia, is_, iv, ip = 0, n, 2 * n, 3 * n + 1
    sel = sp.identity(nz, format="csc")
    G = sp.vstack([sel[ia : ia + n], sel[is_ : is_ + n], sel[iv : iv + n + 1],
                   sel[ip : ip + n + 1], first_differences(n, is_, nz)], format="csc")  # fmt: skip
    h = np.concatenate(
        [np.full(n, acc), np.full(n, tilt_force), np.full(n + 1, vel), np.full(n + 1, pos),
         np.full(n, step)]
    )  # fmt: skip
    first = 4 * n + 2  # the row of s_0 − s_{−1}
    hi, lo = h.copy(), h.copy()
    hi[first] += s_start
    lo[first] -= s_start
    return G, hi, lo


def tracking(
    f: np.ndarray, dt_s: float, limits: tuple[float, float, float, float, float]
) -> tuple[sp.csc_matrix, np.ndarray, sp.csc_matrix, sp.csc_matrix, np.ndarray]:
    """The tracking programme of one rail from rest over the layout (n = ``len(f)``):
    ``Σ_k (a_k + s_k − f_k)²`` as ``z'Pz/2 + q'z`` (+ const), the double integrator from
    ``v_0 = p_0 = 0`` as ``E z = 0``, and the limits of ``limit_rows`` as ``G z ≤ h``:
    ``(P, q, E, G, h)``."""
    n = len(f)
    nz = 4 * n + 2
    iv, ip = 2 * n, 3 * n + 1
    eye = sp.identity(n, format="csc")
    ones = sp.bmat([[eye, eye], [eye, eye]], format="csc") * 2.0
    P = sp.block_diag([ones, sp.csc_matrix((2 * n + 2, 2 * n + 2))], format="csc")
    q = np.concatenate([-2.0 * f, -2.0 * f, np.zeros(2 * n + 2)])
    start = sp.csc_matrix(([1.0, 1.0], ([0, 1], [iv, ip])), shape=(2, nz))
    E = sp.vstack([double_integrator(n, dt_s, 0, iv, ip, nz), start], format="csc")
    G, hi, lo = limit_rows(n, nz, limits)
    return P, q, E, sp.vstack([G, -G], format="csc"), np.concatenate([hi, lo])


def solve(
    P: sp.csc_matrix, q: np.ndarray, A: sp.csc_matrix, b: np.ndarray, n_eq: int, what: str
) -> np.ndarray:
    """Clarabel on ``min z'Pz/2 + q'z`` s.t. the first ``n_eq`` rows of ``A z + slack = b``
    with zero slack and the rest non-negative; the solution, or RuntimeError naming
    ``what``."""
    cones = [clarabel.ZeroConeT(n_eq), clarabel.NonnegativeConeT(A.shape[0] - n_eq)]
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    sol = clarabel.DefaultSolver(P, q, A, b, cones, settings).solve()
    if str(sol.status) not in ("Solved", "AlmostSolved"):
        raise RuntimeError(f"{what}: Clarabel ended with {sol.status}")
    return np.asarray(sol.x)
