"""Objective cueing-fidelity metrics of one cued drive (vehicle in, simulator out).

Axes: ``surge``, ``sway``, ``heave`` compare specific force (heave on ``fz - g``) and their
otolith-perceived versions; ``roll``, ``pitch``, ``yaw`` compare angular rates and their
canal-perceived versions (``mca_server.fidelity.vestibular``). Per axis:

``rmse``            RMS of ``sim - vehicle`` (m/s^2 or rad/s)
``rmse_perceived``  same after the vestibular model
``corr``            Pearson correlation of the raw signals (NaN if one is constant)
``delay_s``         lag of the highest interior peak of the normalised cross-correlation of
                    the mean-removed raw signals within +-``MAX_LAG_S`` (parabolic sub-sample
                    refinement); NaN if it has no peak inside the window (a correlation
                    still rising at the edge); positive = the simulator lags
``false_cue_s``     time with the perceived sim and vehicle of opposite sign while both exceed
                    the threshold (0.15 m/s^2 specific force, seed Table 3; 2 deg/s rate)
``false_cue_share`` the same as a share of the drive
``excess_max``      the largest cue beyond the vehicle's own signal, raw: where the two have
                    the same sign ``|sim| - |vehicle|``, where they differ ``|sim|`` (0 if the
                    cue never exceeds the vehicle); a wrong-way or overshooting spike
``excess_s``        time with that excess above the threshold of ``false_cue_s``
``pos_use``         max |position| / limit of the linear DOF (heave: z; yaw: yaw angle)
``vel_use``         max |velocity| / limit
``tilt_use``        max |tilt angle| / limit (surge: pitch, sway: roll; roll/pitch rows: the
                    platform angle)
``tilt_rate_use``   max |tilt rate| / limit
``violations``      ticks outside any configured limit of that platform axis (position,
                    velocity, acceleration; angle, rate, angular acceleration by finite
                    difference of the rate) beyond a relative tolerance of ``VIOLATION_TOL``
``bound_<name>``    share of ticks where that limit is touched, from the outputs:
                    ``|value| >= (1 - 1e-3) limit``, for pos, vel, acc, tilt, tilt_rate,
                    tilt_acc (any algorithm)
``core_bound_*``    for the core's algorithms (mpc, washout): the share of ticks each
                    saturation bound (braking, velocity_limit, performance, viability)
                    clamped the DOF, from the core's per-tick diagnostics (``core_bounds``)

``summary`` adds drive-level figures: ``rmse_sf`` (RMS of the norm of the 3-D specific-force
error), ``rmse_sf_perceived``, ``violations`` (total) and ``duration_s``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
from numpy.typing import NDArray
from scipy import signal

from mca_server.config import Config
from mca_server.errors import McaError
from mca_server.fidelity import vestibular

FloatArray = NDArray[np.float64]

G_M_S2 = 9.80665
SF_THRESHOLD_M_S2 = 0.15
RATE_THRESHOLD_RAD_S = math.radians(2.0)
MAX_LAG_S = 1.0
VIOLATION_TOL = 1e-6
ACTIVE_TOL = 1e-3

#: Output columns of the cueing core (offline cueing CSV contract).
OUT_COLUMNS = (
    "t", "x", "y", "z", "roll", "pitch", "yaw", "vx", "vy", "vz",
    "ax", "ay", "az", "roll_rate", "pitch_rate", "yaw_rate", "fx", "fy", "fz",
)  # fmt: skip
_C = {name: i for i, name in enumerate(OUT_COLUMNS)}

#: Metric rows: axis -> (vehicle column in [t,ax,ay,az,p,q,r], sim column, kind).
AXES: dict[str, tuple[int, str, str]] = {
    "surge": (1, "fx", "sf"),
    "sway": (2, "fy", "sf"),
    "heave": (3, "fz", "sf"),
    "roll": (4, "roll_rate", "rate"),
    "pitch": (5, "pitch_rate", "rate"),
    "yaw": (6, "yaw_rate", "rate"),
}
#: Platform DOFs whose limits each metric row reports: (linear/rotation axis, pos, vel, acc
#: columns), (tilt axis, angle, rate columns) or None.
_WORKSPACE: dict[str, tuple[tuple[str, str, str, str] | None, tuple[str, str, str] | None]] = {
    "surge": (("surge", "x", "vx", "ax"), ("pitch", "pitch", "pitch_rate")),
    "sway": (("sway", "y", "vy", "ay"), ("roll", "roll", "roll_rate")),
    "heave": (("heave", "z", "vz", "az"), None),
    "roll": (None, ("roll", "roll", "roll_rate")),
    "pitch": (None, ("pitch", "pitch", "pitch_rate")),
    "yaw": (None, ("yaw", "yaw", "yaw_rate")),
}


def rmse(a: FloatArray, b: FloatArray) -> float:
    return float(np.sqrt(np.mean((np.asarray(a) - np.asarray(b)) ** 2)))


def pearson(a: FloatArray, b: FloatArray) -> float:
    a0, b0 = a - a.mean(), b - b.mean()
    den = math.sqrt(float(np.dot(a0, a0)) * float(np.dot(b0, b0)))
    return float(np.dot(a0, b0) / den) if den > 1e-300 else math.nan


def delay_s(
    reference: FloatArray, response: FloatArray, dt_s: float, max_lag_s: float = MAX_LAG_S
) -> float:
    """Lag (s) maximising the normalised cross-correlation; positive when ``response`` lags.

    At each lag the correlation is normalised by the energies of the two overlapping
    segments (a correlation coefficient per lag), so finite-length edges do not bias the
    peak; the peak is refined to sub-sample by a parabola through its neighbours.
    """
    n = min(len(reference), len(response))
    a = reference[:n] - reference[:n].mean()
    b = response[:n] - response[:n].mean()
    if not (np.any(a) and np.any(b)):
        return math.nan
    max_lag = min(round(max_lag_s / dt_s), n // 2)
    xc = signal.correlate(b, a, mode="full", method="fft")
    lags = signal.correlation_lags(n, n, mode="full")
    m = np.abs(lags) <= max_lag
    xc, lags = xc[m], lags[m]
    ca = np.concatenate([[0.0], np.cumsum(a * a)])
    cb = np.concatenate([[0.0], np.cumsum(b * b)])
    pos = lags >= 0
    L = np.abs(lags)
    # lag >= 0: a[0:n-L] with b[L:n]; lag < 0: a[L:n] with b[0:n-L].
    ea = np.where(pos, ca[n - L], ca[n] - ca[L])
    eb = np.where(pos, cb[n] - cb[L], cb[n - L])
    rho = xc / np.sqrt(np.maximum(ea * eb, 1e-300))
    # The highest positive local maximum strictly inside the window: a correlation that
    # still rises at the window's edge has no peak there (a high-passed cue leads its
    # input at low frequency), and reporting the edge would be the window, not a delay.
    inner = np.flatnonzero(
        (rho[1:-1] > 0) & (rho[1:-1] >= rho[:-2]) & (rho[1:-1] > rho[2:])
    )  # fmt: skip
    if len(inner) == 0:
        return math.nan
    k = int(inner[np.argmax(rho[1:-1][inner])]) + 1
    y0, y1, y2 = rho[k - 1], rho[k], rho[k + 1]
    den = y0 - 2 * y1 + y2
    lag = float(lags[k]) + (0.5 * (y0 - y2) / den if den < 0 else 0.0)
    return lag * dt_s


def false_cue_mask(
    perc_vehicle: FloatArray, perc_sim: FloatArray, threshold: float
) -> NDArray[np.bool_]:
    return (
        (np.sign(perc_vehicle) * np.sign(perc_sim) < 0)
        & (np.abs(perc_vehicle) > threshold)
        & (np.abs(perc_sim) > threshold)
    )


def excess(vehicle: FloatArray, sim: FloatArray) -> FloatArray:
    """Per tick, how far the cue goes beyond the vehicle's signal (>= 0): ``|sim| -
    |vehicle|`` where both have the same sign (or the vehicle is 0), ``|sim|`` where the
    signs differ."""
    same = np.sign(sim) * np.sign(vehicle) >= 0.0
    return np.maximum(np.where(same, np.abs(sim) - np.abs(vehicle), np.abs(sim)), 0.0)


def resample_vehicle(vehicle: FloatArray, t_s: FloatArray) -> FloatArray:
    """Vehicle rows at the simulator's times by zero-order hold (what the core sees)."""
    idx = np.searchsorted(vehicle[:, 0], t_s + 1e-9, side="right") - 1
    return vehicle[np.clip(idx, 0, len(vehicle) - 1)]


