"""The optimal (LQ) motion cueing filter of Sivan et al. / Telban & Cardullo, as a baseline.

Seed section I.C. Per 2-DOF axis (surge with pitch, sway with roll) the design model is

* platform: ``ẋ = v``, ``v̇ = u1`` (linear acceleration), ``θ̇ = u2`` (tilt *rate* as the
  input, as in Telban's formulation the seed criticises), simulator specific force
  ``f_s = u1 + g θ`` (small angle);
* vehicle input as filtered white noise, ``ḟ_v = −a_n f_v + noise`` (``a_n`` below);
* the otolith model of ``vestibular.Otolith`` driven by the specific-force error
  ``f_v − f_s``, and the canal model of ``vestibular.Canal`` driven by the rotation error
  ``0 − θ̇`` (the vehicle's own roll/pitch rates are left out of the design: they are
  small in car driving and the canal term then penalises the tilt rate the driver feels);

and the cost ``∫ q_f ê_f² + q_w ê_w² + r_x x² + r_v v² + r_t θ² + R1 u1² + R2 u2² dt`` of
the *perceived* errors ``ê`` and the platform states. The infinite-horizon LQ problem is
solved with ``scipy.linalg.solve_continuous_are``; the law is ``u = −K X`` with
``X = [otolith states, canal states, x, v, θ, f_v]``. Heave uses the same design without
tilt; yaw tracks the vehicle yaw rate through the canal model with a yaw-angle penalty.

Online, the filter integrates its vestibular error models exactly (ZOH) at the tick from
the *applied* commands, takes the platform states as measured, and its commands go through
the core's saturation (``_core.axis_bounds``), the tilt rate command reached within a
tick as a tilt acceleration -- like the adaptive baseline. Weights are ours, hand-set for the
default rail simulator (``OptimalWeights``); the paper tunes them per scenario.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import linalg, signal

from mca_server import _core
from mca_server.config import Config
from mca_server.fidelity import vestibular

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class OptimalWeights:
    q_f: float = 1.0  # perceived specific-force error
    q_w: float = 20.0  # perceived rotation (tilt-rate) error
    r_x: float = 0.05  # position
    r_v: float = 0.1  # velocity
    r_t: float = 0.0  # tilt angle
    r_u1: float = 0.01  # linear acceleration
    r_u2: float = 1.0  # tilt rate
    a_n: float = 0.3  # rad/s, bandwidth of the input noise model


HEAVE = OptimalWeights(r_x=5.0, r_v=1.0)
YAW = OptimalWeights(q_w=1.0, r_x=0.3, r_u2=0.05)


def _ss(num: FloatArray, den: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    A, B, C, D = signal.tf2ss(num, den)
    assert np.allclose(D, 0.0)
    return A, B, C


def _zoh(A: FloatArray, B: FloatArray, dt: float) -> tuple[FloatArray, FloatArray]:
    n, m = A.shape[0], B.shape[1]
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A * dt, B * dt
    E = linalg.expm(M)
    return E[:n, :n], E[:n, n:]


@dataclass
class _Lq:
    """An LQ cueing law for one axis (translational with/without tilt, or yaw rate)."""

    K: FloatArray
    oto: tuple[FloatArray, FloatArray, FloatArray] | None
    can: tuple[FloatArray, FloatArray, FloatArray]
    Ad_o: FloatArray | None
    Bd_o: FloatArray | None
    Ad_c: FloatArray
    Bd_c: FloatArray


def design_translational(w: OptimalWeights, g: float, tilt: bool, dt: float) -> _Lq:
    """States [zo(2), zc(3), x, v, θ, f_v]; inputs [u1, u2] (u2 only with tilt)."""
    Ao, Bo, Co = _ss(*vestibular.Otolith().tf())
    Ac, Bc, Cc = _ss(*vestibular.Canal().tf())
    no, nc = Ao.shape[0], Ac.shape[0]
    n = no + nc + 4
    ix, iv, it, iff = no + nc, no + nc + 1, no + nc + 2, no + nc + 3
    m = 2
    A = np.zeros((n, n))
    B = np.zeros((n, m))
    A[:no, :no] = Ao
    # Otolith driven by f_v - u1 - g θ.
    A[:no, iff] = Bo[:, 0]
    A[:no, it] = -g * Bo[:, 0]
    B[:no, 0] = -Bo[:, 0]
    A[no : no + nc, no : no + nc] = Ac
    B[no : no + nc, 1] = -Bc[:, 0]  # canal driven by 0 - θ̇ = -u2
    A[ix, iv] = 1.0
    B[iv, 0] = 1.0
    B[it, 1] = 1.0
    A[iff, iff] = -w.a_n
    Q = np.zeros((n, n))
    co = np.zeros(n)
    co[:no] = Co[0]
    cc = np.zeros(n)
    cc[no : no + nc] = Cc[0]
    Q += w.q_f * np.outer(co, co) + w.q_w * np.outer(cc, cc)
    Q[ix, ix] += w.r_x
    Q[iv, iv] += w.r_v
    Q[it, it] += w.r_t
    R = np.diag([w.r_u1, w.r_u2])
    if not tilt:  # no tilt DOF (heave): drop u2; θ (always 0) made a stable dummy mode
        B = B[:, :1]
        R = R[:1, :1]
        A[it, it] = -1.0
    P = linalg.solve_continuous_are(A, B, Q, R)
    K = np.linalg.solve(R, B.T @ P)
    Ad_o, Bd_o = _zoh(Ao, Bo, dt)
    Ad_c, Bd_c = _zoh(Ac, Bc, dt)
    return _Lq(K, (Ao, Bo, Co), (Ac, Bc, Cc), Ad_o, Bd_o, Ad_c, Bd_c)


def design_yaw(w: OptimalWeights, dt: float) -> _Lq:
    """States [zc(3), ψ, r_v]; input u = yaw rate; canal driven by r_v - u."""
    Ac, Bc, Cc = _ss(*vestibular.Canal().tf())
    nc = Ac.shape[0]
    n = nc + 2
    A = np.zeros((n, n))
    B = np.zeros((n, 1))
    A[:nc, :nc] = Ac
    A[:nc, nc + 1] = Bc[:, 0]
    B[:nc, 0] = -Bc[:, 0]
    B[nc, 0] = 1.0
    A[nc + 1, nc + 1] = -w.a_n
    cc = np.zeros(n)
    cc[:nc] = Cc[0]
    Q = w.q_w * np.outer(cc, cc)
    Q[nc, nc] += w.r_x
    R = np.array([[w.r_u2]])
    P = linalg.solve_continuous_are(A, B, Q, R)
    K = np.linalg.solve(R, B.T @ P)
    Ad_c, Bd_c = _zoh(Ac, Bc, dt)
    return _Lq(K, None, (Ac, Bc, Cc), None, None, Ad_c, Bd_c)


def run(cfg: Config, vehicle: FloatArray, tick_dt_s: float = 1e-3) -> FloatArray:
    """The optimal filter on ``vehicle`` (n, 7); 19-column rows like the core's."""
    g = cfg.mpc.gravity_m_s2
    dt = tick_dt_s
    d = _core.axis_bounds(json.dumps(cfg.to_dict()))
    laws = {
        "surge": design_translational(OptimalWeights(), g, True, dt),
        "sway": design_translational(OptimalWeights(), g, True, dt),
        "heave": design_translational(HEAVE, g, False, dt),
    }
    yaw_law = design_yaw(YAW, dt)
    zo = {a: np.zeros(2) for a in laws}
    zc = {a: np.zeros(3) for a in (*laws, "yaw")}
    lin = {a: [0.0, 0.0] for a in ("surge", "sway", "heave", "yaw")}
    tilt = {a: [0.0, 0.0] for a in ("surge", "sway")}
    t0, t1 = float(vehicle[0, 0]), float(vehicle[-1, 0])
    n = math.floor((t1 - t0) / dt + 1e-9) + 1
    out = np.zeros((n, 19))
    held = np.array([0.0, 0.0, g, 0.0, 0.0, 0.0])
    nxt = 0
    for k in range(n):
        t_k = t0 + k * dt
        while nxt < len(vehicle) and vehicle[nxt, 0] <= t_k + 1e-9 * dt:
            held = vehicle[nxt, 1:7]
            nxt += 1
        refs = {"surge": held[0], "sway": held[1], "heave": held[2] - g}
        acc: dict[str, tuple[float, float]] = {}
        for axis, law in laws.items():
            x, v = lin[axis]
            th, om = tilt.get(axis, [0.0, 0.0])
            X = np.concatenate([zo[axis], zc[axis], [x, v, th, refs[axis]]])
            u = -law.K @ X
            a_lin, _ = d[axis][0].saturate(x, v, float(u[0]), dt)
            a_tilt = 0.0
            tdof = d[axis][1]
            if tdof is not None and len(u) > 1:
                a_tilt, _ = tdof.saturate(th, om, (float(u[1]) - om) / dt, dt)
            acc[axis] = (a_lin, a_tilt)
            # Internal vestibular error models, driven by what is actually applied.
            assert law.Ad_o is not None and law.Bd_o is not None
            e_f = refs[axis] - (a_lin + g * th)
            zo[axis] = law.Ad_o @ zo[axis] + law.Bd_o[:, 0] * e_f
            zc[axis] = law.Ad_c @ zc[axis] + law.Bd_c[:, 0] * (-(om + a_tilt * dt))
        psi, rate = lin["yaw"]
        Xy = np.concatenate([zc["yaw"], [psi, held[5]]])
        u_y = float((-yaw_law.K @ Xy)[0])
        a_yaw, _ = d["yaw"][0].saturate(psi, rate, (u_y - rate) / dt, dt)
        zc["yaw"] = yaw_law.Ad_c @ zc["yaw"] + yaw_law.Bd_c[:, 0] * (held[5] - (rate + a_yaw * dt))
        pitch, roll = -tilt["surge"][0], tilt["sway"][0]
        row = out[k]
        row[0] = t_k
        row[1:4] = (lin["surge"][0], lin["sway"][0], lin["heave"][0])
        row[4:7] = (roll, pitch, psi)
        row[7:10] = (lin["surge"][1], lin["sway"][1], lin["heave"][1])
        row[10:13] = (acc["surge"][0], acc["sway"][0], acc["heave"][0])
        row[13:16] = (tilt["sway"][1], -tilt["surge"][1], rate)
        row[16] = acc["surge"][0] - g * math.sin(pitch)
        row[17] = acc["sway"][0] + g * math.sin(roll)
        row[18] = acc["heave"][0] + g * math.cos(roll) * math.cos(pitch)
        for axis in ("surge", "sway", "heave"):
            s, a = lin[axis], acc[axis][0]
            s[0] += s[1] * dt + 0.5 * a * dt * dt
            s[1] += a * dt
        for axis, s in tilt.items():
            a = acc[axis][1]
            s[0] += s[1] * dt + 0.5 * a * dt * dt
            s[1] += a * dt
        s = lin["yaw"]
        s[0] += s[1] * dt + 0.5 * a_yaw * dt * dt
        s[1] += a_yaw * dt
    return out
