"""The best tracking a *causal* cueing algorithm could reach on a family of drives that begin
alike: a lower bound without the preview of ``bound``.

``bound.at_rest_bound`` still knows the whole drive after its onset. On a braking it knows
when the car will stop, and it spends the rail's velocity for exactly that long. A causal
algorithm cannot: until the first tick where two drives differ it sees the same input, so it
commands the same motion on both (non-anticipativity). For a family of drives (the
*members*), one convex problem over all members at the 1 kHz tick, per translational axis,
solved with Clarabel:

    minimise  Σ_i w_i · Σ_k (a_ik + s_ik − f_ik)² / (n_i · c_i²)
    subject to  each member's rail and tilt limits of ``bound``, at rest until its onset
                a_ik = a_jk and s_ik = s_jk  for every tick k before members i and j differ
                (with ``margin``)  min(0, f_ik) − m ≤ a_ik + s_ik ≤ max(0, f_ik) + m

``c_i`` normalises member i (the caller's figure, e.g. the tuned washout's ``rmse_sf``), so
the objective is the weighted mean of the squared ratios ``r_i = RMSE_i / c_i``. The optional
``margin`` is the cue guard of ``cueing.<axis>.cue_margin`` (docs/saturation.md §1): no cue
beyond the vehicle's own signal or against it by more than ``m``.

For any weights ``w`` (≥ 0, summing to 1), ``min Σ w_i r_i² ≤ min max_i r_i²``. So the square
root of the weighted optimum is a lower bound on the worst ratio over the family of *any*
causal algorithm that keeps the limits (and the guard, with ``margin``). The rounds move
weight to the worst members (multiplicative updates); every round's figure is a valid bound
and the best is kept. The members' own RMSEs at that optimum show how a causal optimum
shares the error among them. Nothing here models the braking condition eq. (12) or
perception: they could only raise the bound.

``stretched`` makes a family from one drive: its input held for ``delta_s`` more at a split
time (``delta_s > 0``) or with the ``−delta_s`` before the split removed (``delta_s < 0``).
That gives a longer or a shorter sustained phase, identical up to the change: the same
braking from a higher or a lower speed. ``ended`` makes a family from a manoeuvre of several
lobes (a double lane change, a slalom): the drive ending before each later lobe
(``lobe_ends``), its input held from there. A single lane change and a double one start
alike, and a causal algorithm cannot tell them apart until the third lobe begins.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from mca_server.config import Config
from mca_server.fidelity import bound, rail_lp

FloatArray = NDArray[np.float64]
#: The weight update of a round: w_i ← w_i · exp(STEP · (r_i² − mean r²)).
STEP = 4.0


@dataclass(frozen=True)
class FamilyBound:
    worst_ratio_floor: float  # no causal algorithm has a smaller worst ratio over the family
    rmse: tuple[float, ...]  # each member's RMSE (surge and sway) at the best round's optimum
    weights: tuple[float, ...]  # the best round's weights


def stretched(vehicle: FloatArray, t_split_s: float, delta_s: float) -> FloatArray:
    """``vehicle`` (rows t, ax, ay, az, p, q, r on a uniform grid) with its row at
    ``t_split_s`` repeated for ``delta_s`` (> 0), or the ``−delta_s`` before it removed (< 0);
    the time column is rebuilt on the same grid."""
    dt_s, ks = _tick(vehicle, t_split_s)
    k = round(abs(delta_s) / dt_s)
    if not 0 < ks < len(vehicle) or (delta_s < 0 and k >= ks):
        raise ValueError(f"split {t_split_s} s with {delta_s:+} s is outside the drive")
    if delta_s >= 0:
        rows = np.vstack([vehicle[:ks], np.repeat(vehicle[ks : ks + 1], k, axis=0), vehicle[ks:]])
    else:
        rows = np.vstack([vehicle[: ks - k], vehicle[ks:]])
    rows[:, 0] = vehicle[0, 0] + dt_s * np.arange(len(rows))
    return rows


def sustained_phase(vehicle: FloatArray) -> tuple[float, float]:
    """``(split_s, length_s)`` of a drive's longest sustained phase, to stretch: on the axis
    (surge or sway) with the larger peak, the longest run of ticks at ≥ 80 % of that peak;
    the split is the run's last tick within 2 % of the run's median."""
    t = vehicle[:, 0]
    f, peak = _dominant(vehicle)
    strong = np.abs(f) >= 0.8 * peak
    edges = np.flatnonzero(np.diff(np.concatenate([[0], strong.astype(int), [0]])))
    runs = list(zip(edges[::2], edges[1::2], strict=True))  # [start, end) of each run
    k0, k1 = max(runs, key=lambda r: r[1] - r[0])
    level = float(np.median(f[k0:k1]))
    near = k0 + np.flatnonzero(np.abs(f[k0:k1] - level) <= 0.02 * abs(level))
    return float(t[int(near[-1])]), float(t[k1 - 1] - t[k0])


def _tick(vehicle: FloatArray, t_s: float) -> tuple[float, int]:
    """The drive's tick (s) and the row at ``t_s``."""
    dt_s = float(np.median(np.diff(vehicle[:, 0])))
    return dt_s, round((t_s - vehicle[0, 0]) / dt_s)