def perceive(kind: str, x: FloatArray, dt_s: float) -> FloatArray:
    return vestibular.otolith(x, dt_s) if kind == "sf" else vestibular.canal(x, dt_s)


def axis_metrics(
    vehicle: FloatArray, sim: FloatArray, config: Config
) -> dict[str, dict[str, float]]:
    """Per-axis metrics (see the module doc) of a cued drive."""
    if sim.ndim != 2 or sim.shape[1] != len(OUT_COLUMNS) or sim.shape[0] < 10:
        raise McaError(f"simulator output must be (m, 19) with m >= 10, got {sim.shape}")
    t = sim[:, 0]
    dt = float(np.median(np.diff(t)))
    veh = resample_vehicle(vehicle, t)
    out: dict[str, dict[str, float]] = {}
    for axis, (vcol, scol, kind) in AXES.items():
        v = veh[:, vcol].copy()
        s = sim[:, _C[scol]].copy()
        if axis == "heave":
            v -= G_M_S2
            s -= G_M_S2
        pv, ps = perceive(kind, v, dt), perceive(kind, s, dt)
        thr = SF_THRESHOLD_M_S2 if kind == "sf" else RATE_THRESHOLD_RAD_S
        fc = false_cue_mask(pv, ps, thr)
        row = {
            "rmse": rmse(s, v),
            "rmse_perceived": rmse(ps, pv),
            "corr": pearson(v, s),
            "delay_s": delay_s(v, s, dt),
            "false_cue_s": float(fc.sum()) * dt,
            "false_cue_share": float(fc.mean()),
        }
        ex = excess(v, s)
        row["excess_max"] = float(ex.max())
        row["excess_s"] = float(np.count_nonzero(ex > thr)) * dt
        row.update(workspace(axis, sim, config, dt))
        out[axis] = row
    return out


