"""The least swing past neutral any cue could make after a manoeuvre while tracking no worse
than the one given: tells a swing the tracking needs from one the algorithm adds.

For the largest unasked swing of a cued drive on surge or sway (``transitions.worst_swing``:
excursion i, then the swing's excursion on the other side, where the vehicle's specific
force stays below 0.15 m/s^2), a linear programme over the ticks from excursion i's peak to
the swing's end, solved with Clarabel:

    minimise  z ≥ 0  with  −σ·p_k ≤ z                    (σ: the side of excursion i)
    subject to  the rail's double integrator from the cue's (p, v) at the peak
                |a_k| ≤ acceleration, |v_k| ≤ velocity, |p_k| ≤ position
                |s_k| ≤ g·sin(angle), |s_k − s_{k−1}| ≤ g·(rate·dt + accel·dt²/2),
                s_{−1} = the cue's tilt share
                |a_k + s_k − f_k| ≤ e_k  (f: the vehicle's specific force on the axis)

with ``e_k`` the cue's own error at tick k, or the 0.15 m/s^2 perception threshold of the
metrics where that is larger. The cue itself is feasible, so the optimum over the peak is a
floor for its swing share among all cues that track at least as well at every tick there.
A floor near the cue's share: the swing is what the tracking costs (after a stop, the tilt
that held the braking cue unwinds at its rate limit and the rail must cancel its gravity
component). A floor near 0: the algorithm swings on its own.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from mca_server.config import Config
from mca_server.fidelity import bound, metrics, rail_lp, transitions

FloatArray = NDArray[np.float64]
# (axis, its tilt axis, position, velocity, acceleration, felt force, vehicle column)
AXES = (("surge", "pitch", "x", "vx", "ax", "fx", 1), ("sway", "roll", "y", "vy", "ay", "fy", 2))
_C = {name: i for i, name in enumerate(metrics.OUT_COLUMNS)}


@dataclass(frozen=True)
class SwingFloor:
    axis: str
    share: float  # the cue's swing share (``return_overshoot``)
    floor: float  # the least share of any cue tracking at least as well there
    error_m_s2: float  # the largest felt-force error allowed (the cue's own, >= 0.15)
    window_s: float  # from excursion i's peak to the swing's end


def _least_swing(
    lim: bound.AxisLimits, start: tuple[float, float, float], f: FloatArray, e: FloatArray,
    side: float, dt_s: float,
) -> float:  # fmt: skip
    p0, v0, s_start = start
    n = len(f)
    # variables z = [a (n), s (n), v (n+1), p (n+1), swing]
    ia, iv, ip, iz = 0, 2 * n, 3 * n + 1, 4 * n + 2
    nz = iz + 1
    sel = sp.identity(nz, format="csc")
    eq = sp.vstack([rail_lp.double_integrator(n, dt_s, ia, iv, ip, nz), sel[[iv, ip]]],
                   format="csc")  # fmt: skip
    eq_rhs = np.concatenate([np.zeros(2 * n), [v0, p0]])
    bounded, h_hi, h_lo = rail_lp.limit_rows(n, nz, lim.as_rows(), s_start)
    felt = sp.hstack([sp.identity(n), sp.identity(n), sp.csc_matrix((n, 2 * n + 3))])
    # −side·p_k − z ≤ 0 over p_1 … p_n, and −z ≤ 0
    swing = (-side * sel[ip + 1 : ip + n + 1] - sp.csc_matrix(
        (np.ones(n), (np.arange(n), np.full(n, iz))), shape=(n, nz)))  # fmt: skip
    A = sp.vstack([eq, bounded, -bounded, felt, -felt, swing, -sel[[iz]]], format="csc")
    b = np.concatenate([eq_rhs, h_hi, h_lo, f + e, e - f, np.zeros(n + 1)])
    q = np.zeros(nz)
    q[iz] = 1.0
    x = rail_lp.solve(sp.csc_matrix((nz, nz)), q, A, b, eq.shape[0], "swing floor")
    return float(x[iz])


def swing_floors(cfg: Config, vehicle: FloatArray, sim: FloatArray) -> list[SwingFloor]:
    """The floor of the largest unasked swing of surge and sway (axes without one left out)
    of the cue ``sim`` (``metrics.OUT_COLUMNS`` rows at the tick rate) of ``vehicle``."""
    dt_s = float(np.median(np.diff(sim[:, 0])))
    veh = metrics.resample_vehicle(vehicle, sim[:, 0])
    out = []
    for axis, tilt_axis, pc, vc, ac, fc, col in AXES:
        pos, f_veh = sim[:, _C[pc]], veh[:, col]
        limit = cfg.translation[axis].position_m
        share, peak, end = transitions.worst_swing(pos, f_veh, limit)
        if peak < 0:
            continue
        window = slice(peak, end)
        e = np.maximum(metrics.SF_THRESHOLD_M_S2, np.abs(sim[window, _C[fc]] - f_veh[window]))
        r = sim[peak]
        start = (float(r[_C[pc]]), float(r[_C[vc]]), float(r[_C[fc]] - r[_C[ac]]))
        lim = bound.axis_limits(cfg, axis, tilt_axis, dt_s)
        side = float(np.sign(pos[peak]))
        z = _least_swing(lim, start, f_veh[window], e, side, dt_s)
        floor = z / abs(pos[peak])
        out.append(SwingFloor(axis, share, floor, float(e.max()), (end - peak) * dt_s))
    return out
