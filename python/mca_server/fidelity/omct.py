"""Objective Motion Cueing Test (OMCT, ICAO 9625 Vol. 1, 4th ed., frequency-domain test).

Sinusoidal vehicle inputs at the 12 standard frequencies ``10^(-1 + k/5)`` rad/s,
``k = 0..11`` (0.1 ... 15.85 rad/s) go through the *whole* algorithm (any callable that maps
a drive ``(n, 7)`` to the 19-column simulator output, e.g. ``mca_server.online.cue.cue``), one run
per test and frequency starting from rest.

Tests (input column of the drive -> output column of the simulator):

==========  =================  =====================  =================================
test        input              output                 unit of the gain
==========  =================  =====================  =================================
surge       ax (sp. force)     fx                     (m/s^2)/(m/s^2)
sway        ay                 fy                     (m/s^2)/(m/s^2)
heave       az - g             fz - g                 (m/s^2)/(m/s^2)
roll        p (rate)           roll_rate              (rad/s)/(rad/s) (= angle/angle)
pitch       q                  pitch_rate             (rad/s)/(rad/s)
yaw         r                  yaw_rate               (rad/s)/(rad/s)
surge_pitch ax                 pitch (angle)          rad/(m/s^2), tilt coordination
sway_roll   ay                 roll (angle)           rad/(m/s^2), tilt coordination
==========  =================  =====================  =================================

Amplitudes (small enough to stay linear -- no limit is reached): specific force
``A = 0.3 m/s^2`` on surge and sway (tilt 1.8 deg for full tilt coordination, far below the
12 deg / 6 deg/s / 11 deg/s^2 limits), ``0.2 m/s^2`` on heave; angular rates
``A(w) = min(0.3 rate_limit, 0.3 angle_limit w, 0.3 acc_limit / w)`` of that platform
axis. Each fit also reports ``residual`` (RMS of what the sinusoid does not explain, over
its amplitude): a large value flags a non-linear point.

Estimation: the input starts at ``t = 0`` from rest with a raised-cosine fade-in over the
first period; the first ``max(2 periods, 10 s)`` are discarded (transients of the slow
washout modes), then ``y = a sin(wt) + b cos(wt) + c`` is fitted by least squares over an
integer number of periods, at least 2 and at least 5 s. Gain ``= |(a, b)| / A``,
phase ``= atan2(b, a)`` in degrees in (-180, 180] (negative = lag).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from mca_server.config import Config

FloatArray = NDArray[np.float64]
Run = Callable[[FloatArray], FloatArray]

G_M_S2 = 9.80665
#: ICAO 9625 OMCT frequencies (rad/s).
FREQUENCIES_RAD_S: tuple[float, ...] = tuple(10.0 ** (-1.0 + k / 5.0) for k in range(12))

_OUT = {
    name: i
    for i, name in enumerate(
        ("t", "x", "y", "z", "roll", "pitch", "yaw", "vx", "vy", "vz", "ax", "ay", "az",
         "roll_rate", "pitch_rate", "yaw_rate", "fx", "fy", "fz")
    )
}  # fmt: skip


@dataclass(frozen=True)
class Test:
    """One OMCT test: input column of the drive, output column of the simulator."""

    name: str
    input_col: int  # in [t, ax, ay, az, p, q, r]
    output: str
    kind: str  # "sf" (specific force) or "rate"
    rot_axis: str | None = None  # platform axis whose limits set a rate amplitude


TESTS: dict[str, Test] = {
    t.name: t
    for t in (
        Test("surge", 1, "fx", "sf"),
        Test("sway", 2, "fy", "sf"),
        Test("heave", 3, "fz", "sf"),
        Test("roll", 4, "roll_rate", "rate", "roll"),
        Test("pitch", 5, "pitch_rate", "rate", "pitch"),
        Test("yaw", 6, "yaw_rate", "rate", "yaw"),
        Test("surge_pitch", 1, "pitch", "sf"),
        Test("sway_roll", 2, "roll", "sf"),
    )
}
DIRECT = ("surge", "sway", "heave", "roll", "pitch", "yaw")
CROSS = ("surge_pitch", "sway_roll")


@dataclass(frozen=True)
class Point:
    """Gain and phase of one test at one frequency."""

    omega_rad_s: float
    amplitude: float
    gain: float
    phase_deg: float
    residual: float


def amplitude(test: Test, omega_rad_s: float, config: Config | None) -> float:
    """Input amplitude of ``test`` at ``omega`` (see the module doc)."""
    if test.kind == "sf":
        return 0.2 if test.input_col == 3 else 0.3
    assert test.rot_axis is not None
    if config is None:
        return 0.02
    lim = config.rotation[test.rot_axis]
    return 0.3 * min(
        lim.rate_rad_s, lim.angle_rad * omega_rad_s, lim.acceleration_rad_s2 / omega_rad_s
    )


def timing(omega_rad_s: float) -> tuple[float, float]:
    """(discarded time, fitted time) in seconds for one frequency."""
    period = 2.0 * math.pi / omega_rad_s
    discard = max(2.0 * period, 10.0)
    n_fit = max(2, math.ceil(5.0 / period))
    return discard, n_fit * period


def sine_drive(test: Test, omega_rad_s: float, amp: float, rate_hz: float) -> FloatArray:
    """The drive of one test point: rest plus ``amp sin(wt)`` on the input column."""
    discard, fit = timing(omega_rad_s)
    t = np.arange(0.0, discard + fit + 1.0 / rate_hz, 1.0 / rate_hz)
    period = 2.0 * math.pi / omega_rad_s
    fade = np.where(t < period, 0.5 * (1.0 - np.cos(math.pi * t / period)), 1.0)
    d = np.zeros((len(t), 7))
    d[:, 0] = t
    d[:, 3] = G_M_S2
    d[:, test.input_col] += amp * fade * np.sin(omega_rad_s * t)
    return d


def fit_sine(t: FloatArray, y: FloatArray, omega_rad_s: float) -> tuple[float, float, float]:
    """Least-squares ``y = a sin(wt) + b cos(wt) + c``: (amplitude, phase rad, residual)."""
    M = np.column_stack([np.sin(omega_rad_s * t), np.cos(omega_rad_s * t), np.ones_like(t)])
    coef, *_ = np.linalg.lstsq(M, y, rcond=None)
    a, b = float(coef[0]), float(coef[1])
    amp = math.hypot(a, b)
    res = float(np.sqrt(np.mean((y - M @ coef) ** 2)))
    return amp, math.atan2(b, a), res / amp if amp > 1e-15 else math.inf


def _fit_point(test: Test, w: float, amp: float, sim: FloatArray, rate_hz: float) -> Point:
    discard, fit = timing(w)
    t = sim[:, 0]
    m = (t >= discard) & (t < discard + fit - 0.5 / rate_hz)
    y = sim[m, _OUT[test.output]]
    if test.output == "fz":
        y = y - G_M_S2
    y_amp, phase, res = fit_sine(t[m], y, w)
    ph = math.degrees(phase)
    ph = ph - 360.0 if ph > 180.0 else ph
    return Point(w, amp, y_amp / amp, ph, res)


def measure(
    run: Run, test: Test, omega_rad_s: float, config: Config | None = None, rate_hz: float = 1000.0
) -> Point:
    """Gain and phase of ``run`` for one test at one frequency."""
    amp = amplitude(test, omega_rad_s, config)
    sim = run(sine_drive(test, omega_rad_s, amp, rate_hz))
    return _fit_point(test, omega_rad_s, amp, sim, rate_hz)


def omct(
    run: Run,
    config: Config | None = None,
    tests: Sequence[str] = DIRECT + CROSS,
    frequencies: Sequence[float] = FREQUENCIES_RAD_S,
    rate_hz: float = 1000.0,
) -> dict[str, list[Point]]:
    """Run the OMCT: one run per input and frequency; a cross-coupling test shares the run
    of the direct test with the same input."""
    out: dict[str, list[Point]] = {name: [] for name in tests}
    for w in frequencies:
        sims: dict[tuple[int, float], FloatArray] = {}
        for name in tests:
            test = TESTS[name]
            amp = amplitude(test, w, config)
            key = (test.input_col, amp)
            if key not in sims:
                sims[key] = run(sine_drive(test, w, amp, rate_hz))
            out[name].append(_fit_point(test, w, amp, sims[key], rate_hz))
    return out


def to_rows(result: dict[str, list[Point]]) -> list[dict[str, float | str]]:
    """Flat rows ``test, omega_rad_s, amplitude, gain, phase_deg, residual`` (for CSV/JSON)."""
    return [
        {
            "test": name,
            "omega_rad_s": p.omega_rad_s,
            "amplitude": p.amplitude,
            "gain": p.gain,
            "phase_deg": p.phase_deg,
            "residual": p.residual,
        }
        for name, points in result.items()
        for p in points
    ]