def workspace(axis: str, sim: FloatArray, config: Config, dt_s: float) -> dict[str, float]:
    """The ``*_use``, ``bound_*`` and ``violations`` metrics of one axis row."""
    lin, rot = _WORKSPACE[axis]
    row: dict[str, float] = {}
    viol = np.zeros(sim.shape[0], dtype=bool)
    if lin is not None:
        name, pc, vc, ac = lin
        lim = config.translation[name]
        for key, col, bound in (("pos", pc, lim.position_m), ("vel", vc, lim.velocity_m_s),
                                ("acc", ac, lim.acceleration_m_s2)):  # fmt: skip
            x = np.abs(sim[:, _C[col]])
            row[f"{key}_use"] = float(x.max() / bound)
            row[f"bound_{key}"] = float(np.mean(x >= (1 - ACTIVE_TOL) * bound))
            viol |= x > bound * (1 + VIOLATION_TOL) + 1e-12
    if rot is not None:
        name, angc, ratec = rot
        rl = config.rotation[name]
        ang = np.abs(sim[:, _C[angc]])
        rate = sim[:, _C[ratec]]
        acc = np.abs(np.diff(rate, prepend=rate[0])) / dt_s
        checks = (
            ("tilt", ang, rl.angle_rad),
            ("tilt_rate", np.abs(rate), rl.rate_rad_s),
            ("tilt_acc", acc, rl.acceleration_rad_s2),
        )
        for key, x, bound in checks:
            row[f"{key}_use"] = float(x.max() / bound)
            row[f"bound_{key}"] = float(np.mean(x >= (1 - ACTIVE_TOL) * bound))
            viol |= x > bound * (1 + VIOLATION_TOL) + 1e-12
    row["violations"] = float(viol.sum())
    return row


