"""Transitions and returns a driver could feel: the engage, the stale-input park at a drive's
end, and the swing of the platform past neutral after a manoeuvre.

``transition_metrics`` runs a core algorithm **supervised** on the drive with its first
sample held for ``engage_time_s + 1 s`` before it: engage at the first tick (into the
drive's initial state), cue the drive, then no more input (the core parks after
``supervisor.stale_timeout_s``) until Idle. Figures (specific force per axis: surge ``fx``,
sway ``fy``, heave ``fz - g``):

``engage.sf_dev``         max |f_sim - ramp * f_vehicle| while Engaging (m/s^2)
``engage.tilt_rate_deg_s`` max |roll rate|, |pitch rate| while Engaging
``park.sf_start``         max |g sin(tilt)| of surge and sway on the first Parking tick: the
                          part of the felt force the tilt holds when the park starts, which
                          the park cancels with the rail as far as the rail has room for it
``park.sf_max``           max |f_sim| while Parking (neutral: f = 0)
``park.sf_floor``         where ``park.sf_max`` is above its 0.3 m/s^2 target only: the least
                          ``park.sf_max`` of surge and sway any park within the limits and the
                          3 deg/s tilt rate could keep from the state the park starts in
                          (``fidelity.park_floor``, a linear programme)
``park.tilt_rate_deg_s``  max |roll rate|, |pitch rate| while Parking
``park.time_s``           time in Parking; ``park.neutral`` 1 if it ended at neutral

``return_overshoot`` (per surge/sway axis, any algorithm): after each excursion of the rail
beyond 10 % of its limit, the peak of the next excursion on the other side of neutral as a
share of it, counted only where the vehicle's specific force on that axis stays below the
0.15 m/s^2 threshold through that next excursion (a swing the drive did not ask for); the
largest such share, 0 if none.

Targets (issue 14): ``park.sf_max`` and ``engage.sf_dev`` <= 0.3 m/s^2, tilt rates <= 3 deg/s,
``return_overshoot`` <= 0.1.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from mca_server.config import Config
from mca_server.fidelity import metrics, park_floor

FloatArray = NDArray[np.float64]

_C = {name: i for i, name in enumerate(metrics.OUT_COLUMNS)}
#: Simulator specific-force columns and the vehicle columns they cue.
_SF = (("fx", 1), ("fy", 2), ("fz", 3))
#: Excursions smaller than this share of the rail limit are not judged.
MIN_EXCURSION_SHARE = 0.1
#: The park's felt-force target (issue 14); above it, the floor is computed.
PARK_SF_TARGET_M_S2 = 0.3
#: The 2-DOF axes: (axis, position, velocity, acceleration, felt force) columns.
_TILTED = (("surge", "x", "vx", "ax", "fx"), ("sway", "y", "vy", "ay", "fy"))


def _run_supervised(
    cfg: Config, vehicle: FloatArray, algorithm: str
) -> tuple[FloatArray, list[str]]:
    from mca_server import _core
    from mca_server.online.cue import TICK_RATE_HZ, check_vehicle, table_for

    rows = check_vehicle(vehicle)
    lead_s = cfg.supervisor.engage_time_s + 1.0
    lead = np.repeat(rows[:1], int(lead_s * TICK_RATE_HZ), axis=0)
    lead[:, 0] = rows[0, 0] - lead_s + np.arange(len(lead)) / TICK_RATE_HZ
    rows = np.concatenate([lead, rows])
    c = _core.Cueing(str(table_for(cfg)), algorithm, TICK_RATE_HZ, True)
    c.request("engage")
    dt = 1.0 / TICK_RATE_HZ
    t0 = float(rows[0, 0])
    n = int((rows[-1, 0] - t0) / dt + 1e-9) + 1
    extra = int((cfg.supervisor.stale_timeout_s + cfg.supervisor.park_time_s + 1.0) / dt)
    out = np.empty((n + extra, 19))
    states: list[str] = []
    nxt = 0
    for k in range(n + extra):
        due = t0 + k * dt + 1e-9 * dt
        while k < n and nxt < len(rows) and rows[nxt, 0] <= due:
            c.push([float(nxt + 1), *rows[nxt].tolist()])
            nxt += 1
        out[k] = c.step(None)
        out[k, 0] = t0 + k * dt
        states.append(c.state)
        if k >= n and c.state == "idle":
            return out[: k + 1], states
    return out, states


def transition_metrics(cfg: Config, vehicle: FloatArray, algorithm: str) -> dict[str, float]:
    """Engage and stale-input park figures of a core algorithm (module doc)."""
    from mca_server.online.cue import TICK_RATE_HZ

    sim, states = _run_supervised(cfg, vehicle, algorithm)
    st = np.array(states)
    g = metrics.G_M_S2
    veh = metrics.resample_vehicle(vehicle, sim[:, 0])
    f_sim = np.column_stack([sim[:, _C[c]] - (g if c == "fz" else 0.0) for c, _ in _SF])
    f_veh = np.column_stack([veh[:, j] - (g if c == "fz" else 0.0) for c, j in _SF])
    tilt_rate = np.maximum(np.abs(sim[:, _C["roll_rate"]]), np.abs(sim[:, _C["pitch_rate"]]))
    out: dict[str, float] = {}
    eng = np.flatnonzero(st == "engaging")
    if len(eng):
        ramp = np.clip((eng - eng[0] + 1) / max(len(eng), 1), 0.0, 1.0)[:, None]
        out["engage.sf_dev"] = float(np.abs(f_sim[eng] - ramp * f_veh[eng]).max())
        out["engage.tilt_rate_deg_s"] = math.degrees(float(tilt_rate[eng].max()))
    park = np.flatnonzero(st == "parking")
    if len(park):
        tilt = sim[park[0], [_C["roll"], _C["pitch"]]]
        out["park.sf_start"] = float(np.abs(g * np.sin(tilt)).max())
        out["park.sf_max"] = float(np.abs(f_sim[park]).max())
        if out["park.sf_max"] > PARK_SF_TARGET_M_S2:
            out["park.sf_floor"] = _park_floor(cfg, sim[park[0]], 1.0 / TICK_RATE_HZ)
        out["park.tilt_rate_deg_s"] = math.degrees(float(tilt_rate[park].max()))
        out["park.time_s"] = len(park) * float(np.median(np.diff(sim[:, 0])))
        out["park.neutral"] = float(states[-1] == "idle" and out["park.time_s"] <
                                    cfg.supervisor.park_time_s)  # fmt: skip
    return out


def _park_floor(cfg: Config, row: FloatArray, dt_s: float) -> float:
    """``park_floor`` of the surge and sway states in the first Parking row: the rail's
    position and velocity, and the tilt's share of the felt force (``f_sim − a``)."""
    starts = {
        axis: (float(row[_C[p]]), float(row[_C[v]]), float(row[_C[f]] - row[_C[a]]))
        for axis, p, v, a, f in _TILTED
    }
    return park_floor.park_floor(cfg, starts, dt_s)