def ended(vehicle: FloatArray, t_end_s: float) -> FloatArray:
    """``vehicle`` with its row at ``t_end_s`` held from there to the drive's end (the same
    length): the drive stops changing at ``t_end_s``."""
    _, k = _tick(vehicle, t_end_s)
    if not 0 < k < len(vehicle) - 1:
        raise ValueError(f"end {t_end_s} s is outside the drive")
    rows = vehicle.copy()
    rows[k + 1 :, 1:] = vehicle[k, 1:]
    return rows


def _dominant(vehicle: FloatArray) -> tuple[FloatArray, float]:
    """The surge or sway force with the larger peak, and that peak."""
    col = max((c for _, _, c in bound.AXES), key=lambda c: float(np.max(np.abs(vehicle[:, c]))))
    f = vehicle[:, col]
    peak = float(np.max(np.abs(f)))
    if peak == 0.0:
        raise ValueError("the drive has no surge or sway motion")
    return f, peak


def lobe_ends(vehicle: FloatArray, level: float = 0.3, min_lobe_s: float = 0.05) -> list[float]:
    """Where the drive could end before each of its later lobes. A lobe is a run of at
    least ``min_lobe_s`` at ≥ ``level`` of the peak force with one sign, on the axis with the
    larger peak. Between two lobes the end is the last tick whose |f| is within 2 % of the
    peak of the least |f| there: the zero crossing, or the end of a quiet gap, so that the
    ended drive holds (nearly) no force and shares the most with the drive."""
    f, peak = _dominant(vehicle)
    sign = np.where(np.abs(f) >= level * peak, np.sign(f), 0.0)
    change = np.flatnonzero(np.diff(sign)) + 1
    starts = np.concatenate([[0], change])
    stops = np.concatenate([change, [len(f)]])
    dt_s = float(np.median(np.diff(vehicle[:, 0])))
    lobes = [
        (int(a), int(b))
        for a, b in zip(starts, stops, strict=True)
        if sign[a] != 0.0 and (b - a) * dt_s >= min_lobe_s
    ]
    out = []
    for (_, end0), (start1, _) in itertools.pairwise(lobes):
        gap = np.abs(f[end0:start1])
        k = end0 + int(np.flatnonzero(gap <= gap.min() + 0.02 * peak)[-1])
        out.append(float(vehicle[k, 0]))
    return out


def divergence(u: FloatArray, v: FloatArray) -> int:
    """The first row where two inputs (rows of the input columns) differ."""
    m = min(len(u), len(v))
    diff = np.flatnonzero(np.any(u[:m] != v[:m], axis=1))
    return int(diff[0]) if diff.size else m


def _tree(shared: FloatArray) -> list[tuple[int, int]]:
    """The edges of a maximum spanning tree of the shared-prefix lengths. Prefixes nest
    (i, j sharing d and j, l sharing e share min(d, e)), so equal moves along the tree's
    edges give equal moves between every pair as long as they share their input."""
    m = len(shared)
    inside, edges = {0}, []
    while len(inside) < m:
        i, j = max(
            ((a, b) for a in inside for b in range(m) if b not in inside),
            key=lambda e: shared[e[0], e[1]],
        )
        edges.append((i, j))
        inside.add(j)
    return edges