#: Codes of ``saturation::Bound`` in the core's per-tick diagnostics.
BOUND_NAMES = ("none", "braking", "velocity_limit", "performance", "viability")


def core_bounds(ticks: FloatArray) -> dict[str, float]:
    """Share of ticks each saturation bound clamped each DOF, from the core's diagnostics.

    ``ticks`` are ``_core.TICK_COLUMNS`` rows (``Cueing.last_tick`` per tick). Keys:
    ``<axis>.core_bound_<name>`` for the linear DOF, ``<axis>.core_tilt_bound_<name>`` for
    the tilt DOF of surge and sway, and ``fallback_share`` (ticks with an axis outside every
    region, i.e. on the documented fallback law).
    """
    from mca_server import _core

    col = {c: i for i, c in enumerate(_core.TICK_COLUMNS)}
    out: dict[str, float] = {}
    for axis in ("surge", "sway", "heave", "yaw"):
        codes = ticks[:, col[f"bound_{axis}"]]
        for k, name in enumerate(BOUND_NAMES[1:], start=1):
            out[f"{axis}.core_bound_{name}"] = float(np.mean(codes == k))
    for axis in ("surge", "sway"):
        codes = ticks[:, col[f"tilt_bound_{axis}"]]
        for k, name in enumerate(BOUND_NAMES[1:], start=1):
            out[f"{axis}.core_tilt_bound_{name}"] = float(np.mean(codes == k))
    mask = ticks[:, col["inside_mask"]].astype(np.int64)
    out["fallback_share"] = float(np.mean(mask != 15))
    return out


def summary(vehicle: FloatArray, sim: FloatArray, config: Config) -> dict[str, float]:
    """Drive-level figures (see the module doc)."""
    t = sim[:, 0]
    dt = float(np.median(np.diff(t)))
    veh = resample_vehicle(vehicle, t)
    err = np.column_stack([sim[:, _C[c]] - veh[:, j] for j, c in ((1, "fx"), (2, "fy"), (3, "fz"))])
    perr = np.column_stack(
        [perceive("sf", sim[:, _C[c]] - (G_M_S2 if c == "fz" else 0.0), dt)
         - perceive("sf", veh[:, j] - (G_M_S2 if c == "fz" else 0.0), dt)
         for j, c in ((1, "fx"), (2, "fy"), (3, "fz"))]
    )  # fmt: skip
    return {
        "rmse_sf": float(np.sqrt(np.mean(np.sum(err**2, axis=1)))),
        "rmse_sf_perceived": float(np.sqrt(np.mean(np.sum(perr**2, axis=1)))),
        "duration_s": float(t[-1] - t[0]),
    }


def evaluate(vehicle: FloatArray, sim: FloatArray, config: Config) -> dict[str, object]:
    """All metrics: ``{"summary": {...}, "axes": {axis: {...}}}``; summary has the total
    ``violations`` over all axes (a tick counted once per axis row it violates)."""
    axes = axis_metrics(vehicle, sim, config)
    summ = summary(vehicle, sim, config)
    summ["violations"] = float(
        sum(r["violations"] for a, r in axes.items() if a in ("surge", "sway", "heave", "yaw"))
    )
    return {"summary": summ, "axes": axes}


def flatten(metrics: Mapping[str, object]) -> dict[str, float]:
    """``{"summary.rmse_sf": .., "surge.rmse": ..}`` for tables."""
    flat: dict[str, float] = {}
    summ = metrics["summary"]
    axes = metrics["axes"]
    assert isinstance(summ, Mapping) and isinstance(axes, Mapping)
    for k, v in summ.items():
        flat[k] = float(v)
    for axis, row in axes.items():
        for k, v in row.items():
            flat[f"{axis}.{k}"] = float(v)
    return flat
