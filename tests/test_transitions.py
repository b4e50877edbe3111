"""Transitions through the real core: the engage and the stale-input park at a drive's end
stay below perception when the park time allows it; the return-overshoot metric."""

from __future__ import annotations

import numpy as np

from fidelity_helpers import fast_config
from mca_server.drives import scenarios
from mca_server.fidelity import evaluate, transitions


def test_park_after_a_lane_change_is_below_perception_and_ends_at_neutral() -> None:
    cfg = fast_config()
    assert cfg.supervisor.park_time_s >= 12.0
    d = scenarios.drive("double_lane_change", rate_hz=200.0)
    for algorithm in ("mpc", "washout"):
        m = transitions.transition_metrics(cfg, d, algorithm)
        assert m["park.sf_max"] <= 0.3, (algorithm, m)
        assert m["park.tilt_rate_deg_s"] <= 3.0, (algorithm, m)
        assert m["park.neutral"] == 1.0, (algorithm, m)
        assert m["engage.tilt_rate_deg_s"] <= 3.0, (algorithm, m)
        assert m["engage.sf_dev"] <= 0.3, (algorithm, m)


def test_the_tuned_washouts_parks_are_masked_by_the_tilt_below_perception() -> None:
    # The tuned washout ends these drives with the rail far out and still moving outwards
    # (the launch: -1.18 m at -0.94 m/s; the braking: +1.64 m at +0.64 m/s). Stopping within
    # the room left takes more than the perception budget of the rail, and the cue's braking
    # law stepped in on top: 0.60 and 0.43 m/s² before the tilt masked the stop.
    cfg = evaluate.tuned(fast_config())
    for name in ("launch", "braking_step"):
        d = scenarios.drive(name, rate_hz=200.0)
        m = transitions.transition_metrics(cfg, d, "washout")
        assert m["park.sf_max"] <= 0.3, (name, m)
        assert m["park.tilt_rate_deg_s"] <= 3.0, (name, m)
        assert m["park.neutral"] == 1.0, (name, m)


def test_return_overshoot_counts_only_unasked_swings() -> None:
    t = np.linspace(0.0, 20.0, 2001)
    swing = np.where(t < 10.0, np.sin(np.pi * t / 10.0), -0.3 * np.sin(np.pi * (t - 10.0) / 10.0))
    quiet = np.zeros_like(t)
    assert abs(transitions.return_overshoot(swing, quiet, 2.6) - 0.3) < 1e-3
    asked = np.where(t >= 10.0, -1.0, 0.0)  # the drive pulls to the other side
    assert transitions.return_overshoot(swing, asked, 2.6) == 0.0
    assert transitions.return_overshoot(0.1 * swing, quiet, 2.6) == 0.0  # too small to judge
