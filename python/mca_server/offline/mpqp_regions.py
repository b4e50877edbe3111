"""Critical regions of the mp-QP and the geometry the exploration works in: the region
record, the normalised problem (``mpqp`` module docstring, step 1) and the index that
locates points among the regions found so far."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from mca_server.errors import BuildError
from mca_server.offline.problem import MpQp
from mca_server.offline.qp import QpSolver

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]

STEP = 1e-6  # distance stepped across a facet (normalised t units)
R_MIN = 1e-7  # Chebyshev radius below which a region is lower-dimensional (dropped)
IN_TOL = 1e-9  # membership tolerance in normalised units
LICQ_COND = 1e11  # condition number of A_𝒜 H⁻¹ A_𝒜ᵀ above which LICQ is taken to fail
PAIR_FACETS = 16  # facet rows tested first in the vectorised point location
# a region holding the ball of radius DEEP around the point PROBE_STEP past the facet it was
# entered by is full-dimensional: its Chebyshev LP may wait (for the helper)
PROBE_STEP = 1e-4
DEEP = 1e-6
# kinds of region rows: primal (inactive constraint), dual (multiplier ≥ 0), box
KIND_PRIMAL, KIND_DUAL, KIND_BOX = 0, 1, 2
KIND_NAMES = ("p", "d", "b")


def hyperplane_keys(g: F64, w: F64) -> list[tuple[float, ...]]:
    """Each row [g_i, w_i] rounded to 8 digits: the key of its hyperplane."""
    return [tuple(r) for r in np.round(np.hstack([g, w[:, None]]), 8).tolist()]


@dataclass
class Region:
    """One critical region, in physical θ (rows of unit norm) and in normalised t."""

    active: tuple[int, ...]
    facets: F64  # [k, n+1] rows [a, c]: a·θ ≤ c (physical, minimal, box facets included)
    law: F64  # [n_u, n+1]: u = F θ + g
    vertices: F64 | None  # [v, n] physical, None if qhull failed (LP fallback used)
    centre: F64  # Chebyshev centre (physical)
    radius_t: float  # Chebyshev radius (normalised)
    # normalised data used by the exploration
    g_t: F64 = field(repr=False, default_factory=lambda: np.zeros((0, 0)))
    w_t: F64 = field(repr=False, default_factory=lambda: np.zeros(0))
    kinds: list[list[tuple[str, int]]] = field(repr=False, default_factory=list)
    centres_t: F64 = field(repr=False, default_factory=lambda: np.zeros((0, 0)))
    hkeys: list[tuple[float, ...]] = field(repr=False, default_factory=list)  # rounded [g, w]


class Scaled:
    """The normalised mp-QP (see module docstring, step 1)."""

    def __init__(self, p: MpQp) -> None:
        n = p.n_theta
        self.n = n
        self.c = 0.5 * (p.theta_max + p.theta_min)
        self.d = 0.5 * (p.theta_max - p.theta_min)
        if np.any(self.d <= 0):
            raise BuildError("parameter box must have theta_max > theta_min")
        n_rep = p.n_z // p.n_u
        us = p.input_scale if p.input_scale.shape == (p.n_u,) else np.ones(p.n_u)
        self.dz = np.tile(us, n_rep)
        Dz = np.diag(self.dz)
        Dt = np.diag(self.d)
        self.H = Dz @ p.H @ Dz
        self.F = Dz @ p.F @ Dt
        self.f = Dz @ (p.f + p.F @ self.c)
        A = p.A @ Dz
        b = p.b + p.S @ self.c
        S = p.S @ Dt
        nrm = np.linalg.norm(A, axis=1)
        self.theta_only = nrm < 1e-12
        nrm = np.where(self.theta_only, np.maximum(np.linalg.norm(S, axis=1), 1e-300), nrm)
        self.A, self.b, self.S = A / nrm[:, None], b / nrm, S / nrm[:, None]
        self.Hinv = np.linalg.inv(self.H)
        self.n_u = p.n_u
        self.m = A.shape[0]
        self.qp = QpSolver(self.H, self.A, tight=False)
        self._aff_cache: dict[tuple[int, ...], tuple[F64, F64, F64, F64] | None] = {}
        # rows() is a pure function of the active set: memoised
        self._rows_cache: dict[tuple[int, ...], tuple[F64, F64, I64] | None] = {}
        box = np.vstack([np.eye(n), -np.eye(n)])
        self.box_g = box
        self.box_w = np.ones(2 * n)
        self.box_kinds = np.stack([np.full(2 * n, KIND_BOX), np.arange(2 * n)], axis=1)

    def to_theta(self, t: F64) -> F64:
        return self.c + self.d * t

    def solve(self, t: F64) -> tuple[str, F64, F64, F64]:
        r = self.qp.solve(self.F @ t + self.f, self.b + self.S @ t)
        return r.status, r.x, r.multipliers, r.slack

    def affine(self, active: tuple[int, ...]) -> tuple[F64, F64, F64, F64] | None:
        """(Zt, z0, Lt, l0) with y = Zt t + z0, λ_𝒜 = Lt t + l0, or None if LICQ fails."""
        if active in self._aff_cache:
            return self._aff_cache[active]
        out = self._affine(active)
        if len(self._aff_cache) > 200_000:
            self._aff_cache.clear()
        self._aff_cache[active] = out
        return out

    def span_coefficients(self, active: tuple[int, ...], j: int) -> F64:
        """c with A_j ≈ Σ c_k A_k over k in active (least squares)."""
        coef: F64 = np.linalg.lstsq(self.A[list(active)].T, self.A[j], rcond=None)[0]
        return coef

    def _affine(self, active: tuple[int, ...]) -> tuple[F64, F64, F64, F64] | None:
        idx = list(active)
        if not idx:
            Zt = -self.Hinv @ self.F
            z0 = -self.Hinv @ self.f
            return Zt, z0, np.zeros((0, self.n)), np.zeros(0)
        if self.theta_only[idx].any():
            return None
        Aa = self.A[idx]
        HA = self.Hinv @ Aa.T
        M = Aa @ HA
        if len(idx) > self.H.shape[0]:
            return None
        ev = np.linalg.eigvalsh(M)
        if ev[0] <= ev[-1] / LICQ_COND:
            return None
        Minv = np.linalg.inv(M)
        Lt = -Minv @ (self.S[idx] + HA.T @ self.F)
        l0 = -Minv @ (self.b[idx] + HA.T @ self.f)
        Zt = -self.Hinv @ (self.F + Aa.T @ Lt)
        z0 = -self.Hinv @ (self.f + Aa.T @ l0)
        return Zt, z0, Lt, l0

    def rows(
        self, active: tuple[int, ...], aff: tuple[F64, F64, F64, F64]
    ) -> tuple[F64, F64, I64] | None:
        """All candidate rows g·t ≤ w of the region (unit norm) and their kinds (rows
        [KIND_*, constraint or box row]), or None if empty. ``aff`` must be
        ``self.affine(active)``; the result is shared (do not modify it)."""
        if active in self._rows_cache:
            return self._rows_cache[active]
        out = self._rows(active, aff)
        if len(self._rows_cache) > 50_000:
            self._rows_cache.clear()
        self._rows_cache[active] = out
        return out

    def _rows(
        self, active: tuple[int, ...], aff: tuple[F64, F64, F64, F64]
    ) -> tuple[F64, F64, I64] | None:
        Zt, z0, Lt, l0 = aff
        is_act = np.zeros(self.m, dtype=bool)
        is_act[list(active)] = True
        inact = np.flatnonzero(~is_act)
        a_in = self.A[inact]
        gp = a_in @ Zt - self.S[inact]
        wp = self.b[inact] - a_in @ z0
        g = np.vstack([gp, -Lt, self.box_g])
        w = np.concatenate([wp, l0, self.box_w])
        act_idx = np.array(active, dtype=np.int64)
        kinds = np.vstack(
            [
                np.stack([np.full(inact.size, KIND_PRIMAL), inact], axis=1),
                np.stack([np.full(act_idx.size, KIND_DUAL), act_idx], axis=1),
                self.box_kinds,
            ]
        )
        nrm = np.linalg.norm(g, axis=1)
        const = nrm < 1e-10
        if (w[const] < -IN_TOL).any():
            return None
        keep = ~const
        g = g[keep] / nrm[keep, None]
        w = w[keep] / nrm[keep]
        return g, w, kinds[keep]


class RegionIndex:
    """Growable store of all regions for vectorised point location: a bounding box per
    region (from its vertices) filters the candidates, padded facet arrays test them."""

    def __init__(self, n: int) -> None:
        self.n = n
        self.k = 16  # facets per region (padded; grows)
        self.cap = 1024
        self.g = np.zeros((self.cap, self.k, n))
        self.w = np.ones((self.cap, self.k))
        self.lo = np.zeros((self.cap, n))
        self.hi = np.zeros((self.cap, n))
        self.nf = np.zeros(self.cap, dtype=np.int64)  # facets of each region
        self.size = 0

    def add(self, g: F64, w: F64, lo: F64, hi: F64) -> None:
        kf = g.shape[0]
        if kf > self.k:
            k2 = max(kf, 2 * self.k)
            g2 = np.zeros((self.cap, k2, self.n))
            w2 = np.ones((self.cap, k2))
            g2[:, : self.k], w2[:, : self.k] = self.g, self.w
            self.g, self.w, self.k = g2, w2, k2
        if self.size == self.cap:
            self.cap *= 2
            for name in ("g", "w", "lo", "hi", "nf"):
                arr = getattr(self, name)
                big = (
                    np.ones((self.cap, *arr.shape[1:]))
                    if name == "w"
                    else np.zeros((self.cap, *arr.shape[1:]), dtype=arr.dtype)
                )
                big[: self.size] = arr
                setattr(self, name, big)
        i = self.size
        self.g[i, :kf] = g
        self.w[i, :kf] = w
        self.lo[i] = lo - 1e-9
        self.hi[i] = hi + 1e-9
        self.nf[i] = kf
        self.size += 1

    def locate(self, pts: F64, tol: float = IN_TOL) -> NDArray[np.int64]:
        """Region index holding each point (rows of pts), -1 if none."""
        out = np.full(pts.shape[0], -1, dtype=np.int64)
        if self.size == 0:
            return out
        lo, hi = self.lo[: self.size], self.hi[: self.size]
        if pts.shape[0] == 1:
            p = pts[0]
            cand = np.flatnonzero((lo <= p).all(axis=1) & (hi >= p).all(axis=1))
            if cand.size:
                ok = (self.g[cand] @ p - self.w[cand]).max(axis=1) <= tol
                if ok.any():
                    out[0] = cand[int(ok.argmax())]
            return out
        # points in chunks sorted by t_0: a chunk spans a short t_0 interval, so only the
        # regions whose boxes overlap it in t_0 are tested (in index order: first wins)
        order = np.argsort(pts[:, 0], kind="stable")
        chunk = max(1, 1_600_000 // self.size)
        for c0 in range(0, pts.shape[0], chunk):
            sel = order[c0 : c0 + chunk]
            p = pts[sel]
            cand = np.flatnonzero((lo[:, 0] <= p[-1, 0]) & (hi[:, 0] >= p[0, 0]))
            if cand.size == 0:
                continue
            lc, hc = lo[cand], hi[cand]
            # bounding-box filter, one dimension at a time in place (no [p, r, n] array)
            inb = p[:, None, 0] >= lc[None, :, 0]
            inb &= p[:, None, 0] <= hc[None, :, 0]
            for d in range(1, self.n):
                inb &= p[:, None, d] >= lc[None, :, d]
                inb &= p[:, None, d] <= hc[None, :, d]
            pi, rj = np.nonzero(inb)
            if pi.size == 0:
                continue
            ri = cand[rj]
            ok = self._inside_pairs(ri, p[pi], tol)
            pi, ri = pi[ok], ri[ok]
            out[sel[pi[::-1]]] = ri[::-1]  # first region wins
        return out

    def _inside_pairs(self, ri: NDArray[np.int64], x: F64, tol: float) -> NDArray[np.bool_]:
        """Is x[i] in region ri[i]? The first PAIR_FACETS rows of every pair are tested
        first, the rest (padding beyond a region's own facets holds anywhere) only for the
        pairs that pass them and have more facets."""
        k0 = min(self.k, PAIR_FACETS)
        viol = np.einsum("pkn,pn->pk", self.g[ri, :k0], x) - self.w[ri, :k0]
        ok: NDArray[np.bool_] = viol.max(axis=1) <= tol
        more = np.flatnonzero(ok & (self.nf[ri] > k0))
        if more.size:
            r2 = ri[more]
            viol = np.einsum("pkn,pn->pk", self.g[r2, k0:], x[more]) - self.w[r2, k0:]
            ok[more] = viol.max(axis=1) <= tol
        return ok
