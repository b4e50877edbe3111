"""Facets of a critical region: its minimal H-representation, facet centres and vertices.

``facets_of`` finds them by vertex enumeration (qhull, from the region's Chebyshev centre),
with Clarabel LPs as the fallback where qhull fails. ``FacetJobs`` runs it for the regions
of an exploration in a forked helper process while the exploration goes on (the same
function on the same data: the same results as computing them in place).
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
from collections import deque
from multiprocessing.connection import Connection

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import HalfspaceIntersection, QhullError

from mca_server.offline.orphans import die_with_parent
from mca_server.offline.qp import LpCounter, chebyshev_ball, solve_lp

F64 = NDArray[np.float64]

VERT_TOL = 1e-8  # a vertex lies on a hyperplane if within this distance
DUP_DECIMALS = 10  # rows [g, w] equal when rounded to this many decimals are one halfspace
NEAR_TOL = 1e-7  # rows [g, w] this close in every entry are near copies (``_facets_by_lp``)


def _unique_rows(v: F64) -> F64:
    """``np.unique(v, axis=0)`` (rows sorted lexicographically, duplicates dropped) by one
    lexsort, without the structured-dtype detour; zeros come out as +0.0."""
    v = v + 0.0  # -0.0 → +0.0: equal rows are bitwise equal
    if v.shape[0] < 2:
        return v
    s = v[np.lexsort(v.T[::-1])]
    keep = np.ones(s.shape[0], dtype=bool)
    keep[1:] = np.any(s[1:] != s[:-1], axis=1)
    out: F64 = s[keep]
    return out


def _facets_by_vertices(g: F64, w: F64, centre: F64) -> tuple[NDArray[np.bool_], F64, F64] | None:
    """Facet mask, facet centres and vertices via qhull, or None if qhull fails."""
    n = g.shape[1]
    try:
        hs = HalfspaceIntersection(np.hstack([g, -w[:, None]]), centre)
    except (QhullError, ValueError):
        return None
    verts = hs.intersections
    if not np.all(np.isfinite(verts)):
        return None
    verts = _unique_rows(np.round(verts, 12))
    slack = verts @ g.T - w  # [v, m]
    if np.max(slack) > 1e-7:
        return None  # inconsistent vertex set
    tight = slack > -VERT_TOL
    counts = tight.sum(axis=0)
    # qhull's non-redundant halfspaces (vertices of the dual hull), confirmed by having at
    # least n vertices on the hyperplane
    mask = np.zeros(g.shape[0], dtype=bool)
    on_hull = {int(i) for facet in hs.dual_facets for i in facet}
    mask[sorted(on_hull)] = True
    mask &= counts >= n
    tw = tight[:, mask].astype(np.float64)
    centres = np.zeros_like(g)
    centres[mask] = (tw.T @ verts) / counts[mask][:, None]
    return mask, centres, verts


def _facets_1d(g: F64, w: F64) -> tuple[NDArray[np.bool_], F64, F64]:
    """One parameter: the region is an interval; its facets are the tightest end rows."""
    a = g[:, 0]
    up, dn = np.nonzero(a > 0)[0], np.nonzero(a < 0)[0]
    hi_j = up[np.argmin(w[up] / a[up])]
    lo_j = dn[np.argmax(w[dn] / a[dn])]
    hi, lo = w[hi_j] / a[hi_j], w[lo_j] / a[lo_j]
    mask = np.zeros(g.shape[0], dtype=bool)
    mask[[hi_j, lo_j]] = True
    centres = np.zeros_like(g)
    centres[hi_j, 0], centres[lo_j, 0] = hi, lo
    return mask, centres, np.array([[lo], [hi]])


def _near_copies(g: F64, w: F64, j: int) -> NDArray[np.bool_]:
    """The rows of ``g t ≤ w`` within ``NEAR_TOL`` of row ``j`` in every entry of [g, w]
    (the same constraint at several steps of the horizon, apart by rounding), row j too."""
    gw = np.hstack([g, w[:, None]])
    out: NDArray[np.bool_] = np.max(np.abs(gw - gw[j]), axis=1) <= NEAR_TOL
    return out


def _facets_by_lp(g: F64, w: F64) -> tuple[NDArray[np.bool_], F64]:
    """Facet mask and facet centres with Clarabel LPs (fallback). A row is a facet if the
    region grows when it is relaxed; its near copies (``_near_copies``) are relaxed with it,
    since each copy alone is held by the others and every copy would be dropped, and they
    are left out of its facet-centre LP, which they would squeeze to a radius of ~0. The
    rows of a facet group are all kept: near copies are redundant to ~1e-10, a dropped
    facet enlarges the region and its law is then applied where it is wrong."""
    m, n = g.shape
    mask = np.zeros(m, dtype=bool)
    centres = np.zeros_like(g)
    for j in range(m):
        copies = _near_copies(g, w, j)
        w2 = w.copy()
        w2[copies] += 1.0
        res = solve_lp(-g[j], g, w2)
        if res.status == "optimal" and -res.value > w[j] + 1e-8:
            # centre of the facet: Chebyshev ball of the facet inside its hyperplane
            others = np.flatnonzero(~copies)
            ge = np.vstack([g[others], g[j : j + 1], -g[j : j + 1]])
            we = np.concatenate([w[others], [w[j], -w[j]]])
            norms = np.linalg.norm(g[others] - np.outer(g[others] @ g[j], g[j]), axis=1)
            aub = np.zeros((ge.shape[0] + 1, n + 1))
            aub[:, :n] = np.vstack([ge, np.zeros((1, n))])
            aub[: len(others), n] = norms
            aub[-1, n] = -1.0
            c = np.zeros(n + 1)
            c[n] = -1.0
            r2 = solve_lp(c, aub, np.concatenate([we, [0.0]]))
            if r2.status == "optimal" and r2.x[n] > 1e-10:
                mask[j] = True
                centres[j] = r2.x[:n]
    return mask, centres


FacetResult = tuple[NDArray[np.bool_], F64, F64 | None, bool, int]
"""Facet mask, facet centres, vertices (None: qhull failed), qhull failed, LPs used."""

Ball = tuple[F64, float] | None
"""Chebyshev centre and radius (``qp.chebyshev_ball``), None if the LP found none."""


def _distinct_rows(g: F64, w: F64) -> NDArray[np.int64]:
    """The rows of ``g t ≤ w`` that are not a repeat of an earlier row (a constraint that
    appears twice, e.g. at two steps of the horizon, is one halfspace): their indices."""
    key = np.round(np.hstack([g, w[:, None]]), DUP_DECIMALS) + 0.0
    _, first = np.unique(key, axis=0, return_index=True)
    return np.sort(first)


def facets_of(g: F64, w: F64, centre: F64) -> FacetResult:
    """The facets of {t : g t ≤ w} around its Chebyshev centre (qhull, LPs as fallback).
    Repeated rows are one halfspace: only the first of them can be a facet (the LP test of
    one copy would find it redundant because of the other, and drop every copy)."""
    lp0 = LpCounter.lps
    keep = _distinct_rows(g, w)
    gk, wk = g[keep], w[keep]
    res = _facets_1d(gk, wk) if g.shape[1] == 1 else _facets_by_vertices(gk, wk, centre)
    failed = res is None
    if res is None:
        mask_k, fcent_k = _facets_by_lp(gk, wk)
        verts = None
    else:
        mask_k, fcent_k, verts = res
    mask = np.zeros(g.shape[0], dtype=bool)
    mask[keep] = mask_k
    fcent = np.zeros_like(g)
    fcent[keep] = fcent_k
    return mask, fcent, verts, failed, LpCounter.lps - lp0 if failed else 0


def ball_and_facets(g: F64, w: F64, ball: Ball | None) -> tuple[Ball, FacetResult | None, int]:
    """(Chebyshev ball, facets or None if there is no ball, LPs used): the ball is
    computed here when ``ball`` is None (a region known to be full-dimensional whose LP
    was left to the helper), else taken as given."""
    lp0 = LpCounter.lps
    if ball is None:
        ball = chebyshev_ball(g, w, r_max=1.0)
    if ball is None:
        return None, None, LpCounter.lps - lp0
    mask, fcent, verts, failed, _lps = facets_of(g, w, ball[0])
    return ball, (mask, fcent, verts, failed, 0), LpCounter.lps - lp0


def _facet_worker(conn: Connection, parent_pid: int) -> None:
    """Helper process: facets of every batch of regions received, sent back in order."""
    die_with_parent(parent_pid)
    while True:
        batch = conn.recv()
        if batch is None:
            conn.close()
            return
        conn.send([(idx, ball_and_facets(g, w, ball)) for idx, g, w, ball in batch])


def _can_fork() -> bool:
    """A helper can be forked (not from a daemonic process, which may not have children)."""
    methods = multiprocessing.get_all_start_methods()
    return "fork" in methods and not multiprocessing.current_process().daemon


class FacetJobs:
    """The facets of new regions (qhull), computed in a forked helper process while the
    exploration goes on: the same function on the same data, so the same results as
    computing them here (which is what happens without a helper). Regions are sent in
    batches of at most BATCH regions or BATCH_BYTES of data, and at most MAX_IN_FLIGHT
    batches are unanswered: the requests in flight fit in the pipe, so the main process
    never blocks sending while the helper blocks sending its answers."""

    BATCH = 16
    BATCH_BYTES = 32_768
    MAX_IN_FLIGHT = 2
    TIMEOUT_S = 60.0  # an answer taking longer than this: the helper is given up

    def __init__(self, helper: bool) -> None:
        self.buffer: list[tuple[int, F64, F64, Ball | None]] = []
        self.buffer_bytes = 0
        self.in_flight: deque[list[int]] = deque()
        self.inputs: dict[int, tuple[F64, F64, Ball | None]] = {}
        self.done: dict[int, tuple[Ball, FacetResult | None, int]] = {}
        self.conn: Connection | None = None
        self.proc: multiprocessing.process.BaseProcess | None = None
        if helper and _can_fork():
            try:
                ctx = multiprocessing.get_context("fork")
                mine, theirs = ctx.Pipe()
                self.proc = ctx.Process(
                    target=_facet_worker, args=(theirs, os.getpid()), daemon=True
                )
                self.proc.start()
                theirs.close()
                self.conn = mine
            except OSError:
                self.conn, self.proc = None, None

    @property
    def helper(self) -> bool:
        """True while a helper process does the work."""
        return self.conn is not None

    def submit(self, idx: int, g: F64, w: F64, ball: Ball | None) -> None:
        """Queue region idx: its facets, and its Chebyshev ball too if ``ball`` is None
        (computed now if there is no helper)."""
        if self.conn is None:
            self.done[idx] = self._here(g, w, ball)
            return
        self.inputs[idx] = (g, w, ball)
        self.buffer.append((idx, g, w, ball))
        self.buffer_bytes += g.nbytes + w.nbytes
        if len(self.buffer) >= self.BATCH or self.buffer_bytes >= self.BATCH_BYTES:
            self._flush()

    def get(self, idx: int) -> tuple[Ball, FacetResult | None, int]:
        """(ball, facets, LPs the helper used) of region idx (waits for the helper if
        needed); the LPs are 0 where they were counted in this process."""
        if idx not in self.done and any(item[0] == idx for item in self.buffer):
            self._flush()
        while idx not in self.done:
            self._receive()
        self.inputs.pop(idx, None)
        return self.done.pop(idx)

    def _flush(self) -> None:
        if not self.buffer:
            return
        while self.conn is not None and len(self.in_flight) >= self.MAX_IN_FLIGHT:
            self._receive()
        batch, self.buffer, self.buffer_bytes = self.buffer, [], 0
        if self.conn is None:  # the helper is gone
            self._compute_here([idx for idx, *_ in batch])
            return
        try:
            self.conn.send(batch)
            self.in_flight.append([idx for idx, *_ in batch])
        except (OSError, ValueError):
            self._broken([idx for idx, *_ in batch])

    def _receive(self) -> None:
        if not self.in_flight:
            raise RuntimeError("facet jobs: waiting for a region that was never submitted")
        if self.conn is None:
            self._compute_here([i for batch in self.in_flight for i in batch])
            self.in_flight.clear()
            return
        try:
            if not self.conn.poll(self.TIMEOUT_S):
                raise TimeoutError  # a hung helper is treated like a dead one
            out = self.conn.recv()
        except (EOFError, OSError):
            self._broken([])
            return
        self.in_flight.popleft()
        self.done.update(out)

    def _broken(self, extra: list[int]) -> None:
        """The helper died: everything not answered is computed here."""
        self.close()
        pending = [i for batch in self.in_flight for i in batch] + extra
        self.in_flight.clear()
        self._compute_here(pending)

    def _compute_here(self, ids: list[int]) -> None:
        for idx in ids:
            self.done[idx] = self._here(*self.inputs[idx])

    @staticmethod
    def _here(g: F64, w: F64, ball: Ball | None) -> tuple[Ball, FacetResult | None, int]:
        out_ball, res, _lps = ball_and_facets(g, w, ball)
        return out_ball, res, 0  # LPs counted in this process already

    def close(self) -> None:
        conn, proc, self.conn, self.proc = self.conn, self.proc, None, None
        if conn is not None:
            with contextlib.suppress(OSError, ValueError):
                conn.send(None)
            conn.close()
        if proc is not None:
            proc.join(timeout=1.0)  # it exits at once unless it was still busy (an error)
            if proc.is_alive():
                proc.kill()
                proc.join()
