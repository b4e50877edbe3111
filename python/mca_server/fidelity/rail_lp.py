"""The sparse rows shared by the convex programmes over a rail's motion at the tick rate
(``bound`` and ``park_floor``): the exact double integrator of the core."""

from __future__ import annotations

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
