"""MPC formulation of one cueing axis, condensed to a multi-parametric QP.

Derivation with the seed's equation numbers: ``docs/formulation.md``. The result is

    min_z ½ zᵀHz + (Fθ + f)ᵀz   s.t.   A z ≤ b + S θ,   θ_min ≤ θ ≤ θ_max

where z stacks the ``Nc`` free moves (move blocking: u_k = u_{Nc-1} for k ≥ Nc-1) and θ is
the augmented state of eq. (7) (platform state plus the reference r_0; the reference model
of eq. (6) predicts r_k = d^k r_0 with d = ``cueing.<axis>.reference_decay``, d = 1 being
the seed's constant reference A_r = 1). With a trend time τ =
``cueing.<axis>.reference_trend_s`` > 0, θ also holds the reference's rate r'_0 and the
prediction is r_k = d^k r_0 + τ (1 − e^(−k·dt/τ)) r'_0: the rate, extrapolated and fading
with τ (``docs/formulation.md`` §1).
The first ``n_u`` entries of z are the move applied now.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from mca_server.config import Config
from mca_server.errors import BuildError
from mca_server.table.axis import MpQpArrays

F64 = NDArray[np.float64]

#: Sign mapping model tilt -> platform angle (BRIEF: pitch = -tilt_surge, roll = +tilt_sway).
TILT_SIGN = {"surge": -1.0, "sway": 1.0}


@dataclass
class MpQp(MpQpArrays):
    """A multi-parametric QP in the standard form (see module docstring)."""

    parameter_names: list[str]
    input_names: list[str]
    n_u: int
    constraint_labels: list[str]
    # Description of where the problem came from (filled by build_problem).
    axis: str = ""
    model: str = ""
    tracked: str = ""
    tilt: str | None = None
    tilt_sign: float = 0.0
    sample_time_s: float = 0.0
    horizon: int = 0
    control_horizon: int = 0
    input_scale: F64 = field(default_factory=lambda: np.zeros(0))  # |u_i| limits


class _Affine:
    """Collects the cost and constraints as affine expressions e = E_z z + E_θ θ."""

    def __init__(self, n_z: int, n_theta: int) -> None:
        self.H = np.zeros((n_z, n_z))
        self.F = np.zeros((n_z, n_theta))
        self.rows: list[tuple[F64, F64, float, str]] = []  # (a_z, s_theta, b, label)

    def cost(self, weight: float, ez: F64, eth: F64) -> None:
        """Add weight·(ez·z + eth·θ)² to the cost (H, F are of ½zᵀHz + θᵀFᵀz)."""
        if weight == 0.0:
            return
        self.H += 2.0 * weight * np.outer(ez, ez)
        self.F += 2.0 * weight * np.outer(ez, eth)

    def bound(self, label: str, limit: float, ez: F64, eth: F64) -> None:
        """Add |ez·z + eth·θ| ≤ limit as two rows of A z ≤ b + S θ."""
        self.rows.append((ez.copy(), -eth.copy(), limit, f"{label}<="))
        self.rows.append((-ez.copy(), eth.copy(), limit, f"{label}>=-"))


def _prediction(
    a_mat: F64, b_mat: F64, n_steps: int, n_u: int, n_c: int
) -> tuple[list[F64], list[F64], list[F64]]:
    """x_k = Φ_k x_0 + Γ_k z for k = 0..N, and the selector M_k with u_k = M_k z."""
    n_x = a_mat.shape[0]
    n_z = n_u * n_c
    sel = []
    for k in range(n_steps):
        m = np.zeros((n_u, n_z))
        j = min(k, n_c - 1)
        m[:, j * n_u : (j + 1) * n_u] = np.eye(n_u)
        sel.append(m)
    phi = [np.eye(n_x)]
    gam = [np.zeros((n_x, n_z))]
    for k in range(n_steps):
        phi.append(a_mat @ phi[-1])
        gam.append(a_mat @ gam[-1] + b_mat @ sel[k])
    return phi, gam, sel


def _double_integrator(dt_s: float) -> tuple[F64, F64]:
    return np.array([[1.0, dt_s], [0.0, 1.0]]), np.array([[0.5 * dt_s * dt_s], [dt_s]])


def build_problem(cfg: Config, axis: str) -> MpQp:
    """The condensed mp-QP of one cueing axis (surge, sway: 2-DOF; heave, yaw: 1-DOF)."""
    if axis not in cfg.cueing:
        raise BuildError(f"unknown cueing axis '{axis}' (known: {', '.join(cfg.cueing)})")
    cue = cfg.cueing[axis]
    if cue.model not in ("2dof", "1dof"):
        raise BuildError(f"axis '{axis}' uses model '{cue.model}', which has no MPC table")
    mpc = cfg.mpc
    dt_s, n_steps, n_c = cfg.table_sampling(axis)
    g = mpc.gravity_m_s2
    w = cue.weights
    two_dof = cue.model == "2dof"
    tracked = "rate" if axis == "yaw" else "specific_force"

    if axis == "yaw":
        rot = cfg.rotation["yaw"]
        lin = (rot.angle_rad, rot.rate_rad_s, rot.acceleration_rad_s2)
        names = ["pos_rad", "vel_rad_s", "ref_rad_s"]
        inputs = ["acc_rad_s2"]
    else:
        tl = cfg.translation[axis]
        lin = (tl.position_m, tl.velocity_m_s, tl.acceleration_m_s2)
        names = ["pos_m", "vel_m_s", "ref_m_s2"]
        inputs = ["acc_m_s2"]
    pos_max, vel_max, acc_max = lin

    a1, b1 = _double_integrator(dt_s)
    if two_dof:
        assert cue.tilt is not None
        rl = cfg.rotation[cue.tilt]
        tilt_max, rate_max, tacc_max = rl.angle_rad, rl.rate_rad_s, rl.acceleration_rad_s2
        a_mat = np.zeros((4, 4))
        a_mat[:2, :2] = a1
        a_mat[2:, 2:] = a1
        b_mat = np.zeros((4, 2))
        b_mat[:2, :1] = b1
        b_mat[2:, 1:] = b1
        names = ["pos_m", "vel_m_s", "tilt_rad", "tilt_rate_rad_s", "ref_m_s2"]
        inputs = ["lin_acc_m_s2", "tilt_acc_rad_s2"]
        x_max = [pos_max, vel_max, tilt_max, rate_max]
        u_max = [acc_max, tacc_max]
    else:
        a_mat, b_mat = a1, b1
        x_max = [pos_max, vel_max]
        u_max = [acc_max]
    n_x, n_u = a_mat.shape[0], b_mat.shape[1]
    tau_s = cue.reference_trend_s
    theta_abs_max = [*x_max, cue.reference_limit]
    if tau_s > 0.0:
        names.append("ref_rate_rad_s2" if axis == "yaw" else "ref_rate_m_s3")
        theta_abs_max.append(cue.reference_rate_limit)
    n_theta, n_z = len(theta_abs_max), n_u * n_c
    phi, gam, sel = _prediction(a_mat, b_mat, n_steps, n_u, n_c)

    def state(k: int, i: int) -> tuple[F64, F64]:
        """(E_z, E_θ) of state component i at step k."""
        eth = np.zeros(n_theta)
        eth[:n_x] = phi[k][i]
        return gam[k][i].copy(), eth

    def move(k: int, i: int) -> tuple[F64, F64]:
        return sel[k][i].copy(), np.zeros(n_theta)

    ref = np.zeros(n_theta)
    ref[n_x] = 1.0
    ref_rate = np.zeros(n_theta)
    if tau_s > 0.0:
        ref_rate[n_x + 1] = 1.0

    def predicted_reference(k: int) -> F64:
        """θ-coefficients of the predicted reference r_k."""
        trend = tau_s * -np.expm1(-k * dt_s / tau_s) if tau_s > 0.0 else 0.0
        return np.asarray(cue.reference_decay**k * ref + trend * ref_rate, dtype=np.float64)

    ex = _Affine(n_z, n_theta)

    # Cost of eq. (16): tracking error for k = 0..N-1, states for k = 1..N (the terminal
    # weight Q_N equals the stage weight Q), input weight R for k = 0..N-1.
    state_w = [w.position, w.velocity] + ([w.tilt, w.tilt_rate] if two_dof else [])
    input_w = [w.lin_acc] + ([w.tilt_acc] if two_dof else [])
    for k in range(n_steps):
        if tracked == "rate":
            ez, eth = state(k + 1, 1)  # yaw rate after the move
        else:
            ez, eth = move(k, 0)  # linear acceleration ...
            if two_dof:
                tz, tth = state(k, 2)  # ... plus g·tilt (eq. 16, C_m third row)
                ez, eth = ez + g * tz, eth + g * tth
        ex.cost(w.specific_force, ez, eth - predicted_reference(k))
        for i, wi in enumerate(input_w):
            ex.cost(wi, *move(k, i))
    for k in range(1, n_steps + 1):
        for i, wi in enumerate(state_w):
            ex.cost(wi, *state(k, i))

    # Constraints at every predicted step.
    state_names = ["pos", "vel", "tilt", "tilt_rate"]
    input_names = ["acc", "tilt_acc"]
    for k in range(n_c):
        for i in range(n_u):
            ex.bound(f"{input_names[i]}[k={k}]", u_max[i], *move(k, i))
    # Rate-like states (vel, tilt_rate) are affine in k for k ≥ Nc-1 (constant blocked
    # input), so their bounds at Nc-1 < k < N are convex combinations of the bounds at
    # k = Nc-1 (or the box at k = 0) and k = N: dropping them removes a structural LICQ
    # failure (these rows would all be active together) without changing the feasible set.
    rate_like = {1, 3}
    for k in range(1, n_steps + 1):
        for i in range(n_x):
            if i in rate_like and n_c - 1 < k < n_steps:
                continue
            ex.bound(f"{state_names[i]}[k={k}]", x_max[i], *state(k, i))
    # Braking workspace condition eq. (12): |x_i + c_v v_i T + c_u u_i T²/2| ≤ x_max.
    brakes = [(0, 1, 0, cue.braking_time_s, pos_max, "brake")]
    if two_dof:
        brakes.append((2, 3, 1, cue.tilt_braking_time_s, x_max[2], "tilt_brake"))
    for k in range(n_steps):
        for ip, iv, iu, t_s, lim, label in brakes:
            pz, pth = state(k, ip)
            vz, vth = state(k, iv)
            uz, uth = move(k, iu)
            ez = pz + mpc.c_v * t_s * vz + mpc.c_u * 0.5 * t_s * t_s * uz
            eth = pth + mpc.c_v * t_s * vth + mpc.c_u * 0.5 * t_s * t_s * uth
            ex.bound(f"{label}[k={k}]", lim, ez, eth)

    theta_max = np.array(theta_abs_max, dtype=np.float64)
    A, b, S, labels = _clean_rows(ex.rows, theta_max)
    H = 0.5 * (ex.H + ex.H.T)
    return MpQp(
        H=np.ascontiguousarray(H),
        F=np.ascontiguousarray(ex.F),
        f=np.zeros(n_z),
        A=A,
        b=b,
        S=S,
        theta_min=-theta_max,
        theta_max=theta_max.copy(),
        parameter_names=names,
        input_names=inputs,
        n_u=n_u,
        constraint_labels=labels,
        axis=axis,
        model=cue.model,
        tracked=tracked,
        tilt=cue.tilt if two_dof else None,
        tilt_sign=TILT_SIGN.get(axis, 0.0) if two_dof else 0.0,
        sample_time_s=dt_s,
        horizon=n_steps,
        control_horizon=n_c,
        input_scale=np.array(u_max, dtype=np.float64),
    )


def _clean_rows(
    rows: list[tuple[F64, F64, float, str]], theta_abs_max: F64
) -> tuple[F64, F64, F64, list[str]]:
    """Normalise rows to ‖A_i‖ = 1, drop duplicates (keep the tightest) and rows that hold
    for every z over the whole box; raise if a row with A_i = 0 is violated everywhere."""
    best: dict[tuple[float, ...], tuple[F64, F64, float, str]] = {}
    for az, s, b, label in rows:
        nrm = float(np.linalg.norm(az))
        if nrm < 1e-12:
            # A θ-only row: b + Sθ ≥ 0 must hold somewhere in the box, else infeasible.
            worst = b - float(np.abs(s) @ theta_abs_max)
            if worst >= 0.0:
                continue  # holds on the whole box: trivially redundant
            if b + float(np.abs(s) @ theta_abs_max) < 0.0:
                raise BuildError(f"constraint {label} is infeasible on the whole box")
            nrm = max(float(np.linalg.norm(s)), 1e-300)
        az, s, b = az / nrm, s / nrm, b / nrm
        key = tuple(np.round(np.concatenate([az, s]), 12).tolist())
        if key not in best or b < best[key][2]:
            best[key] = (az, s, b, label)
    kept = list(best.values())
    A = np.ascontiguousarray(np.array([r[0] for r in kept], dtype=np.float64))
    S = np.ascontiguousarray(np.array([r[1] for r in kept], dtype=np.float64))
    rhs = np.array([r[2] for r in kept], dtype=np.float64)
    return A, rhs, S, [r[3] for r in kept]
