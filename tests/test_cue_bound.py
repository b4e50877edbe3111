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


def test_no_algorithm_beats_the_bound_on_a_braking_drive() -> None:
    cfg = config.default()
    drive = scenarios.drive("braking_step")
    bound = cue_bound.drive_bound(cfg, drive)
    rows = run_jobs(make_jobs([("default", cfg)], [("braking_step", drive)], ["mpc", "washout"]))
    for row in rows:
        assert float(str(row["surge.rmse"])) >= bound["surge"] - 1e-6, (row, bound)
        assert float(str(row["rmse_sf"])) >= bound["rmse_sf_bound"] - 1e-6, (row, bound)
    # the braking exceeds what tilt can hold: the bound is far from zero
    assert bound["surge"] > 1.0, bound
    assert bound["sway"] < 1e-3, bound  # nothing to cue laterally
