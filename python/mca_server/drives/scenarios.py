"""Built-in drives, and loading of recorded drives, as offline-cueing input arrays.

Every drive is an ``(n, 7)`` array with columns ``t, ax, ay, az, p, q, r``: the vehicle
specific force in the body frame (m/s^2, ISO 8855, ``az`` about +9.81 at rest) and the body
angular rates (rad/s) -- the offline cueing input format (``mca cue``).

The built-in drives come from the single-track model with tanh-saturated linear tyres,
body roll/pitch modes and a pure-pursuit driver of ``mca_server.drives.vehicle_model`` (see there
for the equations and references), simulated at 1 kHz and resampled to ``rate_hz``.

=====================  =====================================================================
name                   manoeuvre
=====================  =====================================================================
double_lane_change     ISO 3888-1 severe lane change, 80 km/h, 3.5 m offset, sections
                       15/30/25/25/15 m (cosine centre-line transitions), speed held
iso3888_2              ISO 3888-2 obstacle avoidance, 50 km/h, sections 12/13.5/11/12.5/12 m,
                       offset 3.5 m (lane 1 centre to lane 3 centre for a 1.8 m wide car);
                       the model driver follows the centre line, which leaves the lanes at
                       higher speeds (the standard's entry speed is the driver's best)
slalom                 18 m cone spacing, 0.75 m weave, 60 km/h, eight cones
step_accel             +2.5 m/s^2 demand step for 4 s from 36 km/h
ramp_accel             0 -> 3 m/s^2 in 2 s, held 3 s, back to 0 in 2 s, from 36 km/h
braking_step           -6 m/s^2 step from 80 km/h to standstill, then 3 s at rest
launch                 from rest, +3 m/s^2 to 50 km/h, then speed held
sustained_curve        40 m straight, 40 m clothoid, 100 m radius arc at 70 km/h
sine_sweep             open-loop steering chirp 0.1 -> 2 Hz in 30 s at 80 km/h, amplitude for
                       2 m/s^2 steady-state lateral acceleration (ISO 7401 style)
=====================  =====================================================================
"""

from __future__ import annotations

import csv
import functools
import math
from collections.abc import Callable
from pathlib import Path as FsPath

import numpy as np

from mca_server.drives.vehicle_model import (
    FloatArray,
    LongDemand,
    Path,
    VehicleParams,
    simulate,
)
from mca_server.errors import LogError, McaError

#: The built-in drives, in the order reports list them.
NAMES: tuple[str, ...] = (
    "double_lane_change",
    "iso3888_2",
    "slalom",
    "step_accel",
    "ramp_accel",
    "braking_step",
    "launch",
    "sustained_curve",
    "sine_sweep",
)

#: Column names of a drive array (offline cueing input).
COLUMNS: tuple[str, ...] = ("t", "ax", "ay", "az", "p", "q", "r")

KMH = 1.0 / 3.6
VEHICLE_WIDTH_M = 1.8
SIM_DT_S = 1e-3


def _speed(v_m_s: float) -> LongDemand:
    return lambda t, vx: ("speed", v_m_s)


def lane_path(
    sections_m: tuple[float, float, float, float, float],
    offset_m: float,
    lead_in_m: float,
    run_out_m: float,
) -> Path:
    """Centre line of a lane change: straight, cosine transition, side lane, back, exit."""
    s1, s2, s3, s4, _s5 = sections_m
    x = np.arange(0.0, lead_in_m + sum(sections_m) + run_out_m, 0.05)
    u = x - lead_in_m
    y = np.zeros_like(x)
    up = (u >= s1) & (u < s1 + s2)
    y[up] = 0.5 * offset_m * (1.0 - np.cos(math.pi * (u[up] - s1) / s2))
    side = (u >= s1 + s2) & (u < s1 + s2 + s3)
    y[side] = offset_m
    b = s1 + s2 + s3
    down = (u >= b) & (u < b + s4)
    y[down] = 0.5 * offset_m * (1.0 + np.cos(math.pi * (u[down] - b) / s4))
    return Path.from_points(x, y)


def _double_lane_change() -> FloatArray:
    v = 80.0 * KMH
    path = lane_path((15.0, 30.0, 25.0, 25.0, 15.0), 3.5, 50.0, 120.0)
    return simulate((50.0 + 110.0 + 80.0) / v, v, _speed(v), path=path)


def _iso3888_2() -> FloatArray:
    v = 50.0 * KMH
    lane1 = 1.1 * VEHICLE_WIDTH_M + 0.25
    lane3 = VEHICLE_WIDTH_M + 1.0
    offset = lane1 / 2 + 1.0 + lane3 / 2
    path = lane_path((12.0, 13.5, 11.0, 12.5, 12.0), offset, 40.0, 100.0)
    P = VehicleParams(lookahead_s=0.3)  # the short sections need a tighter driver
    return simulate((40.0 + 61.0 + 60.0) / v, v, _speed(v), path=path, params=P)


