"""A Nelder-Mead simplex search in ask/tell form, for searches whose evaluations are batched.

``NelderMead(x0, steps, seed)`` starts from ``x0`` with a simplex of ``x0 + steps_i e_i``
whose vertex order is shuffled by ``seed`` (the search is deterministic for a seed).
``ask()`` returns the points to evaluate next (the whole initial simplex, then one or two
points per step, or the shrunk simplex); ``tell(values)`` takes their costs in the same
order. Several independent searches can then share each round of evaluations (the
washout tuner runs one per axis and cues every axis with one run).

Coefficients are the standard ones (Nelder & Mead 1965; Lagarias et al., SIAM J. Optim. 9,
1998): reflection 1, expansion 2, contraction 1/2, shrink 1/2. The search works on
unconstrained coordinates; the caller maps them into its box.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


class NelderMead:
    """One simplex search; ``best`` holds the best point and cost told so far."""

    def __init__(
        self, x0: Sequence[float] | FloatArray, steps: Sequence[float], seed: int = 0
    ) -> None:
        x = np.asarray(x0, dtype=np.float64)
        n = len(x)
        order = np.random.default_rng(seed).permutation(n)
        verts = [x.copy()]
        for i in order:
            v = x.copy()
            v[i] += steps[i]
            verts.append(v)
        self._simplex = np.array(verts)
        self._costs = np.full(n + 1, np.inf)
        self._phase = "init"
        self._pending: list[FloatArray] = list(self._simplex)
        self._reflected: tuple[FloatArray, float] | None = None
        self.best_x: FloatArray = x.copy()
        self.best_cost = np.inf
        self.evaluations = 0

    def ask(self) -> list[FloatArray]:
        """The points whose costs ``tell`` expects next."""
        return [p.copy() for p in self._pending]

    def _note(self, points: Sequence[FloatArray], costs: Sequence[float]) -> None:
        self.evaluations += len(points)
        for p, c in zip(points, costs, strict=True):
            if c < self.best_cost:
                self.best_cost, self.best_x = float(c), p.copy()

    def _centroid(self) -> FloatArray:
        return np.asarray(self._simplex[:-1].mean(axis=0), dtype=np.float64)

    def _sort(self) -> None:
        order = np.argsort(self._costs, kind="stable")
        self._simplex, self._costs = self._simplex[order], self._costs[order]

    def _propose_reflection(self) -> None:
        self._sort()
        c = self._centroid()
        self._pending = [c + (c - self._simplex[-1])]
        self._phase = "reflect"

    def tell(self, costs: Sequence[float]) -> None:
        """The costs of the points of the last ``ask``, in order."""
        pts = self._pending
        if len(costs) != len(pts):
            raise ValueError(f"tell: expected {len(pts)} costs, got {len(costs)}")
        vals = [float(c) if np.isfinite(c) else np.inf for c in costs]
        self._note(pts, vals)
        if self._phase in ("init", "shrink"):
            start = 0 if self._phase == "init" else 1
            self._simplex[start:] = np.array(pts)
            self._costs[start:] = vals
            self._propose_reflection()
            return
        c = self._centroid()
        worst, f_worst = self._simplex[-1], self._costs[-1]
        if self._phase == "reflect":
            xr, fr = pts[0], vals[0]
            if fr < self._costs[0]:
                self._reflected = (xr, fr)
                self._pending = [c + 2.0 * (xr - c)]
                self._phase = "expand"
                return
            if fr < self._costs[-2]:
                self._replace_worst(xr, fr)
                return
            self._reflected = (xr, fr)
            outside = fr < f_worst
            self._pending = [c + 0.5 * (xr - c)] if outside else [c + 0.5 * (worst - c)]
            self._phase = "contract_out" if outside else "contract_in"
            return
        assert self._reflected is not None
        xr, fr = self._reflected
        if self._phase == "expand":
            xe, fe = pts[0], vals[0]
            self._replace_worst(*((xe, fe) if fe < fr else (xr, fr)))
            return
        xc, fc = pts[0], vals[0]
        limit = fr if self._phase == "contract_out" else f_worst
        if fc <= limit:
            self._replace_worst(xc, fc)
            return
        best = self._simplex[0]
        self._pending = [best + 0.5 * (v - best) for v in self._simplex[1:]]
        self._phase = "shrink"

    def _replace_worst(self, x: FloatArray, f: float) -> None:
        self._simplex[-1], self._costs[-1] = x, f
        self._propose_reflection()

    @property
    def spread(self) -> float:
        """Largest coordinate distance of a vertex from the best one (convergence test)."""
        return float(np.max(np.abs(self._simplex - self._simplex[0])))
