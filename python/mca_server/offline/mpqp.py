"""Multi-parametric QP solver: graph-based active-set exploration with a coverage proof.

Algorithm (details and the coverage argument in ``docs/formulation.md``):

1. Work in a normalised problem: θ = c + D·t with t ∈ [-1, 1]^n, z = D_z·y with the inputs
   scaled by their limits, constraint rows of unit norm. Tolerances are then scale-free.
2. A *critical region* is an optimal active set 𝒜 with LICQ; its KKT system gives the affine
   primal/dual solution y(t), λ(t) and the region {t : primal rows of the inactive set hold,
   λ(t) ≥ 0, t in the box}. Redundant rows are removed by vertex enumeration (qhull, from
   the Chebyshev centre found with a Clarabel LP), with Clarabel LPs as the fallback.
3. Exploration: from every facet that is not a box facet, step a distance ε across its
   centre. The combinatorial neighbour (𝒜 ∪ {j} across a primal facet, 𝒜 ∖ {i} across a
   multiplier facet) is tried first; if it does not hold the point (degenerate facet, LICQ
   failure, weakly active constraint), Clarabel solves the QP at that point and its optimal
   active set (strongly active rows, repaired by adding weakly active ones) is taken.
   A point where Clarabel reports infeasibility marks the facet as a feasible-set boundary.
4. Coverage certificate: every facet step ends in a region or at an infeasible point, and a
   dense seeded random sample of the box is located; every feasible point outside all
   regions seeds a new exploration until none is left.

The facets of a new region (qhull, step 2) are needed only when the region is explored,
so with ``helper=True`` they are computed in a forked helper process meanwhile (the same
function on the same data: the same regions in the same order); a point known to satisfy
every candidate row of an unfinished region is inside it without waiting for its facets.
So is the Chebyshev LP of a region shown full-dimensional by a ball of radius ``DEEP`` ≫
``R_MIN`` around a probe point (the LP would accept it; if Clarabel fails on it after all,
the exploration is repeated with every LP solved on the spot).
"""

from __future__ import annotations

import sys
import time
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mca_server.errors import BuildError
from mca_server.offline.facets import FacetJobs
from mca_server.offline.mirror import MirrorImages
from mca_server.offline.mpqp_regions import (
    DEEP,
    IN_TOL,
    KIND_BOX,
    KIND_NAMES,
    PROBE_STEP,
    R_MIN,
    STEP,
    RegionIndex,
    Scaled,
    hyperplane_keys,
)
from mca_server.offline.mpqp_regions import Region as Region
from mca_server.offline.problem import MpQp
from mca_server.offline.progress import Progress
from mca_server.offline.qp import LpCounter, chebyshev_ball

F64 = NDArray[np.float64]


class _DeferredLpError(Exception):
    """A Chebyshev LP left to the helper failed although its region holds a ball (a
    Clarabel failure): the exploration is repeated with every LP solved on the spot."""


@dataclass
class MpQpSolution:
    regions: list[Region]
    stats: dict[str, Any]