def _axis_sse(
    fs: Sequence[FloatArray], shared: FloatArray, scale: FloatArray, lim: bound.AxisLimits,
    dt_s: float, margin: float | None,
) -> FloatArray:  # fmt: skip
    """Each member's squared error sum at the joint optimum on one axis (``scale`` =
    w_i / (n_i c_i²))."""
    starts = [bound.first_motion(f) for f in fs]
    ns = [len(f) - k0 for f, k0 in zip(fs, starts, strict=True)]
    # a member without motion on this axis has no variables (its error here is 0)
    offs = np.concatenate([[0], np.cumsum([4 * n + 2 if n else 0 for n in ns])]).astype(int)
    nz = int(offs[-1])
    ps, qs, eq, ineq, h = [], [], [], [], []
    for i, (f, k0, n) in enumerate(zip(fs, starts, ns, strict=True)):
        if n == 0:
            continue
        fi = f[k0:]
        P_i, q_i, E_i, G_i, h_i = rail_lp.tracking(fi, dt_s, lim.as_rows())
        ps.append(P_i * scale[i])
        qs.append(q_i * scale[i])
        eq.append(E_i)
        if margin is not None:
            cue = sp.hstack([sp.identity(n), sp.identity(n), sp.csc_matrix((n, 2 * n + 2))])
            G_i = sp.vstack([G_i, cue, -cue])
            h_i = np.concatenate([h_i, np.maximum(0.0, fi) + margin, margin - np.minimum(0.0, fi)])
        ineq.append(G_i)
        h.append(h_i)
    nonanticipative = []
    for i, j in _tree(shared):
        lo_k, hi_k = max(starts[i], starts[j]), int(shared[i, j])
        if hi_k <= lo_k:
            continue
        k = np.arange(hi_k - lo_k)
        ki, kj = k + lo_k - starts[i], k + lo_k - starts[j]
        oi, oj, d = int(offs[i]), int(offs[j]), len(k)
        cols = np.concatenate([oi + ki, oj + kj, oi + ns[i] + ki, oj + ns[j] + kj])
        rows = np.concatenate([k, k, d + k, d + k])
        vals = np.concatenate([np.ones(d), -np.ones(d), np.ones(d), -np.ones(d)])
        nonanticipative.append(sp.csc_matrix((vals, (rows, cols)), shape=(2 * d, nz)))
    # the members' blocks side by side (z = each member's layout in turn, as ``offs``)
    a_eq = sp.vstack([sp.block_diag(eq), *nonanticipative], format="csc")
    A = sp.vstack([a_eq, sp.block_diag(ineq)], format="csc")
    b = np.concatenate([np.zeros(a_eq.shape[0]), *h])
    P = sp.block_diag(ps, format="csc")
    z = rail_lp.solve(P, np.concatenate(qs), A, b, a_eq.shape[0], "causal bound")
    sse = np.zeros(len(fs))
    for i, (f, k0, n) in enumerate(zip(fs, starts, ns, strict=True)):
        o = int(offs[i])
        err = z[o : o + n] + z[o + n : o + 2 * n] - f[k0:]  # empty for n = 0
        sse[i] = float(err @ err)
    return sse


def family_bound(
    cfg: Config, members: Sequence[FloatArray], scale: Sequence[float], rounds: int = 4,
    margin: float | None = None, rate_hz: float = 1000.0,
) -> FamilyBound:  # fmt: skip
    """The causal bound of the module doc over ``members`` (inputs t, ax, ay, az, p, q, r at
    any rate, interpolated onto the tick grid of ``rate_hz``), normalised by ``scale``."""
    if len(members) != len(scale) or not members:
        raise ValueError("one scale per member, at least one member")
    if any(not c > 0.0 for c in scale):
        raise ValueError("every scale must be > 0")
    dt_s = 1.0 / rate_hz
    grids = []
    for veh in members:
        t = veh[:, 0]
        grid = bound.tick_grid(t, dt_s)
        grids.append(np.column_stack([np.interp(grid, t, veh[:, c]) for c in range(1, 7)]))
    m = len(grids)
    shared = np.array([[divergence(grids[i], grids[j]) for j in range(m)] for i in range(m)])
    c2 = np.asarray(scale, dtype=np.float64) ** 2
    n = np.array([len(g) for g in grids], dtype=np.float64)
    w = np.full(m, 1.0 / m)
    best = FamilyBound(0.0, tuple(0.0 for _ in grids), tuple(w))
    for _ in range(max(1, rounds)):
        sse = np.zeros(m)
        for axis, tilt_axis, col in bound.AXES:
            fs = [g[:, col - 1] for g in grids]
            if all(not np.any(f) for f in fs):
                continue
            lim = bound.axis_limits(cfg, axis, tilt_axis, dt_s)
            sse += _axis_sse(fs, shared, w / (n * c2), lim, dt_s, margin)
        r2 = sse / (n * c2)
        floor = math.sqrt(float(w @ r2))
        if floor > best.worst_ratio_floor:
            best = FamilyBound(floor, tuple(float(x) for x in np.sqrt(sse / n)), tuple(w))
        w = w * np.exp(STEP * (r2 - float(w @ r2)))
        w = w / w.sum()
    return best
