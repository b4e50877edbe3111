"""The least felt force any park could keep from the state it starts in: a floor for
``park.sf_max``, to tell a park the workspace forbids from one the law gets wrong.

Per translational axis with its tilt (surge with pitch, sway with roll), from the rail's
position and velocity and the tilt's share of the felt force ``s = g·sin(tilt)`` on the
first Parking tick, a linear programme at the tick rate, solved with Clarabel:

    minimise  max_k |a_k + s_k|                          (the felt force on the axis)
    subject to  the double integrator of the rail from (p_0, v_0), at rest at 0 after
                ``supervisor.park_time_s`` (the park must end at neutral), and s_{n−1} = 0
                |a_k| ≤ acceleration, |v_k| ≤ velocity, |p_k| ≤ position   (platform limits)
                |s_k| ≤ g·sin(angle),  |s_k − s_{k−1}| ≤ g·w·dt,  s_{−1} = s_start

with ``w`` the smaller of the tilt's rate limit and the 3 deg/s perception target. A park
of the core that keeps the limits and that tilt rate satisfies all of these (sin is
1-Lipschitz; the tilt acceleration limit is left out, which only lowers the floor), so no
such park can feel less than the optimum: where ``park.sf_max`` is above the 0.3 m/s^2
target and the floor is too, the target is out of reach from that state. (The position rows
see a tick's acceleration only through dt²/2, so Clarabel's feasibility tolerance can leave
the optimum up to ~0.01 m/s^2 low: still a floor.) One programme takes 0.5-4 s.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp

from mca_server.config import Config
from mca_server.fidelity import rail_lp

#: The tilt-rate perception target of a park (issue 14: 3 deg/s).
PARK_TILT_RATE_RAD_S = math.radians(3.0)
# (translation axis, its tilt axis)
AXES = (("surge", "pitch"), ("sway", "roll"))


def axis_floor(
    cfg: Config, axis: str, tilt_axis: str, start: tuple[float, float, float], dt_s: float
) -> float:
    """The least max |a + s| of a park of ``axis`` from ``start`` = (p_0, v_0, s_start)."""
    p0, v0, s_start = start
    lin = cfg.translation[axis]
    rot = cfg.rotation[tilt_axis]
    g = cfg.mpc.gravity_m_s2
    n = max(round(cfg.supervisor.park_time_s / dt_s), 2)
    # variables z = [a (n), s (n), v (n+1), p (n+1), t]
    ia, is_, iv, ip, it = 0, n, 2 * n, 3 * n + 1, 4 * n + 2
    nz = it + 1
    sel = sp.identity(nz, format="csc")
    eq = sp.vstack(
        [rail_lp.double_integrator(n, dt_s, ia, iv, ip, nz),
         sel[[iv, ip, iv + n, ip + n, is_ + n - 1]]], format="csc"
    )  # fmt: skip
    eq_rhs = np.concatenate([np.zeros(2 * n), [v0, p0, 0.0, 0.0, 0.0]])
    step = g * min(rot.rate_rad_s, PARK_TILT_RATE_RAD_S) * dt_s
    limits = (lin.acceleration_m_s2, g * math.sin(min(rot.angle_rad, 1.5)), lin.velocity_m_s,
              lin.position_m, step)  # fmt: skip
    bounded, h_hi, h_lo = rail_lp.limit_rows(n, nz, limits, s_start)
    felt = sp.hstack([sp.identity(n), sp.identity(n), sp.csc_matrix((n, 2 * n + 2))])
    t_col = sp.csc_matrix(np.full((n, 1), -1.0))
    A = sp.vstack(
        [eq, bounded, -bounded, sp.hstack([felt, t_col]), sp.hstack([-felt, t_col])],
        format="csc",
    )
    b = np.concatenate([eq_rhs, h_hi, h_lo, np.zeros(2 * n)])
    q = np.zeros(nz)
    q[it] = 1.0
    x = rail_lp.solve(sp.csc_matrix((nz, nz)), q, A, b, eq.shape[0], f"park floor ({axis})")
    return float(x[it])


def park_floor(cfg: Config, starts: dict[str, tuple[float, float, float]], dt_s: float) -> float:
    """The largest axis floor over ``starts`` (axis -> (p_0, v_0, s_start))."""
    return max(axis_floor(cfg, ax, tilt, starts[ax], dt_s) for ax, tilt in AXES if ax in starts)
