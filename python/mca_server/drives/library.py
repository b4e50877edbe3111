"""The drive library: seeded drives of every kind, split into a tuning set and a test set.

``library(seed)`` returns ``{label: builder}`` for ``tune:<kind>`` and ``test:<kind>``: the
same kinds in both sets, each drive with its own parameters drawn from
``numpy.random.default_rng([seed, kind, set])`` (the same drives on every machine for a
seed). Every drive is made with the vehicle model (``drives.vehicle_model``): the model
driver follows a path, the longitudinal demand is an acceleration or a target speed.

==============  ===========================================================================
kind            drive (ranges of the drawn parameters)
==============  ===========================================================================
urban           90-150 s of free driving at 30-50 km/h: straights of 30-150 m and sustained
                curves (40-120 deg, radius from v^2/2.5 m/s^2 up to 150 m, clothoid entries),
                speed changes every 4-12 s at 0.4-1.5 m/s^2, one stop of 3 s
highway_lc      a lane change of 3.5-3.75 m over 60-110 m at 100-130 km/h and back
roundabout      50 km/h, brake at 1.5-2.5 m/s^2 to 25-30 km/h, entry curve, circle of
                radius 15-25 m for 90-270 deg, exit curve, accelerate at 1-2 m/s^2
braking_stop    constant 2-7 m/s^2 from 40-100 km/h to standstill, 3 s at rest
launch          from rest, 1.5-4 m/s^2 to 40-80 km/h, then speed held
iso3888_1       ISO 3888-1 double lane change at 60-85 km/h
iso3888_2       ISO 3888-2 obstacle avoidance at 40-55 km/h
slalom          7-9 cones, 18-30 m spacing, 0.5-1.0 m weave, 40-70 km/h
sine_sweep      steering chirp 0.1 -> 1.5-2 Hz over 25-40 s, 1-2.5 m/s^2, 60-100 km/h
==============  ===========================================================================

Sets are named ``@tune`` and ``@test`` on the command line (``expand``).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence

import numpy as np

from mca_server.drives import scenarios
from mca_server.drives.vehicle_model import FloatArray, LongDemand, Path, VehicleParams, simulate
from mca_server.errors import McaError

KMH = scenarios.KMH
SETS = ("tune", "test")
KINDS = (
    "urban", "highway_lc", "roundabout", "braking_stop", "launch", "iso3888_1", "iso3888_2",
    "slalom", "sine_sweep",
)  # fmt: skip
DEFAULT_SEED = 0

Rng = np.random.Generator


def _to_speed(targets: Sequence[tuple[float, float, float]]) -> LongDemand:
    """Demand from ``(t_start, target_m_s, acc_m_s2)`` steps: accelerate at ``acc`` towards
    the latest target, then hold it with the speed controller."""

    def demand(t: float, vx: float) -> tuple[str, float]:
        target, acc = targets[0][1], targets[0][2]
        for t0, v, a in targets:
            if t >= t0:
                target, acc = v, a
        if abs(vx - target) > 0.3:
            return ("acc", math.copysign(acc, target - vx))
        return ("speed", target)

    return demand


def _curves(rng: Rng, v_max: float, length_m: float) -> Callable[[float], float]:
    """Curvature of straights and sustained curves with clothoid entries, up to ``length_m``."""
    knots: list[tuple[float, float]] = [(0.0, 0.0)]  # (s, curvature) piecewise linear
    s = 40.0
    knots.append((s, 0.0))
    r_min = max(v_max * v_max / 2.5, 20.0)
    while s < length_m:
        s += rng.uniform(30.0, 150.0)  # straight
        knots.append((s, 0.0))
        radius = rng.uniform(r_min, max(150.0, r_min * 1.2))
        k = rng.choice([-1.0, 1.0]) / radius
        arc = math.radians(rng.uniform(40.0, 120.0)) * radius
        clo = min(30.0, 0.3 * arc)
        knots += [(s + clo, k), (s + arc - clo, k), (s + arc, 0.0)]
        s += arc
    ks, kv = np.array([p[0] for p in knots]), np.array([p[1] for p in knots])
    return lambda si: float(np.interp(si, ks, kv))


def _urban(rng: Rng) -> FloatArray:
    duration = rng.uniform(90.0, 150.0)
    v0 = rng.uniform(30.0, 50.0) * KMH
    steps, t = [(0.0, v0, 1.0)], rng.uniform(4.0, 12.0)
    stop_at = rng.uniform(0.3, 0.7) * duration
    while t < duration - 5.0:
        if stop_at <= t:
            steps += [(t, 0.0, rng.uniform(1.0, 2.0)), (t + 14.0, v0, 1.2)]
            t, stop_at = t + 20.0, math.inf
            continue
        steps.append((t, rng.uniform(30.0, 50.0) * KMH, rng.uniform(0.4, 1.5)))
        t += rng.uniform(4.0, 12.0)
    path = Path.from_curvature(_curves(rng, 50.0 * KMH, duration * 50.0 * KMH), duration * 15.0)
    return simulate(duration, v0, _to_speed(steps), path=path)


def _highway_lc(rng: Rng) -> FloatArray:
    v = rng.uniform(100.0, 130.0) * KMH
    trans = rng.uniform(60.0, 110.0)
    side = rng.uniform(5.0, 10.0) * v
    offset = rng.uniform(3.5, 3.75)
    path = scenarios.lane_path((60.0, trans, side, trans, 60.0), offset, 0.0, 300.0)
    duration = (120.0 + 2 * trans + side + 150.0) / v
    return simulate(duration, v, _to_speed([(0.0, v, 1.0)]), path=path)


def _roundabout(rng: Rng) -> FloatArray:
    v0, vr = 50.0 * KMH, rng.uniform(25.0, 30.0) * KMH
    dec, acc = rng.uniform(1.5, 2.5), rng.uniform(1.0, 2.0)
    radius, turn = rng.uniform(15.0, 25.0), math.radians(rng.uniform(90.0, 270.0))
    approach, dev = 120.0, math.radians(30.0) * 20.0
    ring = turn * radius
    marks = np.cumsum([approach, dev, 5.0, ring, 5.0, dev, 200.0])

    def kappa(s: float) -> float:
        if marks[0] <= s < marks[1] or marks[4] <= s < marks[5]:
            return -1.0 / 20.0  # entry and exit deflections (right)
        if marks[2] <= s < marks[3]:
            return 1.0 / radius  # anticlockwise ring (right-hand traffic)
        return 0.0

    t_brake = (approach - (v0 * v0 - vr * vr) / (2.0 * dec) - 15.0) / v0
    t_exit = t_brake + (v0 - vr) / dec + (15.0 + 2 * dev + 10.0 + ring) / vr
    steps = [(0.0, v0, 1.0), (t_brake, vr, dec), (t_exit, v0, acc)]
    path = Path.from_curvature(kappa, float(marks[-1]))
    return simulate(t_exit + (v0 - vr) / acc + 5.0, v0, _to_speed(steps), path=path)


def _braking_stop(rng: Rng) -> FloatArray:
    v0, dec = rng.uniform(40.0, 100.0) * KMH, rng.uniform(2.0, 7.0)
    return simulate(2.0 + v0 / dec + 3.5, v0, lambda t, vx: ("acc", -dec if t >= 2.0 else 0.0))


def _launch(rng: Rng) -> FloatArray:
    acc, v1 = rng.uniform(1.5, 4.0), rng.uniform(40.0, 80.0) * KMH
    return simulate(1.0 + v1 / acc + 5.0, 0.0, _to_speed([(0.0, 0.0, acc), (1.0, v1, acc)]))


def _iso3888_1(rng: Rng) -> FloatArray:
    v = rng.uniform(60.0, 85.0) * KMH
    path = scenarios.lane_path((15.0, 30.0, 25.0, 25.0, 15.0), 3.5, 50.0, 120.0)
    return simulate((50.0 + 110.0 + 80.0) / v, v, _to_speed([(0.0, v, 1.0)]), path=path)


def _iso3888_2(rng: Rng) -> FloatArray:
    v = rng.uniform(40.0, 55.0) * KMH
    w = scenarios.VEHICLE_WIDTH_M
    offset = (1.1 * w + 0.25) / 2 + 1.0 + (w + 1.0) / 2
    path = scenarios.lane_path((12.0, 13.5, 11.0, 12.5, 12.0), offset, 40.0, 100.0)
    params = VehicleParams(lookahead_s=0.3)  # the short sections need a tighter driver
    demand = _to_speed([(0.0, v, 1.0)])
    return simulate((40.0 + 61.0 + 60.0) / v, v, demand, path=path, params=params)


def _slalom(rng: Rng) -> FloatArray:
    v, spacing = rng.uniform(40.0, 70.0) * KMH, rng.uniform(18.0, 30.0)
    amp, cones, lead = rng.uniform(0.5, 1.0), int(rng.integers(7, 10)), 40.0
    x = np.arange(0.0, lead + spacing * (cones + 1) + 120.0, 0.05)
    u = (x - lead) / spacing
    env = np.clip(u, 0.0, 1.0) * np.clip(cones + 1 - u, 0.0, 1.0)
    path = Path.from_points(x, amp * env * np.sin(math.pi * u))
    duration = (lead + spacing * (cones + 1) + 60.0) / v
    return simulate(duration, v, _to_speed([(0.0, v, 1.0)]), path=path)


def _sine_sweep(rng: Rng) -> FloatArray:
    v, f1, sweep_s = rng.uniform(60.0, 100.0) * KMH, rng.uniform(1.5, 2.0), rng.uniform(25.0, 40.0)
    return scenarios.sine_sweep(v, f1, sweep_s, rng.uniform(1.0, 2.5))


_KIND: dict[str, Callable[[Rng], FloatArray]] = {
    "urban": _urban, "highway_lc": _highway_lc, "roundabout": _roundabout,
    "braking_stop": _braking_stop, "launch": _launch, "iso3888_1": _iso3888_1,
    "iso3888_2": _iso3888_2, "slalom": _slalom, "sine_sweep": _sine_sweep,
}  # fmt: skip


def names(which: str | None = None) -> list[str]:
    """Labels of the library drives (``which`` = ``tune``, ``test`` or None for both)."""
    sets = SETS if which is None else (which,)
    return [f"{s}:{k}" for s in sets for k in KINDS]


@functools.lru_cache(maxsize=2 * len(KINDS))
def _built(label: str, seed: int) -> FloatArray:
    which, _, kind = label.partition(":")
    rng = np.random.default_rng([seed, KINDS.index(kind), SETS.index(which)])
    out = np.ascontiguousarray(_KIND[kind](rng)[:, :7])
    out.setflags(write=False)
    return out


def drive(label: str, seed: int = DEFAULT_SEED) -> FloatArray:
    """A library drive ``set:kind`` as ``(n, 7)`` ``[t, ax, ay, az, p, q, r]`` at 1 kHz."""
    if label not in names():
        raise McaError(f"unknown library drive '{label}' (known: {', '.join(names())})")
    return _built(label, seed).copy()


def expand(sources: Sequence[str], seed: int = DEFAULT_SEED) -> list[tuple[str, FloatArray]]:
    """Drives from sources: ``@tune`` / ``@test`` (a whole set), ``@builtin`` (the built-in
    drives), a library label ``set:kind``, a built-in name or a ``.csv`` / ``.mcap`` file."""
    out: list[tuple[str, FloatArray]] = []
    for src in sources:
        if src in ("@tune", "@test"):
            out += [(n, drive(n, seed)) for n in names(src[1:])]
        elif src == "@builtin":
            out += [scenarios.load(n) for n in scenarios.NAMES]
        elif src in names():
            out.append((src, drive(src, seed)))
        else:
            out.append(scenarios.load(src))
    return out
