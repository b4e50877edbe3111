"""Baselines: the explicit law equals the implicit MPC (Clarabel online) on the same mp-QP;
the Python reference loop reproduces the core; the adaptive washout stays inside limits."""

from __future__ import annotations

import numpy as np
import pytest

from fidelity_helpers import fast_config
from mca_server import config
from mca_server.drives import scenarios
from mca_server.fidelity import adaptive, baselines, metrics, optimal
from mca_server.offline.table_builder import cached_table_path
from mca_server.online.cue import cue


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


def test_python_reference_loop_reproduces_the_core(cfg: config.Config) -> None:
    veh = _window("slalom", 3.0, 6.0)
    core = cue(cfg, veh, algorithm="mpc")
    ref = baselines.explicit_reference(cfg, veh, cached_table_path(cfg))
    assert ref.shape == core.shape
    assert np.max(np.abs(ref - core)) <= 1e-9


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