def worst_swing(pos: FloatArray, vehicle_sf: FloatArray, limit: float) -> tuple[float, int, int]:
    """(share, peak, end) of the largest unasked swing past neutral: its share of the
    excursion before it, the tick of that excursion's peak and the tick where the swing's
    own excursion ends; (0.0, -1, -1) if there is none."""
    sign = np.sign(pos)
    nz = np.flatnonzero(sign)
    if len(nz) == 0:
        return 0.0, -1, -1
    # Exact zeros belong to the excursion before them (the first ones to the first).
    last = np.maximum.accumulate(np.where(sign != 0, np.arange(len(sign)), -1))
    sign = sign[np.where(last >= 0, last, nz[0])]
    cuts = np.flatnonzero(np.diff(sign) != 0) + 1
    bounds = [0, *cuts.tolist(), len(pos)]
    segs = [(bounds[i], bounds[i + 1]) for i in range(len(bounds) - 1)]
    peaks = [float(np.abs(pos[a:b]).max()) if b > a else 0.0 for a, b in segs]
    worst = (0.0, -1, -1)
    for i in range(len(segs) - 1):
        if peaks[i] < MIN_EXCURSION_SHARE * limit:
            continue
        a, b = segs[i + 1]
        if np.abs(vehicle_sf[a:b]).max() >= metrics.SF_THRESHOLD_M_S2:
            continue  # the drive asked for that side
        share = peaks[i + 1] / peaks[i]
        if share > worst[0]:
            a0, b0 = segs[i]
            worst = (share, a0 + int(np.argmax(np.abs(pos[a0:b0]))), b)
    return worst


def return_overshoot(pos: FloatArray, vehicle_sf: FloatArray, limit: float) -> float:
    """The largest unasked swing past neutral as a share of the excursion before it."""
    return worst_swing(pos, vehicle_sf, limit)[0]


def overshoot_metrics(vehicle: FloatArray, sim: FloatArray, cfg: Config) -> dict[str, float]:
    """``surge.return_overshoot`` and ``sway.return_overshoot`` of a cued drive."""
    veh = metrics.resample_vehicle(vehicle, sim[:, 0])
    out = {}
    for axis, pc, vc in (("surge", "x", 1), ("sway", "y", 2)):
        lim = cfg.translation[axis].position_m
        out[f"{axis}.return_overshoot"] = return_overshoot(sim[:, _C[pc]], veh[:, vc], lim)
    return out
