"""The cueing lower bound (``mca_server.fidelity.bound``): analytic cases, and a real drive on
which both algorithms must stay at or above it."""

from __future__ import annotations

import math

import numpy as np

from mca_server import config
from mca_server.drives import scenarios
from mca_server.fidelity import bound as cue_bound
from mca_server.fidelity.evaluate import make_jobs, run_jobs

DT = 1e-3
NO_RAIL = dict(position_m=1e-9, velocity_m_s=1e-9, acceleration_m_s2=1e-6)


def test_a_sustained_force_beyond_the_tilt_leaves_the_difference() -> None:
    lim = cue_bound.AxisLimits(**NO_RAIL, tilt_force_m_s2=1.0, tilt_force_step_m_s2=10.0)
    assert math.isclose(cue_bound.axis_bound(np.full(2000, 5.0), DT, lim), 4.0, abs_tol=1e-4)


def test_the_tilt_rate_limit_gives_the_ramp_error() -> None:
    # s may grow by 1e-3 per tick from 0: it reaches f = 1 after 1000 ticks
    lim = cue_bound.AxisLimits(**NO_RAIL, tilt_force_m_s2=2.0, tilt_force_step_m_s2=1e-3)
    expected = math.sqrt(sum((1e-3 * j) ** 2 for j in range(1000)) / 2000)
    got = cue_bound.axis_bound(np.full(2000, 1.0), DT, lim)
    assert math.isclose(got, expected, rel_tol=1e-3), (got, expected)


def test_a_force_within_the_rail_is_tracked_exactly() -> None:
    t = np.arange(4000) * DT
    f = 0.5 * np.sin(2 * np.pi * 0.5 * t)
    lim = cue_bound.AxisLimits(10.0, 10.0, 5.0, tilt_force_m_s2=0.0, tilt_force_step_m_s2=0.0)
    assert cue_bound.axis_bound(f, DT, lim) < 1e-4


def test_the_at_rest_bound_cannot_prepare_before_the_onset() -> None:
    # a step to 1 at tick 1000, tilt only, 1e-3 per tick: the clairvoyant bound ramps from
    # 500 ticks before the step to 500 after it; held at rest until the step, it can only
    # start ramping then, and the error doubles
    lim = cue_bound.AxisLimits(**NO_RAIL, tilt_force_m_s2=2.0, tilt_force_step_m_s2=1e-3)
    f = np.concatenate([np.zeros(1000), np.ones(2000)])
    half = math.sqrt(2 * sum((1e-3 * j) ** 2 for j in range(500)) / 3000)
    assert math.isclose(cue_bound.axis_bound(f, DT, lim), half, rel_tol=5e-3)
    ramp = math.sqrt(sum((1.0 - 1e-3 * (j + 1)) ** 2 for j in range(1000)) / 3000)
    assert math.isclose(ramp, 2 * half, rel_tol=5e-3)
    got = cue_bound.at_rest_bound(f, DT, lim)
    assert math.isclose(got, ramp, rel_tol=2e-3), (got, ramp)
    # moving from the first tick: the same problem as the clairvoyant one
    g = np.ones(2000)
    assert math.isclose(cue_bound.at_rest_bound(g, DT, lim), cue_bound.axis_bound(g, DT, lim))
    assert cue_bound.at_rest_bound(np.zeros(10), DT, lim) == 0.0


def test_no_algorithm_beats_the_bound_on_a_braking_drive() -> None:
    cfg = config.default()
    drive = scenarios.drive("braking_step")
    bound = cue_bound.drive_bound(cfg, drive)
    rows = run_jobs(make_jobs([("default", cfg)], [("braking_step", drive)], ["mpc", "washout"]))
    for row in rows:
        assert float(str(row["surge.rmse"])) >= bound["surge"] - 1e-6, (row, bound)
        assert float(str(row["rmse_sf"])) >= bound["rmse_sf_bound"] - 1e-6, (row, bound)
    at_rest = cue_bound.drive_at_rest_bound(cfg, drive)
    for row in rows:  # both algorithms rest until the braking starts
        assert float(str(row["rmse_sf"])) >= at_rest["rmse_sf_bound"] - 1e-6, (row, at_rest)
    assert at_rest["surge"] > bound["surge"] + 0.1, (at_rest, bound)  # the preview's worth
    # the braking exceeds what tilt can hold: the bound is far from zero
    assert bound["surge"] > 1.0, bound
    assert bound["sway"] < 1e-3, bound  # nothing to cue laterally
