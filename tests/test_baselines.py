"""Baselines: the explicit law equals the implicit MPC (Clarabel online) on the same mp-QP;
the core reproduces the independent Python oracle of its loop (``online_ref``), with its own
law and with a law handed in from Python; the core's bounds saturate as the oracle's; the
adaptive washout stays inside limits."""

from __future__ import annotations

import json

import numpy as np
import pytest

import online_ref
from fidelity_helpers import fast_config
from mca_server import _core, config
from mca_server.drives import scenarios
from mca_server.fidelity import adaptive, baselines, metrics, optimal
from mca_server.offline.table_builder import cached_table_path
from mca_server.online.cue import cue
from mca_server.table import Table
from mca_server.table.axis import AxisTable


@pytest.fixture(scope="module")
def cfg() -> config.Config:
    return fast_config()


def _window(name: str, t0: float, t1: float) -> np.ndarray:
    d = scenarios.drive(name)
    d = d[(d[:, 0] >= t0) & (d[:, 0] <= t1)].copy()
    d[:, 0] -= d[0, 0]
    return d


def test_explicit_law_equals_implicit_at_the_thetas_of_an_explicit_run(cfg: config.Config) -> None:
    veh = _window("double_lane_change", 2.0, 6.0)
    sim = cue(cfg, veh, algorithm="mpc")
    agr = baselines.law_agreement(cfg, veh, sim, cached_table_path(cfg), stride=10)
    # The closed loop may graze the edge of the mp-QP's feasible set (the online saturation
    # keeps it inside the limits, the table's fallback answers there): rare, never the rule.
    assert agr.points > 1000 and agr.infeasible <= agr.points // 100, agr
    assert agr.max_abs_diff <= 1e-9, agr  # Clarabel + active-set polishing
    assert agr.max_abs_diff_raw <= 1e-6, agr  # Clarabel's interior-point solution as is


class ExplicitLaw:
    """The table's explicit law evaluated in Python (``AxisTable.locate`` / ``law_at``)."""

    def __init__(self, tables: dict[str, AxisTable]) -> None:
        self.tables = tables
        self.calls = 0

    def __call__(self, axis: str, theta: np.ndarray) -> tuple[np.ndarray, bool]:
        self.calls += 1
        t = self.tables[axis]
        region, inside = t.locate(theta)
        return t.law_at(region, theta), inside


def _tables(cfg: config.Config) -> dict[str, AxisTable]:
    table = Table.load(cached_table_path(cfg))
    return {a: table.axis(a) for a in table.axes}


def test_the_core_reproduces_the_python_oracle(cfg: config.Config) -> None:
    veh = _window("slalom", 3.0, 6.0)
    core = cue(cfg, veh, algorithm="mpc")
    tables = _tables(cfg)
    boxes = {a: (t.theta_min, t.theta_max) for a, t in tables.items()}
    ref = online_ref.run(cfg, veh, ExplicitLaw(tables), boxes)
    assert ref.shape == core.shape
    assert np.max(np.abs(ref - core)) <= 1e-9


def test_a_law_handed_in_from_python_runs_in_the_core_tick(cfg: config.Config) -> None:
    veh = _window("double_lane_change", 2.0, 4.0)
    core = cue(cfg, veh, algorithm="mpc")
    law = ExplicitLaw(_tables(cfg))
    rows, infeasible = _core.Cueing(str(cached_table_path(cfg))).run_with_law(veh, law)
    assert rows.shape == core.shape and infeasible == 0
    assert law.calls == rows.shape[0] * len(law.tables)
    assert np.max(np.abs(rows - core)) <= 1e-12
    bad = _core.Cueing(str(cached_table_path(cfg)))
    with pytest.raises(ZeroDivisionError):
        bad.run_with_law(veh, lambda axis, theta: (np.zeros(1), 1 / 0))


