"""The park floor (a linear programme, real Clarabel): zero where nothing is felt, the tilt's
whole share where the rail cannot move against it, and never above what the core's park
keeps."""

from __future__ import annotations

import math

import pytest

from fidelity_helpers import fast_config
from mca_server import config
from mca_server.drives import scenarios
from mca_server.fidelity import park_floor, transitions

DT_S = 1e-3


def test_a_park_from_neutral_needs_no_felt_force() -> None:
    cfg = config.default()
    assert park_floor.axis_floor(cfg, "surge", "pitch", (0.0, 0.0, 0.0), DT_S) < 1e-6


def test_a_tilt_the_rail_can_absorb_is_cancelled_entirely() -> None:
    # 0.6 m/s² of tilt at rest, the rail at rest in the middle: the rail takes it all.
    cfg = config.default()
    assert park_floor.axis_floor(cfg, "sway", "roll", (0.0, 0.0, 0.6), DT_S) < 1e-3


@pytest.mark.parametrize("s_start", [-2.0, -1.0])
def test_a_tilt_pushing_the_rail_into_its_limit_is_felt_whole(s_start: float) -> None:
    # The rail at rest at +limit; cancelling the tilt's −|s| needs +|s| of acceleration, out
    # of the workspace. The first tick feels the tilt's whole share (less one tick's rate;
    # the position rows see the first accelerations only through dt²/2, so the solver's
    # feasibility tolerance leaves the floor up to ~0.01 m/s² low, still a floor).
    cfg = config.default()
    lim = cfg.translation["surge"].position_m
    got = park_floor.axis_floor(cfg, "surge", "pitch", (lim, 0.0, s_start), DT_S)
    step = cfg.mpc.gravity_m_s2 * park_floor.PARK_TILT_RATE_RAD_S * DT_S
    assert abs(s_start) - step - 0.01 <= got <= abs(s_start) + 1e-4


def test_the_floor_is_below_the_core_park_where_the_target_is_missed() -> None:
    # The sustained curve ends with the sway rail at its limit and a large roll: no park can
    # keep 0.3 m/s², and the metric says so with the floor beside what the park kept.
    cfg = fast_config()
    d = scenarios.drive("sustained_curve", rate_hz=200.0)
    m = transitions.transition_metrics(cfg, d, "washout")
    assert m["park.sf_max"] > transitions.PARK_SF_TARGET_M_S2, m
    floor = m["park.sf_floor"]
    assert transitions.PARK_SF_TARGET_M_S2 < floor <= m["park.sf_max"] + 1e-6, m
    assert math.isfinite(floor)
    lane = transitions.transition_metrics(cfg, scenarios.drive("double_lane_change", 200.0), "mpc")
    assert "park.sf_floor" not in lane, "only where the target is missed"