class Explorer:
    """State of one exploration (see module docstring)."""

    def __init__(
        self, p: MpQp, *, progress: bool | None = None, seed: int = 0, coverage_points: int = 20_000
    ) -> None:
        self.p = p
        self.s = Scaled(p)
        self.rng = np.random.default_rng(seed)
        self.coverage_points = coverage_points
        self.regions: list[Region] = []
        self.by_active: dict[tuple[int, ...], int] = {}
        self.rejected: set[tuple[int, ...]] = set()
        self.boundary: set[tuple[float, ...]] = set()  # hyperplanes proven to bound K
        self.index = RegionIndex(self.s.n)
        self.queue: deque[int] = deque()
        # regions whose facets are still being computed: (affine law, rows g, w, kinds)
        self._unfinished: dict[int, tuple[Any, F64, F64, list[tuple[str, int]]]] = {}
        self._boxes: dict[int, tuple[F64, F64]] = {}  # bounding boxes (t) not yet indexed
        self.facet_jobs = FacetJobs(helper=False)
        self.defer_lps = False
        self.mirrors = MirrorImages(self.s)  # θ ↦ −θ (docs/formulation.md §5)
        show = sys.stderr.isatty() if progress is None else progress
        self.bar = Progress(show)
        self.stats: dict[str, Any] = {
            "qhull_fallbacks": 0,
            "lower_dim_dropped": 0,
            "facet_steps": 0,
            "steps_by_neighbour": 0,
            "steps_by_qp": 0,
            "boundary_facets": 0,
            "licq_failures": 0,
            "coverage_seeds": 0,
            "unresolved_points": 0,
            "steps_unresolved": 0,
            "mirrored": 0,
        }

    # -- active-set identification at a point ---------------------------------------
    def active_at(self, t: F64) -> tuple[int, ...] | str | None:
        """Optimal active set at t (tuple), "infeasible", or None if unresolved."""
        status, _y, lam, slack = self.s.solve(t)
        if status == "infeasible":
            return "infeasible"
        if status != "optimal":
            return None
        scale = max(1.0, float(np.max(lam)))
        strong: list[int] = np.flatnonzero(lam > 1e-6 * scale).tolist()
        by_slack = np.argsort(slack)
        is_strong = set(strong)
        weak = [i for i in by_slack[slack[by_slack] < 1e-6].tolist() if i not in is_strong]
        cands: list[tuple[int, ...]] = [tuple(strong)]
        for k in range(1, len(weak) + 1):
            cands.append(tuple(sorted(strong + weak[:k])))
        for i in sorted(strong, key=lambda i: lam[i]):
            cands.append(tuple(j for j in strong if j != i))
        for act in cands:
            if self._holds(act, t):
                return act
        return None

    def _holds(self, act: tuple[int, ...], t: F64, tol: float = IN_TOL) -> bool:
        aff = self.s.affine(act)
        if aff is None:
            return False
        rows = self.s.rows(act, aff)
        if rows is None:
            return False
        g, w, _ = rows
        return bool((g @ t - w).max() <= tol)

    # -- region construction --------------------------------------------------------
    def add_region(self, act: tuple[int, ...], probe: tuple[F64, F64] | None = None) -> int | None:
        """Build and store the region of act; None if empty/lower-dimensional/LICQ fails.
        ``probe`` (point, direction): where a point deep inside the region may be found."""
        if act in self.by_active:
            return self.by_active[act]
        if act in self.rejected:
            return None
        aff = self.s.affine(act)
        rows = self.s.rows(act, aff) if aff is not None else None
        if aff is None:
            self.stats["licq_failures"] += 1
        if rows is None:
            self.rejected.add(act)
            return None
        g, w, kind_rows = rows
        # rows the box alone proves redundant (max over the box of g·t is Σ|g|)
        box_red = np.abs(g).sum(axis=1) <= w - 1e-9
        box_red[kind_rows[:, 0] == KIND_BOX] = False
        keep = ~box_red
        g, w = g[keep], w[keep]
        kinds = [(KIND_NAMES[c], int(i)) for c, i in kind_rows[keep].tolist()]
        ball = None
        if not self._deep_inside(g, w, probe):
            ball = chebyshev_ball(g, w, r_max=1.0)
            if ball is None or ball[1] < R_MIN:
                self.stats["lower_dim_dropped"] += 1
                self.rejected.add(act)
                return None
        idx = len(self.regions)
        empty = np.zeros((0, self.s.n + 1))
        self.regions.append(Region(act, empty, empty, None, np.zeros(self.s.n), 0.0))
        self.by_active[act] = idx
        self._unfinished[idx] = (aff, g, w, kinds)
        self.facet_jobs.submit(idx, g, w, ball)
        self.queue.append(idx)
        self._add_mirror(idx)
        return idx

    def _add_mirror(self, idx: int) -> None:
        """Register the mirror image of region idx (``offline/mirror.py``); not explored."""
        act = self.regions[idx].active
        m_act = self.mirrors.active_set(act)
        if m_act is None or m_act == act or m_act in self.by_active or m_act in self.rejected:
            return
        m_idx = len(self.regions)
        empty = np.zeros((0, self.s.n + 1))
        self.regions.append(Region(m_act, empty, empty, None, np.zeros(self.s.n), 0.0))
        self.by_active[m_act] = m_idx
        self.mirrors.register(m_idx, idx)
        self.stats["mirrored"] += 1

    def _deep_inside(self, g: F64, w: F64, probe: tuple[F64, F64] | None) -> bool:
        """True if a ball of radius DEEP (≫ R_MIN) around a probe point lies in
        {t : g t ≤ w} (unit rows): the region is then full-dimensional whatever its
        Chebyshev LP gives, and the LP is left to the helper (``_DeferredLpError`` if it
        fails after all). Only with a helper and ``defer_lps``."""
        if probe is None or not (self.defer_lps and self.facet_jobs.helper):
            return False
        t = np.clip(probe[0] + PROBE_STEP * probe[1], -1.0, 1.0)
        return bool((w - g @ t).min() >= DEEP)

    def _finish(self, idx: int) -> None:
        """Complete region idx from its facets (computed by the facet jobs; a mirror from
        the region it mirrors)."""
        orig = self.mirrors.of.get(idx)
        if orig is not None:
            self._finish(orig)  # finishes its mirror with it
            return
        if idx not in self._unfinished:
            return
        aff, g, w, kinds = self._unfinished.pop(idx)
        ball, res, helper_lps = self.facet_jobs.get(idx)
        LpCounter.lps += helper_lps
        if ball is None or ball[1] < R_MIN or res is None:
            raise _DeferredLpError(idx)  # cannot be: the region holds a ball of radius DEEP
        region = self.regions[idx]
        region.centre, region.radius_t = self.s.to_theta(ball[0]), ball[1]
        mask, fcent, verts, failed, _lps = res
        if failed:
            self.stats["qhull_fallbacks"] += 1
        mask = mask.copy()
        # merge coincident facets (same hyperplane from several rows): keep one, remember
        # every row on it (the neighbour across changes all of them)
        first: dict[tuple[float, ...], int] = {}
        merged: dict[int, list[tuple[str, int]]] = {}
        on = np.nonzero(mask)[0]
        keys = np.round(np.hstack([g[on], w[on, None]]), 9).tolist()
        for j, row in zip(on, keys, strict=True):
            key = tuple(row)
            if key in first:
                mask[j] = False
                merged[first[key]].append(kinds[j])
            else:
                first[key] = int(j)
                merged[int(j)] = [kinds[j]]
        fk = [merged[int(j)] for j in np.nonzero(mask)[0]]
        g, w, fcent = g[mask], w[mask], fcent[mask]
        region.facets, region.law, region.vertices = self._physical(aff, g, w, verts)
        region.g_t, region.w_t, region.kinds, region.centres_t = g, w, fk, fcent
        region.hkeys = hyperplane_keys(g, w)
        if verts is None:
            self._boxes[idx] = (-np.ones(self.s.n), np.ones(self.s.n))
        else:
            self._boxes[idx] = (verts.min(axis=0), verts.max(axis=0))
        m_idx = self.mirrors.image.pop(idx, None)
        if m_idx is not None:
            self.mirrors.fill(self.regions[m_idx], self.regions[idx])
            lo, hi = self._boxes[idx]
            self._boxes[m_idx] = (-hi, -lo)

    def _sync_index(self) -> None:
        """Finish every region and add the new ones to the point-location index, in order."""
        for idx in range(self.index.size, len(self.regions)):
            self._finish(idx)
            lo, hi = self._boxes.pop(idx)
            self.index.add(self.regions[idx].g_t, self.regions[idx].w_t, lo, hi)

    def _physical(self, aff: Any, g: F64, w: F64, verts: F64 | None) -> tuple[F64, F64, F64 | None]:
        """Facets [a, c] (unit-norm rows), law [F, g] and vertices of a region in θ."""
        s = self.s
        a = g / s.d[None, :]
        c = w + a @ s.c
        nrm = np.linalg.norm(a, axis=1)
        facets = np.hstack([a / nrm[:, None], (c / nrm)[:, None]])
        Zt, z0 = aff[0][: s.n_u], aff[1][: s.n_u]
        du = s.dz[: s.n_u]
        Fl = du[:, None] * Zt / s.d[None, :]
        gl = du * z0 - Fl @ s.c
        law = np.hstack([Fl, gl[:, None]])
        v_phys = None if verts is None else s.c + verts * s.d
        return np.ascontiguousarray(facets), np.ascontiguousarray(law), v_phys

    # -- exploration ------------------------------------------------------------------
    def seed_at(self, t: F64) -> bool:
        """Start from a point: returns True if a new region was added."""
        for attempt in range(5):
            tp = t if attempt == 0 else np.clip(t + self.rng.normal(0, 1e-6, t.shape), -1, 1)
            act = self.active_at(tp)
            if act == "infeasible":
                return False
            if isinstance(act, tuple):
                before = len(self.regions)
                if self.add_region(act) is not None and len(self.regions) > before:
                    return True
                if act in self.by_active:
                    return False
        return False

    def _step(self, region: Region, j: int) -> None:
        on_facet = region.kinds[j]
        if any(kind == "b" for kind, _ in on_facet):
            return
        self.stats["facet_steps"] += 1
        gj = region.g_t[j]
        t_cross = region.centres_t[j] + STEP * gj
        if (np.abs(t_cross) > 1.0).any():
            t_cross = np.clip(t_cross, -1.0, 1.0)
            if gj @ t_cross - region.w_t[j] <= 0:
                return  # the facet meets the box there; nothing lies across inside it
        hkey = region.hkeys[j]
        if hkey in self.boundary:
            self.stats["boundary_facets"] += 1
            return
        act = region.active
        adds = {i for kind, i in on_facet if kind == "p"}
        drops = {i for kind, i in on_facet if kind == "d"}
        guess = tuple(sorted((set(act) - drops) | adds))
        guesses = [guess]
        if len(adds) == 1 and act and self.s.affine(guess) is None:
            # LICQ fails for 𝒜 ∪ {j}: A_j is in the span of the active rows (e.g. parallel to
            # one); the neighbour exchanges j for a row of that combination
            (jj,) = adds
            coef = self.s.span_coefficients(act, jj)
            guesses += [
                tuple(sorted((set(act) - {k}) | {jj}))
                for k, ck in zip(act, coef, strict=True)
                if abs(ck) > 1e-9
            ]
        for k, cand in enumerate(guesses):
            centre = region.centres_t[j] if k == 0 else None
            if self._try_neighbour(cand, centre, t_cross, probe=(t_cross, gj)):
                return
        # fallback: Clarabel at the point across, its optimal active set
        self.stats["steps_by_qp"] += 1
        found = self.active_at(t_cross)
        if found == "infeasible":
            self.stats["boundary_facets"] += 1
            self.boundary.add(hkey)
            return
        if isinstance(found, tuple):
            r = self.by_active.get(found)
            if r is None:
                r = self.add_region(found)
            if r is not None and self._inside(r, t_cross):
                return
        t_far = np.clip(t_cross + 10 * STEP * gj, -1.0, 1.0)
        found = self.active_at(t_far)
        if isinstance(found, tuple) and (
            found in self.by_active or self.add_region(found) is not None
        ):
            return
        if found != "infeasible":
            # t_cross is on a lower-dimensional piece (dropped) or already covered by another
            # region; a hole left here would be found by the sampling certificate
            self.stats["steps_unresolved"] += 1

    def _try_neighbour(
        self,
        cand: tuple[int, ...],
        centre: F64 | None,
        t_cross: F64,
        probe: tuple[F64, F64] | None = None,
    ) -> bool:
        """True if the region of cand holds t_cross (adding it if new)."""
        known = self.by_active.get(cand)
        if known is not None:
            return self._inside(known, t_cross)
        if cand in self.rejected:
            return False
        if not (
            self._holds(cand, t_cross)
            or (centre is not None and self._holds(cand, centre, tol=1e-8))
        ):
            return False
        r = self.add_region(cand, probe)
        if r is None:
            return False
        self.stats["steps_by_neighbour"] += 1
        return self._inside(r, t_cross)

    def _inside(self, r: int, t: F64) -> bool:
        orig = self.mirrors.of.get(r)
        if orig is not None:
            return self._inside(orig, -t)
        pending = self._unfinished.get(r)
        if pending is not None:
            # the facets are among these rows: holding them all is holding the facets
            if (pending[1] @ t - pending[2]).max() <= IN_TOL:
                return True
            self._finish(r)
        reg = self.regions[r]
        return bool((reg.g_t @ t - reg.w_t).max() <= IN_TOL)

    def drain(self) -> None:
        while self.queue:
            r = self.queue.popleft()
            self._finish(r)
            region = self.regions[r]
            for j in range(len(region.kinds)):
                self._step(region, j)
            self.bar.show(
                f"regions {len(self.regions)}, queue {len(self.queue)}, "
                f"LPs {LpCounter.lps - self._lp0}, QPs {self.s.qp.solves}"
            )

    def run(self, *, helper: bool = False, defer_lps: bool = True) -> MpQpSolution:
        """Explore; with ``helper``, the facets of new regions are computed in a forked
        helper process meanwhile (same results, see ``facets.FacetJobs``), and with
        ``defer_lps`` also the Chebyshev LPs of regions known to be full-dimensional
        (``_deep_inside``; raises ``_DeferredLpError`` if one fails)."""
        self.facet_jobs = FacetJobs(helper=helper)
        self.defer_lps = defer_lps
        try:
            return self._run()
        finally:
            self.facet_jobs.close()

    def _run(self) -> MpQpSolution:
        t0 = time.perf_counter()
        self._lp0 = LpCounter.lps
        n = self.s.n
        start = self.rng.uniform(-1e-3, 1e-3, n)
        if not self.seed_at(start):
            # origin infeasible: look for any feasible point
            for t in self.rng.uniform(-1, 1, (2000, n)):
                if self.seed_at(t):
                    break
        self.drain()
        # coverage certificate by dense sampling, repeated until nothing is left
        rounds = 0
        n_checked = 0
        n_infeasible = 0
        while True:
            rounds += 1
            pts = self.rng.uniform(-1.0, 1.0, (self.coverage_points, n))
            self._sync_index()
            where = self.index.locate(pts)
            missing = pts[where < 0]
            n_checked += pts.shape[0]
            new = 0
            n_before = len(self.regions)
            for t in missing:
                self._sync_index()
                if len(self.regions) > n_before and int(self.index.locate(t[None, :])[0]) >= 0:
                    continue
                act = self.active_at(t)
                if act == "infeasible":
                    n_infeasible += 1
                    continue
                if self.seed_at(t):
                    new += 1
                    self.stats["coverage_seeds"] += 1
                    self.drain()
                else:
                    self._sync_index()
                    if int(self.index.locate(t[None, :])[0]) < 0:
                        self.stats["unresolved_points"] += 1
            if new == 0 or rounds >= 20:
                break
        self._sync_index()
        if not self.regions:
            raise BuildError(f"axis '{self.p.axis}': the mp-QP is infeasible on the whole box")
        n_facets = sum(r.facets.shape[0] for r in self.regions)
        self.stats.update(
            {
                "regions": len(self.regions),
                "facets": n_facets,
                "lps": LpCounter.lps - self._lp0,
                "qps": self.s.qp.solves,
                "coverage_rounds": rounds,
                "coverage_points": n_checked,
                "coverage_infeasible": n_infeasible,
                "time_s": time.perf_counter() - t0,
            }
        )
        self.bar.done(
            f"{len(self.regions)} regions, {n_facets} facets, {self.stats['lps']} LPs, "
            f"{self.stats['qps']} QPs, {self.stats['time_s']:.2f} s"
        )
        return MpQpSolution(self.regions, self.stats)


def solve_mpqp(
    p: MpQp,
    *,
    progress: bool | None = None,
    seed: int = 0,
    coverage_points: int = 20_000,
    helper: bool = False,
) -> MpQpSolution:
    """All full-dimensional critical regions of ``p`` covering its feasible parameter set.
    ``helper``: compute the facets of new regions in a forked helper process (uses a second
    core; the same regions in the same order either way; keep False in a process that has
    other threads)."""
    try:
        explorer = Explorer(p, progress=progress, seed=seed, coverage_points=coverage_points)
        return explorer.run(helper=helper)
    except _DeferredLpError:  # the same exploration with every LP solved on the spot
        explorer = Explorer(p, progress=progress, seed=seed, coverage_points=coverage_points)
        return explorer.run(helper=helper, defer_lps=False)
