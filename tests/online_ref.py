"""An independent Python oracle of the core's online cueing loop, with a pluggable law.

Written from docs/saturation.md and the seed, not called by the product: it re-derives
``crates/mca_core/src/{cueing,saturation,braking,platform}.rs`` for offline, unsupervised
cueing (state Running, ramp 1): per tick and axis, θ from the platform state and the held
reference (surge ``fx``, sway ``fy``, heave ``fz - g``, yaw ``r``), clamped into the table's
box; the law's first move; the cue guard (the rail's move cut so that the cue, with the
tilt's ``g·sin θ``, lies between 0 and the reference widened by ``cue_margin``; not on yaw);
the seed's bounds (braking law of table 2 or eq. 12/14, the
velocity-limit law, ±a_max) and the viability guard; exact double-integrator integration at
the tick. ``tests/test_baselines.py`` checks that the core (and the core with an external
law, ``_core.Cueing.run_with_law``) reproduces it, and that ``_core.axis_bounds`` saturates
as ``Dof.saturate`` does.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from mca_server.config import Config

FloatArray = NDArray[np.float64]
#: A law: (axis name, clamped θ) -> first move (n_u,), and whether θ was feasible.
Law = Callable[[str, FloatArray], tuple[FloatArray, bool]]

GUARD_REL = 1e-9
AXES = ("surge", "sway", "heave", "yaw")
#: Bound codes, as ``saturation::Bound``.
NONE, BRAKING, VELOCITY, PERFORMANCE, VIABILITY = range(5)


@dataclass(frozen=True)
class Dof:
    """Limits and braking parameters of one DOF (units of that DOF)."""

    pos_max: float
    vel_max: float
    acc_max: float
    braking_time_s: float
    braking_decel: float
    vel_time_constant_s: float
    c_v: float
    c_u: float
    law: str  # "table2" | "eq14"

    def braking_bounds(self, x: float, v: float, u_law: float) -> tuple[float, float]:
        t, thd = self.braking_time_s, self.braking_decel
        if self.law == "eq14":
            k = 2.0 / (self.c_u * t * t)
            drift = x + self.c_v * v * t
            return k * (-self.pos_max - drift), k * (self.pos_max - drift)
        inf, sup = -math.inf, math.inf
        reverses_up = v + u_law * t >= 0.0
        if v >= 0.0:
            if reverses_up or v == 0.0:
                sup = (math.sqrt(max(2.0 * thd * (self.pos_max - x - v * t), 0.0)) - v) / t
            else:
                sup = -v / t
        if v <= 0.0:
            if (not reverses_up) or v == 0.0:
                inf = (-math.sqrt(max(2.0 * thd * (self.pos_max + x + v * t), 0.0)) - v) / t
            else:
                inf = -v / t
        return inf, sup

    def law_interval(self, x: float, v: float, u_law: float) -> tuple[float, int, float, int]:
        b_inf, b_sup = self.braking_bounds(x, v, u_law)
        tv, a = self.vel_time_constant_s, self.acc_max
        lb, lb_src, ub, ub_src = -a, PERFORMANCE, a, PERFORMANCE
        for lo, hi, src in (
            (b_inf, b_sup, BRAKING),
            ((-self.vel_max - v) / tv, (self.vel_max - v) / tv, VELOCITY),
        ):
            if lo > lb:
                lb, lb_src = lo, src
            if hi < ub:
                ub, ub_src = hi, src
        return lb, lb_src, ub, ub_src

    def viable_interval(self, x: float, v: float, dt: float) -> tuple[float, float]:
        x_lim = self.pos_max * (1.0 - GUARD_REL)
        v_lim = self.vel_max * (1.0 - GUARD_REL)
        a_b = self.acc_max
        w_hi = min(_upper_w(x, v, x_lim, a_b, dt), v_lim)
        w_lo = max(-_upper_w(-x, -v, x_lim, a_b, dt), -v_lim)
        return max((w_lo - v) / dt, -a_b), min((w_hi - v) / dt, a_b)

    def saturate(self, x: float, v: float, u_law: float, dt: float) -> tuple[float, int]:
        if not math.isfinite(u_law):
            u_law = 0.0
        lb, lb_src, ub, ub_src = self.law_interval(x, v, u_law)
        acc, bound = u_law, NONE
        if acc < lb:
            acc, bound = lb, lb_src
        if acc > ub:
            acc, bound = ub, ub_src
        lo, hi = self.viable_interval(x, v, dt)
        if not lo <= hi:
            return min(max(-v / dt, -self.acc_max), self.acc_max), VIABILITY
        if acc < lo:
            acc, bound = lo, VIABILITY
        if acc > hi:
            acc, bound = hi, VIABILITY
        return acc, bound


def _upper_w(x: float, v: float, x_lim: float, a_b: float, dt: float) -> float:
    c0 = x + 0.5 * v * dt - x_lim
    if c0 <= 0.0:
        return -2.0 * c0 / (dt + math.sqrt(dt * dt - 2.0 * c0 / a_b))
    return 2.0 * (x_lim - x) / dt - v


def dofs(cfg: Config) -> dict[str, tuple[Dof, Dof | None]]:
    """(linear DOF, tilt DOF or None) of every cueing axis, as the core builds them."""
    out: dict[str, tuple[Dof, Dof | None]] = {}
    for axis in AXES:
        c = cfg.cueing[axis]
        if axis == "yaw":
            r = cfg.rotation["yaw"]
            lim = (r.angle_rad, r.rate_rad_s, r.acceleration_rad_s2)
        else:
            t = cfg.translation[axis]
            lim = (t.position_m, t.velocity_m_s, t.acceleration_m_s2)
        common = (cfg.mpc.c_v, cfg.mpc.c_u, cfg.braking_law)
        lin = Dof(*lim, c.braking_time_s, c.braking_decel, c.velocity_time_constant_s, *common)
        tilt = None
        tilt_axis = {"surge": "pitch", "sway": "roll"}.get(axis)
        if tilt_axis is not None:
            rl = cfg.rotation[tilt_axis]
            tilt = Dof(
                rl.angle_rad, rl.rate_rad_s, rl.acceleration_rad_s2, c.tilt_braking_time_s,
                c.tilt_braking_decel_rad_s2, c.tilt_rate_time_constant_s, *common,
            )  # fmt: skip
        out[axis] = (lin, tilt)
    return out


@dataclass
class RunStats:
    """Counts of one reference run."""

    ticks: int = 0
    infeasible: int = 0  # law calls at θ where the mp-QP is infeasible


def run(
    cfg: Config,
    vehicle: FloatArray,
    law: Law,
    boxes: dict[str, tuple[FloatArray, FloatArray]],
    tick_dt_s: float = 1e-3,
    stats: RunStats | None = None,
) -> FloatArray:
    """Cue ``vehicle`` (n, 7) with ``law`` on every axis; the 19-column rows of the core.

    ``boxes`` holds each axis's ``(theta_min, theta_max)``. Every cueing axis must be an MPC
    axis (``2dof`` / ``1dof``); the default config is.
    """
    g = cfg.mpc.gravity_m_s2
    dd = dofs(cfg)
    tilt_sign = {"surge": -1.0, "sway": 1.0}
    t0, t1 = float(vehicle[0, 0]), float(vehicle[-1, 0])
    n = math.floor((t1 - t0) / tick_dt_s + 1e-9) + 1
    out = np.zeros((n, 19))
    lin = {a: [0.0, 0.0] for a in AXES}
    tilt = {a: [0.0, 0.0] for a in ("surge", "sway")}
    held = np.array([0.0, 0.0, g, 0.0, 0.0, 0.0])
    nxt = 0
    st = stats if stats is not None else RunStats()
    for k in range(n):
        t_k = t0 + k * tick_dt_s
        due = t_k + 1e-9 * tick_dt_s
        while nxt < len(vehicle) and vehicle[nxt, 0] <= due:
            held = vehicle[nxt, 1:7]
            nxt += 1
        refs = {"surge": held[0], "sway": held[1], "heave": held[2] - g, "yaw": held[5]}
        acc: dict[str, tuple[float, float]] = {}
        for axis in AXES:
            x, v = lin[axis]
            lo, hi = boxes[axis]
            if axis in tilt:
                th, om = tilt[axis]
                theta = np.array([x, v, th, om, refs[axis]])
            else:
                theta = np.array([x, v, refs[axis]])
            theta = np.minimum(np.maximum(theta, lo), hi)
            u, feasible = law(axis, theta)
            st.infeasible += int(not feasible)
            lin_dof, tilt_dof = dd[axis]
            u_lin = float(u[0])
            if axis != "yaw":  # the cue guard: the cue between 0 and the reference, ± margin
                m = cfg.cueing[axis].cue_margin
                felt = g * math.sin(tilt[axis][0]) if axis in tilt else 0.0
                r = float(refs[axis])
                u_lin = min(max(u_lin + felt, min(r, 0.0) - m), max(r, 0.0) + m) - felt
            a_lin, _ = lin_dof.saturate(x, v, u_lin, tick_dt_s)
            a_tilt = 0.0
            if tilt_dof is not None:
                th, om = tilt[axis]
                a_tilt, _ = tilt_dof.saturate(th, om, float(u[1]), tick_dt_s)
            acc[axis] = (a_lin, a_tilt)
        row = out[k]
        row[0] = t_k
        for j, axis in enumerate(("surge", "sway", "heave")):
            row[1 + j], row[7 + j], row[10 + j] = lin[axis][0], lin[axis][1], acc[axis][0]
        pitch = tilt_sign["surge"] * tilt["surge"][0]
        roll = tilt_sign["sway"] * tilt["sway"][0]
        row[4], row[5], row[6] = roll, pitch, lin["yaw"][0]
        row[13] = tilt_sign["sway"] * tilt["sway"][1]
        row[14] = tilt_sign["surge"] * tilt["surge"][1]
        row[15] = lin["yaw"][1]
        row[16] = acc["surge"][0] - g * math.sin(pitch)
        row[17] = acc["sway"][0] + g * math.sin(roll)
        row[18] = acc["heave"][0] + g * math.cos(roll) * math.cos(pitch)
        for axis in AXES:
            s = lin[axis]
            a = acc[axis][0]
            s[0] += s[1] * tick_dt_s + 0.5 * a * tick_dt_s * tick_dt_s
            s[1] += a * tick_dt_s
        for axis, s in tilt.items():
            a = acc[axis][1]
            s[0] += s[1] * tick_dt_s + 0.5 * a * tick_dt_s * tick_dt_s
            s[1] += a * tick_dt_s
        st.ticks += 1
    return out