def _slalom() -> FloatArray:
    v = 60.0 * KMH
    spacing, amp, cones, lead = 18.0, 0.75, 8, 40.0
    x = np.arange(0.0, lead + spacing * (cones + 1) + 120.0, 0.05)
    u = (x - lead) / spacing
    env = np.clip(u, 0.0, 1.0) * np.clip(cones + 1 - u, 0.0, 1.0)  # ramp the weave in/out
    y = amp * env * np.sin(math.pi * u)
    path = Path.from_points(x, y)
    return simulate((lead + spacing * (cones + 1) + 60.0) / v, v, _speed(v), path=path)


def _profile(v0_m_s: float, duration_s: float, acc: Callable[[float, float], float]) -> FloatArray:
    return simulate(duration_s, v0_m_s, lambda t, vx: ("acc", acc(t, vx)))


def _step_accel() -> FloatArray:
    return _profile(36.0 * KMH, 10.0, lambda t, vx: 2.5 if 2.0 <= t < 6.0 else 0.0)


def _ramp(t: float) -> float:
    if t < 2.0:
        return 0.0
    if t < 4.0:
        return 1.5 * (t - 2.0)
    if t < 7.0:
        return 3.0
    if t < 9.0:
        return 3.0 - 1.5 * (t - 7.0)
    return 0.0


def _ramp_accel() -> FloatArray:
    return _profile(36.0 * KMH, 12.0, lambda t, vx: _ramp(t))


def _braking_step() -> FloatArray:
    return _profile(
        80.0 * KMH, 2.0 + 80.0 * KMH / 6.0 + 3.5, lambda t, vx: -6.0 if t >= 2.0 else 0.0
    )


def _launch() -> FloatArray:
    target = 50.0 * KMH

    def demand(t: float, vx: float) -> tuple[str, float]:
        if t < 1.0:
            return ("acc", 0.0)
        if vx < target - 0.3 and t < 1.0 + target / 3.0 + 0.5:
            return ("acc", 3.0)
        return ("speed", target)

    return simulate(10.0, 0.0, demand)


def _sustained_curve() -> FloatArray:
    v, radius, straight, clothoid, arc = 70.0 * KMH, 100.0, 40.0, 40.0, 420.0

    def kappa(s: float) -> float:
        if s < straight:
            return 0.0
        if s < straight + clothoid:
            return (s - straight) / clothoid / radius
        return 1.0 / radius

    path = Path.from_curvature(kappa, straight + clothoid + arc)
    return simulate((straight + clothoid + 360.0) / v, v, _speed(v), path=path)


def sine_sweep(
    v_m_s: float, f1_hz: float, sweep_s: float, ay_m_s2: float, f0_hz: float = 0.1
) -> FloatArray:
    """Open-loop steering chirp ``f0 -> f1`` over ``sweep_s`` after 1 s, amplitude for
    ``ay_m_s2`` steady-state lateral acceleration, speed held at ``v_m_s``."""
    lead_s = 1.0
    P = VehicleParams()
    delta0 = ay_m_s2 * (P.wheelbase_m + P.understeer_rad_per_m_s2 * v_m_s**2) / v_m_s**2

    def steer(t: float) -> float:
        tau = t - lead_s
        if tau < 0.0 or tau > sweep_s:
            return 0.0
        phase = 2.0 * math.pi * (f0_hz * tau + 0.5 * (f1_hz - f0_hz) / sweep_s * tau * tau)
        return delta0 * math.sin(phase)

    return simulate(lead_s + sweep_s + 2.0, v_m_s, _speed(v_m_s), steer=steer, params=P)


def _sine_sweep() -> FloatArray:
    return sine_sweep(80.0 * KMH, 2.0, 30.0, 2.0)


_BUILDERS: dict[str, Callable[[], FloatArray]] = {
    "double_lane_change": _double_lane_change,
    "iso3888_2": _iso3888_2,
    "slalom": _slalom,
    "step_accel": _step_accel,
    "ramp_accel": _ramp_accel,
    "braking_step": _braking_step,
    "launch": _launch,
    "sustained_curve": _sustained_curve,
    "sine_sweep": _sine_sweep,
}


@functools.lru_cache(maxsize=len(NAMES))
def _simulated(name: str) -> FloatArray:
    out = _BUILDERS[name]()
    out.setflags(write=False)
    return out


def trajectory(name: str) -> FloatArray:
    """The full 1 kHz model output of a built-in drive (``vehicle_model.COLUMNS``)."""
    if name not in _BUILDERS:
        raise McaError(f"unknown drive '{name}' (built-in: {', '.join(NAMES)})")
    return _simulated(name).copy()


def drive(name: str, rate_hz: float = 1000.0) -> FloatArray:
    """A built-in drive as ``(n, 7)`` ``[t, ax, ay, az, p, q, r]`` sampled at ``rate_hz``."""
    if not (rate_hz > 0.0 and math.isfinite(rate_hz)):
        raise McaError(f"drive rate_hz must be positive and finite, got {rate_hz!r}")
    full = np.ascontiguousarray(trajectory(name)[:, :7])
    if rate_hz == 1.0 / SIM_DT_S:
        return full
    t_end = full[-1, 0]
    t = np.arange(0.0, t_end + 0.5 / rate_hz, 1.0 / rate_hz)
    t = t[t <= t_end + 1e-12]
    return np.column_stack([t] + [np.interp(t, full[:, 0], full[:, j]) for j in range(1, 7)])


