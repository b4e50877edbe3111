"""The reference predictor's trend (``cueing.<axis>.reference_trend_s``): one more table
parameter, the reference's rate r'_0, predicted as r_k = d^k r_0 + τ (1 − e^(−k·dt/τ)) r'_0;
the core estimates r'_0 from the reference it tracks and locates the 6-D (4-D) θ."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fidelity_helpers import fast_config, fast_trend_config
from mca_server import config
from mca_server.drives import scenarios
from mca_server.fidelity import baselines, metrics
from mca_server.offline.problem import build_problem
from mca_server.offline.table_builder import cached_table_path
from mca_server.online.cue import cue
from mca_server.table import Table

TREND = "\n[cueing.{axis}]\nreference_trend_s = {tau}\n"


def _with_trend(tau: float, axis: str = "heave", base: str | None = None) -> config.Config:
    text = (base if base is not None else config.default_text()) + TREND.format(axis=axis, tau=tau)
    return config.loads(text, source="<trend test config>")


def _trend(k: int, dt_s: float, tau_s: float) -> float:
    return tau_s * (1.0 - math.exp(-k * dt_s / tau_s))


def test_without_a_trend_the_config_and_the_problem_are_as_before() -> None:
    off = _with_trend(0.0)
    assert off.hash == config.default().hash
    assert "reference_trend_s" not in off.to_dict()["cueing"]["heave"]
    p = build_problem(off, "heave")
    assert p.parameter_names == ["pos_m", "vel_m_s", "ref_m_s2"]


@pytest.mark.parametrize("axis", ["heave", "sway"])
def test_the_trend_adds_the_reference_rate_and_changes_only_its_coupling(axis: str) -> None:
    # sway's default has a trend (0.2 s): its base is written without one
    base, trend = (
        build_problem(_with_trend(0.0, axis), axis),
        build_problem(_with_trend(0.3, axis), axis),
    )
    assert trend.parameter_names == [*base.parameter_names, "ref_rate_m_s3"]
    assert trend.theta_max[-1] == 30.0 and trend.theta_min[-1] == -30.0
    for name in ("H", "A", "b", "f"):
        assert np.array_equal(getattr(base, name), getattr(trend, name)), name
    assert np.array_equal(trend.F[:, :-1], base.F)
    assert np.array_equal(trend.S[:, :-1], base.S) and not trend.S[:, -1].any()
    assert np.abs(trend.F[:, -1]).max() > 0.0


def test_the_heave_cost_tracks_the_predicted_trend() -> None:
    cfg = _with_trend(0.3)
    p = build_problem(cfg, "heave")
    w = cfg.cueing["heave"].weights.specific_force
    n, dt_s = cfg.mpc.horizon, cfg.mpc.sample_time_s
    # heave tracks its move: ∂q/∂r' = -2 w Σ_k s_k ∂u_k/∂z; move 0 is step 0 (s_0 = 0), the
    # blocked move the steps after it
    later = sum(_trend(k, dt_s, 0.3) for k in range(1, n))
    assert p.F[:, -1] == pytest.approx([0.0, -2 * w * later], abs=1e-12)


def test_the_sway_cost_is_the_tracking_error_against_the_predicted_trend() -> None:
    cfg = _with_trend(0.25, "sway")
    p = build_problem(cfg, "sway")
    cue_cfg, g = cfg.cueing["sway"], cfg.mpc.gravity_m_s2
    w, d, dt_s = cue_cfg.weights, cue_cfg.reference_decay, p.sample_time_s

    def direct(theta: np.ndarray, z: np.ndarray) -> float:
        x = theta[:4].copy()
        j = 0.0
        for k in range(p.horizon):
            blk = min(k, p.control_horizon - 1)
            u = z[2 * blk : 2 * blk + 2]
            ref = theta[4] * d**k + _trend(k, dt_s, 0.25) * theta[5]
            j += w.specific_force * (u[0] + g * x[2] - ref) ** 2
            j += w.lin_acc * u[0] ** 2 + w.tilt_acc * u[1] ** 2
            for i in (0, 1):
                x[2 * i] += dt_s * x[2 * i + 1] + 0.5 * dt_s * dt_s * u[i]
                x[2 * i + 1] += dt_s * u[i]
            j += w.position * x[0] ** 2 + w.velocity * x[1] ** 2
            j += w.tilt * x[2] ** 2 + w.tilt_rate * x[3] ** 2
        return j

    rng = np.random.default_rng(11)
    for _ in range(10):
        theta = rng.uniform(p.theta_min, p.theta_max)
        z1, z2 = rng.normal(size=p.n_z), rng.normal(size=p.n_z)
        q = p.F @ theta + p.f
        cond = 0.5 * z1 @ p.H @ z1 + q @ z1 - (0.5 * z2 @ p.H @ z2 + q @ z2)
        assert cond == pytest.approx(direct(theta, z1) - direct(theta, z2), rel=1e-9)


def test_the_rate_filter_is_a_first_order_lag_of_the_finite_difference() -> None:
    dt_s = 1e-3
    ramp = 3.0 * dt_s * np.arange(2000)
    rate = baselines.reference_rate(ramp, dt_s, 0.05)
    assert rate[0] == 0.0
    assert rate[50] == pytest.approx(3.0 * (1 - math.exp(-1.0)), rel=1e-9)
    assert rate[-1] == pytest.approx(3.0, rel=1e-9)


class RecordingLaw:
    """The table's explicit law evaluated in Python; records every θ the core hands it."""

    def __init__(self, table: Table) -> None:
        self.tables = {a: table.axis(a) for a in table.axes}
        self.thetas: dict[str, list[np.ndarray]] = {a: [] for a in table.axes}

    def __call__(self, axis: str, theta: np.ndarray) -> tuple[np.ndarray, bool]:
        self.thetas[axis].append(theta.copy())
        t = self.tables[axis]
        region, inside = t.locate(theta)
        return t.law_at(region, theta), inside


