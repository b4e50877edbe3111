"""The adaptive washout of Nahon & Reid / UTIAS-NASA (seed section I.B, eq. 2), as a baseline.

Per 2-DOF axis (surge with pitch, sway with roll), with the vehicle specific force ``γ`` and
the vehicle's rate about the tilt axis ``ω_veh`` (model sign: positive tilt gives positive
specific force on that axis):

    ẍ_s = P1 γ − K1 ẋ_s − K2 x_s                         (linear channel)
    θ̇_s = Lim(P2 (γ − g θ_s)) + P3 ω_veh                 (tilt channel, Lim = tilt-rate limit)
    f_s = ẍ_s + g θ_s                                     (simulator specific force)
    J   = ½[(γ − f_s)² + W1(ω_veh − θ̇_s)² + ρ(W2 ẋ² + W3 x² + W4 θ̇² + W5 θ²)
          + W6(P1 − P10)² + W7(P2 − P20)² + W8(P3 − P30)²]
    Ṗi  = −Gi ∂J/∂Pi

The seed writes the first term as ``(γ − ẍ_s)²``; we use the full specific force ``f_s``
(tilt included), as in Telban, Wu & Cardullo (NASA/CR-2000-209863), otherwise the tilt
channel would not be asked to render anything. **Tilt channel:** eq. (2) writes
``θ̇_s = Lim(P2 γ) + P3 ω_veh``, an integrator of the input: a sustained manoeuvre tilts the
platform to its limit, and when γ returns to 0 the tilt rate demand is 0, so the tilt stays
where it is and presents ``g·sin θ`` for the rest of the drive (on a 90 s city drive: tilts
of ~10° and false cues of 1.5–2.6 m/s² over the last 30 s; nothing in eq. 2 returns θ, the
``W5 θ²`` term only steers P2). We integrate the part of γ the tilt does not render yet,
``γ − g θ_s``: the same steady tilt for a sustained γ (θ → γ/g), a first-order return with
the bandwidth ``P2·g`` when γ goes, and the same adaptation law (sensitivities below).
The gradient is computed exactly for the instantaneous cost with the parameter
sensitivities of the filter states (``∂x/∂P1`` from ``s̈ = γ − K1 ṡ − K2 s``,
``∂θ/∂P2 = ∫ Lim'·(u − P2 g ∂θ/∂P2)`` with ``u = γ − g θ``,
``∂θ/∂P3 = ∫ (ω_veh − Lim'·P2 g ∂θ/∂P3)``), integrated with the filter. Parameters are
projected onto ``[0, 3 Pi0]`` (a standard safeguard of gradient adaptation; eq. 2 has none
and can drift). Heave uses the linear channel alone; yaw the
rate channel ``ψ̇_s = P3 r`` with a washout ``−K_ψ ψ_s`` and the same adaptation of P3.

Realisation: the filter's accelerations (linear ``ẍ_s``; tilt ``(θ̇_s − θ̇)/dt``, i.e. the
commanded tilt rate reached within a tick) go through the same saturation as the core's
commands (``_core.axis_bounds``: braking law, velocity limit, ±a_max, viability guard),
and the filter runs on the platform's actual states. So the baseline is realisable on the
platform; its tilt acceleration is clipped by the limit rather than planned for it (the
seed's point in section I.B). Parameter values are ours (``AdaptiveParams``), hand-tuned for
the default rail simulator, not Telban's.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from mca_server import _core
from mca_server.config import Config

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class AdaptiveParams:
    """Constants and weights of eq. (2) for one axis (SI, rad)."""

    k1: float = 1.0  # 1/s, velocity feedback
    k2: float = 0.25  # 1/s^2, position feedback
    p10: float = 0.6
    p20: float = 0.03  # rad/s per m/s^2
    p30: float = 0.0
    w1: float = 1.0
    w2: float = 1.0
    w3: float = 1.0
    w4: float = 10.0
    w5: float = 10.0
    w6: float = 1.0
    w7: float = 100.0
    w8: float = 1.0
    rho: float = 0.1
    g1: float = 0.5
    g2: float = 0.01
    g3: float = 0.5


HEAVE = AdaptiveParams(k1=8.0, k2=16.0, p10=0.5, p20=0.0)
YAW_WASHOUT_1_S = 0.3
YAW = AdaptiveParams(p10=0.0, p20=0.0, p30=0.6, w1=1.0, w8=1.0, g3=0.2)


def _proj(p: float, p0: float) -> float:
    return min(max(p, 0.0), 3.0 * p0) if p0 > 0.0 else 0.0


@dataclass
class _Axis:
    p: AdaptiveParams
    lin: _core.DofBounds
    tilt: _core.DofBounds | None
    g: float
    x: float = 0.0
    v: float = 0.0
    th: float = 0.0
    om: float = 0.0
    p1: float = 0.0
    p2: float = 0.0
    p3: float = 0.0
    s1: float = 0.0
    s1d: float = 0.0
    sig2: float = 0.0
    sig3: float = 0.0

    def __post_init__(self) -> None:
        self.p1, self.p2, self.p3 = self.p.p10, self.p.p20, self.p.p30

    def step(self, gamma: float, w_veh: float, dt: float) -> tuple[float, float]:
        """One tick: (linear acc, tilt acc) to apply (saturated)."""
        p = self.p
        a_cmd = self.p1 * gamma - p.k1 * self.v - p.k2 * self.x
        om_cmd = 0.0
        lim_d = 0.0
        if self.tilt is not None:
            lim = self.tilt.vel_max
            u = gamma - self.g * self.th
            raw = self.p2 * u
            lim_d = 1.0 if abs(raw) < lim else 0.0
            om_cmd = min(max(raw, -lim), lim) + self.p3 * w_veh
        e = gamma - (a_cmd + self.g * self.th)
        s1dd = gamma - p.k1 * self.s1d - p.k2 * self.s1
        dj1 = -e * s1dd + p.rho * (p.w2 * self.v * self.s1d + p.w3 * self.x * self.s1)
        dj1 += p.w6 * (self.p1 - p.p10)
        self.p1 = _proj(self.p1 - p.g1 * dj1 * dt, p.p10)
        if self.tilt is not None:
            de = w_veh - om_cmd
            dom2 = lim_d * (u - self.p2 * self.g * self.sig2)  # ∂θ̇/∂P2
            dom3 = w_veh - lim_d * self.p2 * self.g * self.sig3  # ∂θ̇/∂P3
            dj2 = -e * self.g * self.sig2 - p.w1 * de * dom2
            dj2 += p.rho * (p.w4 * om_cmd * dom2 + p.w5 * self.th * self.sig2)
            dj2 += p.w7 * (self.p2 - p.p20)
            dj3 = -e * self.g * self.sig3 - p.w1 * de * dom3
            dj3 += p.rho * (p.w4 * om_cmd * dom3 + p.w5 * self.th * self.sig3)
            dj3 += p.w8 * (self.p3 - p.p30)
            self.p2 = _proj(self.p2 - p.g2 * dj2 * dt, p.p20)
            self.p3 = _proj(self.p3 - p.g3 * dj3 * dt, p.p30)
            self.sig2 += dom2 * dt
            self.sig3 += dom3 * dt
        self.s1 += self.s1d * dt
        self.s1d += s1dd * dt
        a_lin, _ = self.lin.saturate(self.x, self.v, a_cmd, dt)
        a_tilt = 0.0
        if self.tilt is not None:
            a_tilt, _ = self.tilt.saturate(self.th, self.om, (om_cmd - self.om) / dt, dt)
        return a_lin, a_tilt

    def integrate(self, a_lin: float, a_tilt: float, dt: float) -> None:
        self.x += self.v * dt + 0.5 * a_lin * dt * dt
        self.v += a_lin * dt
        self.th += self.om * dt + 0.5 * a_tilt * dt * dt
        self.om += a_tilt * dt


@dataclass
class _Yaw:
    p: AdaptiveParams
    dof: _core.DofBounds
    psi: float = 0.0
    rate: float = 0.0
    p3: float = 0.0
    sig3: float = 0.0

    def __post_init__(self) -> None:
        self.p3 = self.p.p30

    def step(self, r: float, dt: float) -> float:
        p = self.p
        rate_cmd = self.p3 * r - YAW_WASHOUT_1_S * self.psi
        de = r - rate_cmd
        dj3 = -p.w1 * de * r + p.rho * p.w4 * rate_cmd * r + p.w8 * (self.p3 - p.p30)
        self.p3 = _proj(self.p3 - p.g3 * dj3 * dt, p.p30)
        acc, _ = self.dof.saturate(self.psi, self.rate, (rate_cmd - self.rate) / dt, dt)
        return acc

    def integrate(self, acc: float, dt: float) -> None:
        self.psi += self.rate * dt + 0.5 * acc * dt * dt
        self.rate += acc * dt


def run(cfg: Config, vehicle: FloatArray, tick_dt_s: float = 1e-3) -> FloatArray:
    """The adaptive washout on ``vehicle`` (n, 7); 19-column rows like the core's."""
    g = cfg.mpc.gravity_m_s2
    d = _core.axis_bounds(json.dumps(cfg.to_dict()))
    surge = _Axis(AdaptiveParams(), d["surge"][0], d["surge"][1], g)
    sway = _Axis(AdaptiveParams(), d["sway"][0], d["sway"][1], g)
    heave = _Axis(HEAVE, d["heave"][0], None, g)
    yaw = _Yaw(YAW, d["yaw"][0])
    t0, t1 = float(vehicle[0, 0]), float(vehicle[-1, 0])
    n = math.floor((t1 - t0) / tick_dt_s + 1e-9) + 1
    out = np.zeros((n, 19))
    held = np.array([0.0, 0.0, g, 0.0, 0.0, 0.0])
    nxt = 0
    dt = tick_dt_s
    for k in range(n):
        t_k = t0 + k * dt
        while nxt < len(vehicle) and vehicle[nxt, 0] <= t_k + 1e-9 * dt:
            held = vehicle[nxt, 1:7]
            nxt += 1
        # Model tilt sign: surge tilt = -pitch (rate -q), sway tilt = +roll (rate +p).
        ax_s, at_s = surge.step(float(held[0]), -float(held[4]), dt)
        ax_w, at_w = sway.step(float(held[1]), float(held[3]), dt)
        ax_h, _ = heave.step(float(held[2]) - g, 0.0, dt)
        a_yaw = yaw.step(float(held[5]), dt)
        pitch, roll = -surge.th, sway.th
        row = out[k]
        row[0] = t_k
        row[1:4] = (surge.x, sway.x, heave.x)
        row[4:7] = (roll, pitch, yaw.psi)
        row[7:10] = (surge.v, sway.v, heave.v)
        row[10:13] = (ax_s, ax_w, ax_h)
        row[13:16] = (sway.om, -surge.om, yaw.rate)
        row[16] = ax_s - g * math.sin(pitch)
        row[17] = ax_w + g * math.sin(roll)
        row[18] = ax_h + g * math.cos(roll) * math.cos(pitch)
        surge.integrate(ax_s, at_s, dt)
        sway.integrate(ax_w, at_w, dt)
        heave.integrate(ax_h, 0.0, dt)
        yaw.integrate(a_yaw, dt)
    return out