def test_the_core_bounds_saturate_as_the_oracle(cfg: config.Config) -> None:
    core = _core.axis_bounds(json.dumps(cfg.to_dict()))
    oracle = online_ref.dofs(cfg)
    rng = np.random.default_rng(7)
    checked = 0
    for axis, (lin, tilt) in oracle.items():
        for mine, theirs in ((core[axis][0], lin), (core[axis][1], tilt)):
            if theirs is None:
                assert mine is None
                continue
            assert mine is not None and mine.vel_max == theirs.vel_max
            for _ in range(2000):
                x = rng.uniform(-1.1, 1.1) * theirs.pos_max
                v = rng.uniform(-1.1, 1.1) * theirs.vel_max
                u = rng.uniform(-2.0, 2.0) * theirs.acc_max
                acc, bound = mine.saturate(x, v, u, 1e-3)
                ref_acc, ref_bound = theirs.saturate(x, v, u, 1e-3)
                assert acc == pytest.approx(ref_acc, rel=1e-12, abs=1e-12), (axis, x, v, u)
                assert bound == ref_bound, (axis, x, v, u)
                checked += 1
    assert checked == 2000 * 6


def test_closed_loop_implicit_mpc_matches_the_explicit_core(cfg: config.Config) -> None:
    veh = _window("double_lane_change", 3.0, 4.5)
    core = cue(cfg, veh, algorithm="mpc")
    imp = baselines.implicit(cfg, veh, cached_table_path(cfg))
    assert np.max(np.abs(imp - core)) <= 1e-9


@pytest.mark.parametrize("algorithm", ["adaptive", "optimal"])
def test_filter_baselines_are_inside_limits_and_better_than_no_motion(
    cfg: config.Config, algorithm: str
) -> None:
    veh = _window("slalom", 0.0, 8.0)
    sim = (adaptive.run if algorithm == "adaptive" else optimal.run)(cfg, veh)
    m = metrics.evaluate(veh, sim, cfg)
    assert m["summary"]["violations"] == 0.0  # type: ignore[index]
    still = np.zeros_like(sim)
    still[:, 0] = sim[:, 0]
    still[:, 18] = metrics.G_M_S2
    assert m["summary"]["rmse_sf"] < 0.95 * metrics.summary(veh, still, cfg)["rmse_sf"]  # type: ignore[index]


def test_the_implicit_law_is_the_certified_optimum_where_clarabel_stops_short() -> None:
    """The sway rail at rest at its limit, tilted: a degenerate corner (found by the report's
    explicit/implicit agreement on the city drive) where Clarabel's tight interior point
    stopped 5e-3 rad/s² off the optimum. The implicit law returns the optimum certified by
    its KKT system (verify.py's polish), the one the explicit table stores."""
    from mca_server.offline.problem import build_problem
    from mca_server.offline.qp import QpSolver, kkt_certify

    p = build_problem(config.default(), "sway")
    theta = np.array([2.6, 0.0, 0.0344, -0.0198, 0.459, -0.3407])
    q, b = p.F @ theta + p.f, p.b + p.S @ theta
    raw = QpSolver(p.H, p.A, tight=True).solve(q, b)
    assert raw.optimal
    law = baselines.ImplicitLaw({"sway": p})  # type: ignore[dict-item]  # the same arrays
    u = law.solve("sway", theta)
    assert u is not None
    # certified independently of the polish: the KKT system of the rail held at its limit
    # (the position rows of both move blocks active; 20 rows are active there, LICQ fails)
    act = np.array([p.constraint_labels.index(f"pos[k={k}]<=") for k in (1, 2)])
    cert = kkt_certify(p.H, q, p.A, b, act)
    assert cert is not None
    z, z_raw = np.asarray(cert.x), np.asarray(raw.x)
    np.testing.assert_allclose(u, z[: p.n_u], atol=1e-12)
    # the optimum costs less than the interior point Clarabel stopped at
    assert 0.5 * z @ p.H @ z + q @ z <= 0.5 * z_raw @ p.H @ z_raw + q @ z_raw