@pytest.fixture(scope="module")
def trend_cfg() -> config.Config:
    return fast_trend_config()


def _lane_change() -> np.ndarray:
    d = scenarios.drive("double_lane_change")
    d = d[(d[:, 0] >= 2.0) & (d[:, 0] <= 6.0)].copy()
    d[:, 0] -= d[0, 0]
    return d


def test_the_core_hands_the_table_the_filtered_rate_of_its_reference(trend_cfg) -> None:
    from mca_server import _core

    path = cached_table_path(trend_cfg)
    table = Table.load(path)
    assert table.axis("sway").parameter_names[-1] == "ref_rate_m_s3"
    assert table.axis("heave").n_theta == 3  # no trend there
    veh = _lane_change()
    cueing = _core.Cueing(str(path), "mpc", tick_rate_hz=trend_cfg.engine.tick_rate_hz)
    law = RecordingLaw(table)
    rows, _ = cueing.run_with_law(np.ascontiguousarray(veh), law)
    # the core's own explicit law gives the same rows as its θ handed to the Python law
    assert np.array_equal(rows, cue(trend_cfg, veh, algorithm="mpc"))
    dt_s = 1.0 / trend_cfg.engine.tick_rate_hz
    for axis in ("surge", "sway"):
        thetas = np.array(law.thetas[axis])
        box = table.axis(axis)
        ref = thetas[:, 4]
        c = trend_cfg.cueing[axis]
        rate = baselines.reference_rate(ref, dt_s, c.reference_rate_filter_s)
        # cut so that the level the trend predicts, r + τ·r', stays in the reference box
        tau, lim = c.reference_trend_s, c.reference_limit
        rate = np.minimum(np.maximum(rate, (-lim - ref) / tau), (lim - ref) / tau)
        want = np.clip(rate, box.theta_min[5], box.theta_max[5])
        assert np.abs(thetas[:, 5] - want).max() <= 1e-9 * (1.0 + np.abs(want).max()), axis
    assert np.abs(np.array(law.thetas["sway"])[:, 5]).max() > 1.0  # a lane change has a trend


def test_a_trend_table_agrees_with_the_implicit_mpc_and_keeps_the_limits(trend_cfg) -> None:
    veh = _lane_change()
    sim = cue(trend_cfg, veh, algorithm="mpc")
    assert metrics.evaluate(veh, sim, trend_cfg)["summary"]["violations"] == 0
    plain = fast_config()
    assert not np.array_equal(sim, cue(plain, veh, algorithm="mpc"))
    agr = baselines.law_agreement(trend_cfg, veh, sim, cached_table_path(trend_cfg), stride=10)
    assert agr.points > 1000 and agr.infeasible <= agr.points // 100, agr
    assert agr.max_abs_diff <= 1e-9, agr
