"""Property tests (hypothesis) of the whole online cueing through the Python bindings.

For arbitrary vehicle input sequences — bounded, huge, steps, noise, NaN/inf — every command
at every 1 ms tick is finite and inside every configured limit (position, velocity,
acceleration; tilt/yaw angle, rate and angular acceleration), for the explicit MPC and the
classical washout; non-finite samples are rejected and counted, the previous reference held.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mca_server import _core, config
from mca_server.offline.table_builder import cached_table_path

GOLDEN = Path(__file__).parent / "golden" / "heave_small.mcat"
COL = {name: i for i, name in enumerate(_core.COMMAND_COLUMNS)}
EXAMPLES = int(os.environ.get("MCA_HYPOTHESIS_EXAMPLES", "25"))
DT_S = 1e-3
REL = 1e-9  # rounding room on each limit


@pytest.fixture(scope="module")
def default_table() -> Path:
    return cached_table_path(config.default())


bounded = st.lists(st.floats(-8.0, 8.0), min_size=6, max_size=6)
wild_value = st.one_of(
    st.floats(-1e6, 1e6),
    st.sampled_from([float("nan"), float("inf"), -float("inf"), 50.0, -50.0]),
)
# A wild segment: a bounded one with one channel replaced (huge, out of range or non-finite).
wild = st.tuples(bounded, st.integers(0, 5), wild_value).map(
    lambda b: [b[2] if i == b[1] else v for i, v in enumerate(b[0])]
)
segments = st.lists(  # piecewise-constant drives: (duration_s, six channels), mostly bounded
    st.tuples(st.floats(0.005, 0.6), st.one_of(bounded, bounded, bounded, wild)),
    min_size=1,
    max_size=8,
)


def _drive(segs: list[tuple[float, list[float]]], noise_seed: int) -> np.ndarray:
    rows = []
    t = 0.0
    rng = np.random.default_rng(noise_seed)
    for duration_s, ch in segs:
        n = max(1, int(duration_s / 0.01))
        block = np.tile(np.asarray(ch, dtype=np.float64), (n, 1))
        block[:, 2] += 9.80665  # az at rest
        finite = np.isfinite(block)
        block[finite] += rng.normal(0.0, 0.05, size=int(finite.sum()))
        for r in block:
            rows.append([t, *r])
            t += 0.01
    return np.asarray(rows, dtype=np.float64)


def _check_limits(out: np.ndarray, limits: dict[str, dict[str, float]]) -> None:
    assert np.all(np.isfinite(out)), "non-finite command"
    for axis, pos, vel, acc in (("surge", "x", "vx", "ax"), ("sway", "y", "vy", "ay"),
                                ("heave", "z", "vz", "az")):  # fmt: skip
        lim = limits[axis]
        assert np.max(np.abs(out[:, COL[pos]])) <= lim["position_m"] * (1 + REL), axis
        assert np.max(np.abs(out[:, COL[vel]])) <= lim["velocity_m_s"] * (1 + REL), axis
        assert np.max(np.abs(out[:, COL[acc]])) <= lim["acceleration_m_s2"] * (1 + REL), axis
    for axis in ("roll", "pitch", "yaw"):
        lim = limits[axis]
        angle, rate = out[:, COL[axis]], out[:, COL[f"{axis}_rate"]]
        assert np.max(np.abs(angle)) <= lim["angle_rad"] * (1 + REL), axis
        assert np.max(np.abs(rate)) <= lim["rate_rad_s"] * (1 + REL), axis
        ang_acc = np.abs(np.diff(rate)) / DT_S
        assert np.max(ang_acc, initial=0.0) <= lim["acceleration_rad_s2"] * (1 + 1e-6), axis


@pytest.mark.parametrize("algorithm", ["mpc", "washout"])
@settings(max_examples=EXAMPLES, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])  # fmt: skip
@given(segs=segments, noise_seed=st.integers(0, 2**32 - 1))
def test_every_tick_is_finite_and_inside_every_limit(
    default_table: Path, algorithm: str, segs: list[tuple[float, list[float]]], noise_seed: int
) -> None:
    vehicle = _drive(segs, noise_seed)
    for table in (GOLDEN, default_table):
        cueing = _core.Cueing(str(table), algorithm=algorithm)
        out = cueing.run(vehicle)
        assert out.shape == (round(vehicle[-1, 0] / DT_S) + 1, 19)
        _check_limits(out, cueing.limits)


@settings(max_examples=EXAMPLES, deadline=None)
@given(bad=st.sampled_from([float("nan"), float("inf"), -float("inf")]),
       channel=st.integers(0, 5))  # fmt: skip
def test_non_finite_samples_are_rejected_counted_and_the_reference_held(
    bad: float, channel: int
) -> None:
    good = [1.0, -0.5, 9.80665, 0.0, 0.0, 0.05]
    held = _core.Cueing(str(GOLDEN))
    clean = _core.Cueing(str(GOLDEN))
    held.step([1, 0.0, *good])
    clean.step([1, 0.0, *good])
    sample = list(good)
    sample[channel] = bad
    for k in range(2, 200):
        a = held.step([k, k * DT_S, *sample] if k == 2 else None)
        b = clean.step(None)
        np.testing.assert_array_equal(a, b)  # the previous reference is held, bit for bit
    assert held.counters["rejected_nonfinite"] == 1
    assert held.counters["accepted"] == 1
