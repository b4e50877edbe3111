"""The swing floor (a linear programme, real Clarabel): zero where nothing forces a swing,
positive where a tilt must be cancelled, and never above the swing of the cue it judges."""

from __future__ import annotations

import numpy as np

from fidelity_helpers import fast_config
from mca_server import config
from mca_server.drives import scenarios
from mca_server.fidelity import bound, evaluate, swing_floor

DT_S = 1e-3


def _limits() -> bound.AxisLimits:
    return bound.axis_limits(config.default(), "surge", "pitch", DT_S)


def test_a_rail_at_rest_with_nothing_to_cue_need_not_swing() -> None:
    n = 3000
    z = swing_floor._least_swing(
        _limits(), (1.0, 0.0, 0.0), np.zeros(n), np.full(n, 0.15), 1.0, DT_S
    )
    assert z < 1e-6


def test_a_tilt_to_cancel_drives_the_rail_past_neutral() -> None:
    # At +0.3 m, at rest, with the tilt holding 1.5 m/s² the vehicle no longer asks for: to
    # keep the felt force within 0.15 m/s² while the tilt unwinds at its rate limit, the rail
    # accelerates towards −x and cannot stop before neutral.
    n = 4000
    z = swing_floor._least_swing(
        _limits(), (0.3, 0.0, 1.5), np.zeros(n), np.full(n, 0.15), 1.0, DT_S
    )
    assert z > 0.05, z


def test_the_floor_is_below_the_swing_of_the_core_cue() -> None:
    cfg = fast_config()
    d = scenarios.drive("braking_step", rate_hz=200.0)
    sim, _ = evaluate.core_run(cfg, d, "mpc")
    floors = swing_floor.swing_floors(cfg, d, sim)
    assert floors, "braking_step swings on surge"
    for r in floors:
        assert 0.0 <= r.floor <= r.share + 1e-6, r
        assert r.error_m_s2 >= 0.15 and r.window_s > 0.0