def load_csv(path: str | FsPath) -> FloatArray:
    """Load a drive in the offline-cueing input format (header ``t,ax,ay,az,p,q,r``).

    Columns are found by name (any order, extra columns ignored); times must increase.
    """
    p = FsPath(path)
    try:
        with p.open(newline="", encoding="utf-8") as fh:
            reader = csv.reader(fh)
            header = [h.strip() for h in next(reader)]
            rows = [row for row in reader if row and any(c.strip() for c in row)]
    except OSError as exc:
        raise McaError(f"cannot read drive '{p}': {exc.strerror}") from None
    except StopIteration:
        raise McaError(f"drive '{p}' is empty") from None
    missing = [c for c in COLUMNS if c not in header]
    if missing:
        raise McaError(f"drive '{p}': missing column(s) {', '.join(missing)} in header {header}")
    cols = [header.index(c) for c in COLUMNS]
    try:
        data = np.array([[float(row[j]) for j in cols] for row in rows], dtype=np.float64)
    except (ValueError, IndexError) as exc:
        raise McaError(f"drive '{p}': bad number ({exc})") from None
    _check_drive(data, str(p))
    return data


def save_csv(path: str | FsPath, data: FloatArray) -> None:
    """Write a drive in the offline-cueing input format (exact float round trip)."""
    with FsPath(path).open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(COLUMNS)
        for row in data:
            w.writerow([repr(float(v)) for v in row])


def load_mcap(path: str | FsPath) -> FloatArray:
    """The vehicle inputs of a server log (channel ``.../vehicle/motion``) as a drive.

    Accepts the channel with schema ``mca_msgs/msg/VehicleMotion`` (the samples as sent) or
    ``mca_msgs/msg/ReceivedMotion`` (as the server logged them; only accepted samples are
    kept). Time is the sender's stamp of each sample, shifted to start at 0. Payloads are
    decoded by ``mca_server.wire.protocol`` (the wire format, docs/protocol.md).
    """
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    from mca_server.wire import protocol

    p = FsPath(path)
    payloads: dict[str, list[bytes]] = {}
    try:
        with p.open("rb") as fh:
            reader = make_reader(fh)
            for schema, channel, message in reader.iter_messages():
                if not channel.topic.endswith("vehicle/motion") or schema is None:
                    continue
                payloads.setdefault(schema.name, []).append(message.data)
    except OSError as exc:
        raise LogError(f"cannot read log '{p}': {exc.strerror}") from None
    except (McapError, ValueError, EOFError) as exc:
        raise LogError(f"'{p}': not a readable MCAP file ({exc}); try `mca log recover`") from None
    if "mca_msgs/msg/VehicleMotion" in payloads:
        arr = protocol.vehicle_motion_array(payloads["mca_msgs/msg/VehicleMotion"])
    elif "mca_msgs/msg/ReceivedMotion" in payloads:
        arr = protocol.received_motion_array(payloads["mca_msgs/msg/ReceivedMotion"])
        arr = arr[arr["verdict"] == 0]
    else:
        raise LogError(f"'{p}': no vehicle/motion channel with a known schema")
    if arr.shape[0] < 2:
        raise LogError(f"'{p}': fewer than 2 samples on the vehicle/motion channel")
    arr = np.sort(arr, order="seq")
    t = (arr["stamp_ns"] - arr["stamp_ns"][0]).astype(np.float64) * 1e-9
    data = np.column_stack([t, arr["specific_force"], arr["angular_rate"]]).astype(np.float64)
    _check_drive(data, str(p))
    return data


def load(source: str | FsPath, rate_hz: float = 1000.0) -> tuple[str, FloatArray]:
    """A drive from a built-in name, a ``.csv`` or a ``.mcap`` file: ``(label, array)``."""
    s = str(source)
    if s in _BUILDERS:
        return s, drive(s, rate_hz)
    p = FsPath(s)
    if p.suffix.lower() == ".csv":
        return p.stem, load_csv(p)
    if p.suffix.lower() == ".mcap":
        return p.stem, load_mcap(p)
    raise McaError(f"'{s}' is neither a built-in drive ({', '.join(NAMES)}) nor a .csv/.mcap file")


def _check_drive(data: FloatArray, where: str) -> None:
    if data.ndim != 2 or data.shape[1] != 7 or data.shape[0] < 2:
        raise McaError(f"drive '{where}': need at least 2 rows of 7 columns, got {data.shape}")
    if not np.all(np.isfinite(data)):
        raise McaError(f"drive '{where}': non-finite values")
    if not np.all(np.diff(data[:, 0]) > 0):
        raise McaError(f"drive '{where}': time column must strictly increase")
