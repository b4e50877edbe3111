"""A single-track (bicycle) vehicle model with a path-following driver, for the built-in drives.

Model (what the drives in ``mca_server.drives.scenarios`` are produced from):

* **Planar dynamics**: the dynamic single-track model of Rajamani, *Vehicle Dynamics and
  Control*, 2nd ed. (Springer 2012), section 2.3, in body axes (ISO 8855: x forward, y left,
  z up) with states ``vx, vy, r`` (m/s, m/s, rad/s) and the global pose ``X, Y, psi``:
  ``m (vx' - vy r) = Fx - Fyf sin(delta) - F_drag``,
  ``m (vy' + vx r) = Fyf cos(delta) + Fyr``, ``Iz r' = a Fyf cos(delta) - b Fyr``.
* **Tyres**: linear cornering stiffness ``C`` per axle with a smooth friction saturation,
  ``Fy = -mu Fz tanh(C alpha / (mu Fz))`` (linear for small slip ``alpha``, bounded by
  ``mu Fz``); slip angles ``alpha_f = atan2(vy + a r, vx) - delta``,
  ``alpha_r = atan2(vy - b r, vx)``; static axle loads.
* **Longitudinal**: the demanded acceleration (a profile, or a PI speed controller) reaches
  the wheels through a first-order powertrain/brake lag ``tau_x``; aerodynamic drag and
  rolling resistance; the car stops at ``vx = 0`` (no reversing).
* **Body roll and pitch**: quasi-static suspension gradients (``roll_gradient`` rad per
  m/s^2 of lateral acceleration, ``pitch_gradient`` rad per m/s^2 of longitudinal
  deceleration) reached through a second-order suspension mode (``omega``, ``zeta``). Sign
  (ISO 8855): a left turn (ay > 0) rolls the body right side down (roll > 0); braking
  (ax < 0) pitches the nose down (pitch > 0).
* **Driver**: pure pursuit (Coulter, "Implementation of the Pure Pursuit Path Tracking
  Algorithm", CMU-RI-TR-92-01, 1992) on a look-ahead point ``lookahead_s * vx + lookahead_m``
  ahead along the path, with the understeer-gradient correction of the steady-state
  single-track model: ``delta = (L + K_us vx^2) * 2 sin(eta) / l_d``.

Output: vehicle specific force in the body frame and the body angular rates,
``fx = ax - g sin(pitch)``, ``fy = ay + g sin(roll)``, ``fz = g cos(roll) cos(pitch)``
(flat road), ``p = roll'``, ``q = pitch'``, ``r`` (small-angle Euler rates).
Integration: semi-implicit Euler at ``dt_s`` (1 ms by default; the slowest model time
constant is tens of ms, so the error is far below the tyre-model error).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

G_M_S2 = 9.80665

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class VehicleParams:
    """A mid-size passenger car (values typical of the class, not of one car)."""

    mass_kg: float = 1500.0
    yaw_inertia_kg_m2: float = 2250.0
    a_m: float = 1.2  # CG to front axle
    b_m: float = 1.4  # CG to rear axle
    cf_n_rad: float = 100_000.0  # front axle cornering stiffness
    cr_n_rad: float = 120_000.0  # rear axle cornering stiffness
    mu: float = 1.0  # tyre-road friction
    tau_x_s: float = 0.15  # powertrain / brake lag
    cda_m2: float = 0.7  # drag area
    rolling_coeff: float = 0.012
    roll_gradient_rad_per_m_s2: float = math.radians(4.0) / G_M_S2  # 4 deg/g
    pitch_gradient_rad_per_m_s2: float = math.radians(2.0) / G_M_S2  # 2 deg/g
    suspension_omega_rad_s: float = 2.0 * math.pi * 1.4
    suspension_zeta: float = 0.6
    max_steer_rad: float = math.radians(30.0)
    lookahead_s: float = 0.4
    lookahead_m: float = 2.0
    speed_kp_1_s: float = 1.0
    speed_ki_1_s2: float = 0.2

    @property
    def wheelbase_m(self) -> float:
        return self.a_m + self.b_m

    @property
    def understeer_rad_per_m_s2(self) -> float:
        """Understeer gradient K_us of the linear model (rad per m/s^2 of ay)."""
        m, L = self.mass_kg, self.wheelbase_m
        return m / L * (self.b_m / self.cf_n_rad - self.a_m / self.cr_n_rad)


@dataclass(frozen=True)
class Path:
    """A planar path as points ``X, Y`` (m) with cumulative arc length ``s`` (m)."""

    x_m: FloatArray
    y_m: FloatArray
    s_m: FloatArray

    @staticmethod
    def from_points(x_m: FloatArray, y_m: FloatArray) -> Path:
        ds = np.hypot(np.diff(x_m), np.diff(y_m))
        s = np.concatenate([[0.0], np.cumsum(ds)]).astype(np.float64)
        return Path(x_m, y_m, s)

    @staticmethod
    def from_curvature(kappa: Callable[[float], float], length_m: float, ds_m: float = 0.1) -> Path:
        """Integrate a curvature profile ``kappa(s)`` (1/m) from the origin heading +x."""
        n = int(length_m / ds_m) + 1
        s = np.arange(n, dtype=np.float64) * ds_m
        k = np.array([kappa(si) for si in s])
        psi = np.concatenate([[0.0], np.cumsum(0.5 * (k[1:] + k[:-1]) * ds_m)])
        x = np.concatenate([[0.0], np.cumsum(np.cos(0.5 * (psi[1:] + psi[:-1])) * ds_m)])
        y = np.concatenate([[0.0], np.cumsum(np.sin(0.5 * (psi[1:] + psi[:-1])) * ds_m)])
        return Path(x, y, s)


#: Columns of ``simulate``: the drive (t, specific force, body rates), then the global
#: position (m), the forward speed (m/s) and the steering angle (rad).
COLUMNS = ("t", "fx", "fy", "fz", "p", "q", "r", "X", "Y", "vx", "delta")

#: Longitudinal demand: ``f(t_s, vx_m_s) -> (mode, value)`` where mode is ``"acc"`` (net
#: acceleration in m/s^2; drag is compensated) or ``"speed"`` (target speed in m/s, tracked
#: by the PI speed controller).
LongDemand = Callable[[float, float], tuple[str, float]]
#: Open-loop steering ``f(t_s) -> delta_rad`` (used instead of a path when given).
SteerDemand = Callable[[float], float]


def simulate(
    duration_s: float,
    v0_m_s: float,
    longitudinal: LongDemand,
    path: Path | None = None,
    steer: SteerDemand | None = None,
    params: VehicleParams | None = None,
    dt_s: float = 1e-3,
) -> FloatArray:
    """Run the model; returns ``(n, 11)`` rows of ``COLUMNS`` every ``dt_s``.

    The first seven columns are the drive (``[t, fx, fy, fz, p, q, r]``); the rest is the
    state the geometry checks need.
    """
    P = params or VehicleParams()
    m, Iz, a, b, L = P.mass_kg, P.yaw_inertia_kg_m2, P.a_m, P.b_m, P.wheelbase_m
    fzf = m * G_M_S2 * b / L
    fzr = m * G_M_S2 * a / L
    w, z = P.suspension_omega_rad_s, P.suspension_zeta
    n = round(duration_s / dt_s) + 1
    out = np.empty((n, len(COLUMNS)))
    X = Y = psi = 0.0
    vx, vy, r = v0_m_s, 0.0, 0.0
    # Delivered longitudinal acceleration (tyre force / m), starting in steady cruise.
    a_act = (0.5 * 1.2 * P.cda_m2 * vx * vx + (P.rolling_coeff * m * G_M_S2 if vx > 0 else 0.0)) / m
    integ = 0.0  # PI speed controller integral
    phi = phi_d = th = th_d = 0.0  # body roll/pitch and their rates
    idx = 0  # nearest path point (monotone search)
    ax_kin = ay_kin = 0.0
    for k in range(n):
        t = k * dt_s
        # Driver: steering.
        if steer is not None:
            delta = steer(t)
        elif path is not None:
            hi = min(idx + 400, len(path.s_m))
            d2 = (path.x_m[idx:hi] - X) ** 2 + (path.y_m[idx:hi] - Y) ** 2
            idx += int(np.argmin(d2))
            ld = P.lookahead_s * max(vx, 0.0) + P.lookahead_m
            j = int(np.searchsorted(path.s_m, path.s_m[idx] + ld))
            j = min(j, len(path.s_m) - 1)
            dx, dy = path.x_m[j] - X, path.y_m[j] - Y
            eta = math.atan2(dy, dx) - psi
            lreal = max(math.hypot(dx, dy), 1e-3)
            gain = L + P.understeer_rad_per_m_s2 * vx * vx
            delta = math.atan(gain * 2.0 * math.sin(eta) / lreal)
        else:
            delta = 0.0
        delta = max(-P.max_steer_rad, min(P.max_steer_rad, delta))
        # Driver: longitudinal demand.
        drag = 0.5 * 1.2 * P.cda_m2 * vx * vx + (P.rolling_coeff * m * G_M_S2 if vx > 0 else 0.0)
        mode, value = longitudinal(t, vx)
        if mode == "speed":
            err = value - vx
            integ += err * dt_s
            a_cmd = P.speed_kp_1_s * err + P.speed_ki_1_s2 * integ + drag / m
        else:
            a_cmd = value + drag / m
        a_act += (a_cmd - a_act) * dt_s / P.tau_x_s
        # Tyres.
        vx_eff = max(vx, 1.0)
        alpha_f = math.atan2(vy + a * r, vx_eff) - delta
        alpha_r = math.atan2(vy - b * r, vx_eff)
        fyf = -P.mu * fzf * math.tanh(P.cf_n_rad * alpha_f / (P.mu * fzf))
        fyr = -P.mu * fzr * math.tanh(P.cr_n_rad * alpha_r / (P.mu * fzr))
        fx = m * a_act
        if vx <= 0.0 and fx - drag <= 0.0:
            # Standing still: brakes hold the car, no lateral motion.
            vx, vy, r = 0.0, 0.0, 0.0
            fx = drag = fyf = fyr = 0.0
            a_act = min(a_act, 0.0)
        ax_kin = (fx - fyf * math.sin(delta) - drag) / m
        ay_kin = (fyf * math.cos(delta) + fyr) / m
        r_d = (a * fyf * math.cos(delta) - b * fyr) / Iz
        # Suspension modes driven by the body accelerations.
        phi_dd = w * w * (P.roll_gradient_rad_per_m_s2 * ay_kin - phi) - 2 * z * w * phi_d
        th_dd = w * w * (-P.pitch_gradient_rad_per_m_s2 * ax_kin - th) - 2 * z * w * th_d
        out[k] = (
            t,
            ax_kin - G_M_S2 * math.sin(th),
            ay_kin + G_M_S2 * math.sin(phi),
            G_M_S2 * math.cos(phi) * math.cos(th),
            phi_d,
            th_d,
            r,
            X,
            Y,
            vx,
            delta,
        )
        # Semi-implicit Euler step.
        phi_d += phi_dd * dt_s
        phi += phi_d * dt_s
        th_d += th_dd * dt_s
        th += th_d * dt_s
        vx_new = vx + (ax_kin + vy * r) * dt_s
        if vx > 0.0 and vx_new < 0.0:
            vx_new = 0.0
        vy += (ay_kin - vx * r) * dt_s
        if vx_new <= 0.0:
            vy = 0.0
        r += r_d * dt_s
        vx = vx_new
        psi += r * dt_s
        X += (vx * math.cos(psi) - vy * math.sin(psi)) * dt_s
        Y += (vx * math.sin(psi) + vy * math.cos(psi)) * dt_s
    return out
