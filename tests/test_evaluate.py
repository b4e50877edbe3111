"""evaluate: pure jobs on a process pool give the same rows as in-process; Pareto marking."""

from __future__ import annotations

import numpy as np
import pytest

from fidelity_helpers import fast_config
from mca_server.drives import scenarios
from mca_server.errors import ConfigError
from mca_server.fidelity import evaluate, metrics, tuning


def test_jobs_on_a_process_pool_equal_in_process_runs() -> None:
    cfg = fast_config()
    d = scenarios.drive("step_accel", rate_hz=100.0)[:400]
    jobs = evaluate.make_jobs([("default", cfg)], [("step", d)], ["mpc", "washout"])
    pooled = evaluate.run_jobs(jobs, workers=2)
    local = [evaluate.run_job(j) for j in jobs]
    for a, b in zip(pooled, local, strict=True):
        assert a["algorithm"] == b["algorithm"]
        assert np.isclose(evaluate.num(a, "rmse_sf"), evaluate.num(b, "rmse_sf"), rtol=0, atol=0)
    assert evaluate.num(pooled[0], "violations") == 0.0
    text = evaluate.format_table(pooled)
    assert "mpc" in text and "washout" in text


def test_pareto_front_and_grid_variants() -> None:
    pts = [
        tuning.Point("a", 0.5, 0.6, 0.9, 0),
        tuning.Point("b", 0.6, 0.7, 0.5, 0),
        tuning.Point("c", 0.7, 0.8, 0.95, 0),  # dominated by a and b
        tuning.Point("d", 0.1, 0.1, 0.1, 3),  # violates: never on the front
    ]
    tuning.mark_pareto(pts)
    assert [p.pareto for p in pts] == [True, True, False, False]
    v = tuning.variants(None, {"cueing.xy.braking_time_s": [1.0, 2.0]})
    assert [c.cueing["sway"].braking_time_s for _, c in v] == [1.0, 2.0]
    assert [c.cueing["surge"].braking_time_s for _, c in v] == [1.0, 2.0]
    # integer keys take integer literals; a float literal is refused by name
    grid = tuning.parse_grid(["mpc.horizon=10,15", "mpc.sample_time_s=0.2"])
    assert [c.mpc.horizon for _, c in tuning.variants(None, grid)] == [10, 15]
    with pytest.raises(ConfigError, match=r"mpc\.horizon"):
        tuning.variants(None, tuning.parse_grid(["mpc.horizon=10.0"]))


def test_core_run_ticks_like_cue_and_reports_the_bounds() -> None:
    from mca_server.online.cue import cue

    cfg = fast_config()
    d = scenarios.drive("braking_step", rate_hz=50.0)
    sim, ticks = evaluate.core_run(cfg, d, "mpc")
    assert np.array_equal(sim, cue(cfg, d, algorithm="mpc"))
    b = metrics.core_bounds(ticks)
    # Braking from 80 km/h: the surge DOF is clamped by some bound part of the time.
    assert 0.0 < sum(v for k, v in b.items() if k.startswith("surge.core_bound_")) < 1.0
    assert b["fallback_share"] == 0.0


def test_bounds_are_added_per_drive_and_no_algorithm_beats_them() -> None:
    cfg = fast_config()
    drives = [
        ("braking", scenarios.drive("braking_step", rate_hz=100.0)),
        ("lane", scenarios.drive("double_lane_change", rate_hz=100.0)),
    ]
    jobs = evaluate.make_jobs([("fast", cfg)], drives, ["mpc", "washout"])
    rows = evaluate.run_jobs(jobs, workers=2)
    evaluate.add_bounds(rows, jobs, workers=2)
    by_drive: dict[str, set[float]] = {}
    for row in rows:
        bound = evaluate.num(row, "rmse_sf_bound")
        assert 0.0 < bound <= evaluate.num(row, "rmse_sf") + 1e-9, row
        by_drive.setdefault(str(row["drive"]), set()).add(bound)
    assert all(len(v) == 1 for v in by_drive.values()), by_drive  # one solve per drive
    assert by_drive["braking"] != by_drive["lane"]
    assert "rmse_sf_bound" in evaluate.format_table(rows)
