"""The causal bound over a family of drives (``mca_server.fidelity.causal_bound``): a family
of one is the at-rest bound, a family that splits costs a causal algorithm, the guard only
raises it, and real algorithms on a stretched drive stay at or above it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mca_server import config
from mca_server.drives import scenarios
from mca_server.fidelity import bound, causal_bound, evaluate, metrics

DT = 1e-3


def _drive(ax: np.ndarray) -> np.ndarray:
    """A 1 kHz input with ``ax`` on surge, at rest otherwise (az = g)."""
    n = len(ax)
    out = np.zeros((n, 7))
    out[:, 0] = DT * np.arange(n)
    out[:, 1] = ax
    out[:, 3] = 9.80665
    return out


def test_stretched_members_share_the_drive_up_to_the_split() -> None:
    base = _drive(np.concatenate([np.zeros(500), np.full(1000, 2.0), np.zeros(500)]))
    longer = causal_bound.stretched(base, 1.2, 0.3)
    shorter = causal_bound.stretched(base, 1.2, -0.4)
    assert len(longer) == 2300 and len(shorter) == 1600
    assert causal_bound.divergence(base[:, 1:], longer[:, 1:]) == 1500  # the held row
    assert causal_bound.divergence(base[:, 1:], shorter[:, 1:]) == 1100  # the phase ends early
    assert np.array_equal(longer[1200:1500, 1:], np.repeat(base[1200:1201, 1:], 300, axis=0))
    assert np.array_equal(shorter[800:, 1:], base[1200:, 1:])
    assert np.allclose(np.diff(shorter[:, 0]), DT)
    split_s, length_s = causal_bound.sustained_phase(base)
    assert math.isclose(split_s, 1.499) and math.isclose(length_s, 0.999)
    with pytest.raises(ValueError, match="outside the drive"):
        causal_bound.stretched(base, 0.1, -0.2)


def test_a_family_of_one_is_the_at_rest_bound() -> None:
    cfg = config.default()
    drive = _drive(np.concatenate([np.zeros(300), np.full(1500, -4.0), np.zeros(700)]))
    got = causal_bound.family_bound(cfg, [drive], [1.0], rounds=1)
    rest = bound.drive_at_rest_bound(cfg, drive)["rmse_sf_bound"]
    assert math.isclose(got.rmse[0], rest, rel_tol=1e-3), (got, rest)
    assert math.isclose(got.worst_ratio_floor, rest, rel_tol=1e-3)


def test_a_member_without_motion_on_an_axis_has_no_error_there() -> None:
    cfg = config.default()
    surge = np.concatenate([np.zeros(200), np.full(800, 1.0), np.zeros(500)])
    plain = _drive(surge)
    turning = _drive(surge)
    turning[1000:, 2] = 0.5  # the same surge, and a sway force after the surge phase
    got = causal_bound.family_bound(cfg, [plain, turning], [1.0, 1.0], rounds=1)
    rest = [bound.drive_at_rest_bound(cfg, d)["rmse_sf_bound"] for d in (plain, turning)]
    assert all(np.isfinite(got.rmse))
    assert all(c >= r * (1 - 1e-3) for c, r in zip(got.rmse, rest, strict=True))


def test_not_knowing_how_a_drive_goes_on_costs_and_the_guard_costs_more() -> None:
    cfg = config.default()
    # the same onset, then the force ends after 0.6 s, or it holds for 2 s
    short = _drive(np.concatenate([np.zeros(200), np.full(600, 3.0), np.zeros(2200)]))
    long = _drive(np.concatenate([np.zeros(200), np.full(2000, 3.0), np.zeros(800)]))
    rest = [bound.drive_at_rest_bound(cfg, d)["rmse_sf_bound"] for d in (short, long)]
    # each member's ratio is to its own at-rest bound (knowing its drive after the onset)
    free = causal_bound.family_bound(cfg, [short, long], rest, rounds=3)
    guard = causal_bound.family_bound(cfg, [short, long], rest, rounds=3, margin=0.15)
    assert all(c >= r * (1 - 1e-3) for c, r in zip(free.rmse, rest, strict=True))
    # no causal cue reaches both at-rest bounds: the short member's optimum spends the
    # rail's velocity at once, the long member's spreads it over 2 s
    assert free.worst_ratio_floor > 1.01, (free, rest)
    assert guard.worst_ratio_floor >= free.worst_ratio_floor * (1 - 1e-3)
    assert math.isclose(sum(free.weights), 1.0) and min(free.weights) >= 0.0


def test_no_algorithm_beats_the_causal_bound_on_a_stretched_braking() -> None:
    cfg = config.default()
    drive = scenarios.drive("braking_step")
    split_s, length_s = causal_bound.sustained_phase(drive)
    base = drive[: round((split_s + 2.0) / DT)]  # up to 2 s after the stop (CI time)
    members = [causal_bound.stretched(base, split_s, x * length_s) for x in (-0.3, 0.3)]
    scale = [1.0, 1.0]
    floor = causal_bound.family_bound(cfg, members, scale, rounds=1)
    for algorithm in ("mpc", "washout_tuned", "washout"):
        rmse = [metrics.summary(m, evaluate.simulate(cfg, m, algorithm), cfg)["rmse_sf"]
                for m in members]  # fmt: skip
        # every causal algorithm keeping the limits: its worst member is at or above the floor
        assert max(rmse) >= floor.worst_ratio_floor * (1 - 1e-3), (algorithm, rmse, floor)
        mean_sq = float(np.mean(np.square(rmse)))
        assert mean_sq >= floor.worst_ratio_floor**2 * (1 - 2e-3)  # the round's own objective


def _lane_changes() -> np.ndarray:
    """A sway double lane change: +, − (one lane change), 1 s straight, −, + (the way back)."""

    def lobe(sign: float) -> np.ndarray:
        return sign * 6.0 * np.sin(np.linspace(0.0, np.pi, 1200))

    ay = np.concatenate(
        [np.zeros(500), lobe(1), lobe(-1), np.zeros(1000), lobe(-1), lobe(1), np.zeros(1500)]
    )
    out = _drive(np.zeros(len(ay)))
    out[:, 2] = ay
    return out


def test_lobe_ends_end_a_double_lane_change_before_each_later_lobe() -> None:
    drive = _lane_changes()
    ends = causal_bound.lobe_ends(drive)
    # between the first two lobes at the zero crossing (1.7 s), after the straight at the
    # last quiet tick before the way back (3.9 s), then at the crossing of the way back
    assert len(ends) == 3, ends
    assert abs(ends[0] - 1.7) < 0.01 and abs(ends[2] - 5.1) < 0.01, ends
    assert 3.9 <= ends[1] < 3.91, ends
    single = causal_bound.ended(drive, ends[1])
    assert len(single) == len(drive)
    assert causal_bound.divergence(drive[:, 1:], single[:, 1:]) >= 3901  # shares the straight
    assert np.all(np.abs(single[3901:, 2]) < 0.02 * 6.0)  # ... and stays straight after it
    with pytest.raises(ValueError, match="outside the drive"):
        causal_bound.ended(drive, 99.0)
    assert causal_bound.lobe_ends(_drive(np.concatenate([np.zeros(100), np.ones(500)]))) == []


def test_a_single_lane_change_that_might_go_on_costs_a_causal_algorithm() -> None:
    cfg = config.default()
    drive = _lane_changes()
    single = causal_bound.ended(drive, causal_bound.lobe_ends(drive)[1])
    rest = [bound.drive_at_rest_bound(cfg, d)["rmse_sf_bound"] for d in (drive, single)]
    got = causal_bound.family_bound(cfg, [drive, single], rest, rounds=3)
    assert all(c >= r * (1 - 1e-3) for c, r in zip(got.rmse, rest, strict=True))
    assert got.worst_ratio_floor > 1.01, (got, rest)
