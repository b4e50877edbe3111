"""The best specific-force tracking any cueing algorithm could reach within the platform's
limits: a lower bound on the RMSE, to judge what is left to gain on a drive.

Per translational axis with tilt coordination (surge with pitch, sway with roll), over the
whole drive at once and knowing it in advance (no causality), a convex problem solved with
Clarabel at the 1 kHz tick of the core:

    minimise  Σ_k (a_k + s_k − f_k)²          f = the vehicle's specific force on the axis
    subject to  v_{k+1} = v_k + a_k·dt,  p_{k+1} = p_k + v_k·dt + a_k·dt²/2,  p_0 = v_0 = 0
                |a_k| ≤ acceleration, |v_k| ≤ velocity, |p_k| ≤ position   (platform limits)
                |s_k| ≤ g·sin(angle),  |s_k − s_{k−1}| ≤ g·(rate·dt + accel·dt²/2),  s_{−1} = 0

``a`` is the platform's linear acceleration and ``s = g·sin(tilt)`` the tilt's share of the
simulator's specific force (``f_sim = a + g·sin(tilt)``, docs/formulation.md). Every motion
the core can command (double integrators at 1 kHz, |tilt|, |tilt rate| and |tilt
acceleration| bounded; sin is 1-Lipschitz) satisfies these constraints, so the optimum is a
lower bound on the RMSE of any algorithm that keeps the limits — the braking condition, the
perception thresholds and causality only make it worse. ``rmse_sf_bound`` combines the
surge and sway bounds (the heave error, ≥ 0, is left out, so it stays a lower bound of the
``rmse_sf`` of ``mca_server.fidelity.metrics``).

``at_rest_bound`` is the same problem for an algorithm that holds the platform at neutral
until the vehicle first moves (every algorithm here: the MPC's law at neutral with a zero
reference is 0, the washout's filters rest at zero input). It cannot prepare for a manoeuvre
it has not seen start, so this bound shows how much of the gap to the first one is the
preview before the onset; after the onset it still knows the rest of the drive.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from mca_server.config import Config
from mca_server.fidelity import rail_lp

FloatArray = NDArray[np.float64]

# (translation axis, its tilt axis, column of the vehicle input t,ax,ay,az,p,q,r)
AXES = (("surge", "pitch", 1), ("sway", "roll", 2))


@dataclass(frozen=True)
class AxisLimits:
    position_m: float
    velocity_m_s: float
    acceleration_m_s2: float
    tilt_force_m_s2: float  # g·sin(max tilt angle)
    tilt_force_step_m_s2: float  # largest change of g·sin(tilt) in one tick

    def as_rows(self) -> tuple[float, float, float, float, float]:
        """The bounds in the order of ``rail_lp.limit_rows``."""
        return (self.acceleration_m_s2, self.tilt_force_m_s2, self.velocity_m_s,
                self.position_m, self.tilt_force_step_m_s2)  # fmt: skip


def axis_limits(cfg: Config, axis: str, tilt_axis: str, dt_s: float) -> AxisLimits:
    lin = cfg.translation[axis]
    rot = cfg.rotation[tilt_axis]
    g = cfg.mpc.gravity_m_s2
    step_rad = rot.rate_rad_s * dt_s + 0.5 * rot.acceleration_rad_s2 * dt_s * dt_s
    return AxisLimits(
        lin.position_m,
        lin.velocity_m_s,
        lin.acceleration_m_s2,
        g * math.sin(min(rot.angle_rad, math.pi / 2)),
        g * step_rad,
    )


def axis_bound(f_m_s2: FloatArray, dt_s: float, lim: AxisLimits) -> float:
    """The least RMSE of ``a + s`` against ``f`` (one sample per tick) within ``lim``."""
    f = np.asarray(f_m_s2, dtype=np.float64)
    n = len(f)
    if n == 0:
        return 0.0
    # variables z = [a (n), s (n), v (n+1), p (n+1)]
    P, q, E, G, h = rail_lp.tracking(f, dt_s, lim.as_rows())
    A = sp.vstack([E, G], format="csc")
    b = np.concatenate([np.zeros(E.shape[0]), h])
    z = rail_lp.solve(P, q, A, b, E.shape[0], "cue bound")
    err = z[:n] + z[n : 2 * n] - f
    return float(np.sqrt(np.mean(err * err)))


def at_rest_bound(f_m_s2: FloatArray, dt_s: float, lim: AxisLimits) -> float:
    """``axis_bound`` for a platform held at neutral (a = s = 0, at rest) until the first
    tick where ``f`` differs from 0: those ticks' error is ``f`` itself (0)."""
    f = np.asarray(f_m_s2, dtype=np.float64)
    k0 = first_motion(f)
    if k0 == len(f):
        return 0.0
    after = axis_bound(f[k0:], dt_s, lim)
    return math.sqrt((len(f) - k0) * after * after / len(f))


def first_motion(f: FloatArray) -> int:
    """The first tick where ``f`` differs from 0 (``len(f)`` if none)."""
    moving = np.flatnonzero(f != 0.0)
    return int(moving[0]) if moving.size else len(f)


def tick_grid(t: FloatArray, dt_s: float) -> FloatArray:
    """The tick times from ``t[0]`` to ``t[-1]`` at ``dt_s``."""
    n = int(np.floor((t[-1] - t[0]) / dt_s + 1e-9)) + 1
    return np.asarray(t[0] + dt_s * np.arange(n), dtype=np.float64)


def drive_bound(cfg: Config, vehicle: FloatArray, rate_hz: float = 1000.0) -> dict[str, float]:
    """``{"surge": .., "sway": .., "rmse_sf_bound": ..}`` for a drive (the input columns
    t,ax,ay,az,p,q,r at any rate), interpolated onto the tick grid of ``rate_hz``."""
    return _drive(cfg, vehicle, rate_hz, axis_bound)


def drive_at_rest_bound(
    cfg: Config, vehicle: FloatArray, rate_hz: float = 1000.0
) -> dict[str, float]:
    """As ``drive_bound`` with ``at_rest_bound`` per axis."""
    return _drive(cfg, vehicle, rate_hz, at_rest_bound)


def _drive(
    cfg: Config,
    vehicle: FloatArray,
    rate_hz: float,
    per_axis: Callable[[FloatArray, float, AxisLimits], float],
) -> dict[str, float]:
    dt_s = 1.0 / rate_hz
    t = vehicle[:, 0]
    grid = tick_grid(t, dt_s)
    out: dict[str, float] = {}
    for axis, tilt_axis, col in AXES:
        f = np.interp(grid, t, vehicle[:, col])
        out[axis] = per_axis(f, dt_s, axis_limits(cfg, axis, tilt_axis, dt_s))
    out["rmse_sf_bound"] = math.hypot(out["surge"], out["sway"])
    return out
