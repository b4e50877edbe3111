"""The washout tuner: a seeded simplex search, the tuned-washout file, its table, the tuner
on real core runs, and ``washout_tuned`` beside Table 1's washout in ``evaluate``."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from fidelity_helpers import fast_config
from mca_server.drives import scenarios
from mca_server.errors import ConfigError
from mca_server.fidelity import evaluate, tuned_washout, washout_tuning
from mca_server.fidelity.nelder_mead import NelderMead


def _rosenbrock(x: np.ndarray) -> float:
    return float(100.0 * (x[1] - x[0] ** 2) ** 2 + (1.0 - x[0]) ** 2)


def test_nelder_mead_finds_the_rosenbrock_minimum_and_is_seeded() -> None:
    def run(seed: int) -> NelderMead:
        nm = NelderMead([-1.2, 1.0], [0.5, 0.5], seed=seed)
        for _ in range(400):
            pts = nm.ask()
            nm.tell([_rosenbrock(p) for p in pts])
        return nm

    a, b = run(3), run(3)
    assert np.allclose(a.best_x, [1.0, 1.0], atol=1e-3), a.best_x
    assert a.best_cost < 1e-6
    assert np.array_equal(a.best_x, b.best_x) and a.evaluations == b.evaluations
    with pytest.raises(ValueError, match="expected 3 costs"):
        NelderMead([0.0, 0.0], [1.0, 1.0]).tell([1.0])


def test_tuned_washout_file_round_trip_and_errors(tmp_path: Path) -> None:
    cfg = fast_config()
    params = {"surge": {"gain": 0.9, "hp_omega_rad_s": 1.5}, "yaw": {"gain": 0.8}}
    f = tmp_path / "w.toml"
    f.write_text(tuned_washout.to_toml(params, "a header\nline two"), encoding="utf-8")
    assert tuned_washout.load(f) == params
    t = tuned_washout.with_washout(cfg, params)
    assert t.washout["surge"].gain == 0.9
    assert t.washout["surge"].hp_zeta == cfg.washout["surge"].hp_zeta
    assert t.hash != cfg.hash and t.cueing == cfg.cueing
    for text, match in (
        ("[washout.surge]\ngian = 1.0\n", "'washout.surge.gian': unknown key"),
        ("[washout.surge]\ngain = 11.0\n", r"'washout.surge.gain' = 11.0 is outside \[0.0, 10"),
        ("[washout.roll]\ngain = 1.0\n", "'washout.roll' is not a cueing axis"),
        ("[mpc]\nhorizon = 3\n", r"only \[washout.<axis>\] sections"),
        ("[washout.surge]\ngain = 'x'\n", "must be a finite number"),
    ):
        f.write_text(text, encoding="utf-8")
        with pytest.raises(ConfigError, match=match) as exc:
            tuned_washout.load(f)
        assert str(f) in str(exc.value)
    # The packaged file loads and keeps every key inside its range.
    packaged = tuned_washout.load()
    assert set(packaged) == set(washout_tuning.FREE)


def test_twin_table_refuses_a_config_that_differs_beyond_the_washout(tmp_path: Path) -> None:
    from mca_server.offline.table_builder import cached_table_path

    cfg = fast_config()
    base = cached_table_path(cfg)
    other = dataclasses.replace(
        cfg, supervisor=dataclasses.replace(cfg.supervisor, park_time_s=9.0)
    )
    with pytest.raises(ConfigError, match="more than washout keys"):
        tuned_washout.twin_table(other, base, tmp_path / "x.mcat")
    t = tuned_washout.with_washout(cfg, {"sway": {"gain": 0.2}})
    assert tuned_washout.twin_table(t, base, tmp_path / "t.mcat").stat().st_size > 0


def test_tuner_lowers_the_mean_error_and_keeps_the_limits() -> None:
    cfg = fast_config()
    drives = [scenarios.drive("step_accel", 200.0), scenarios.drive("double_lane_change", 200.0)]
    res = washout_tuning.tune(cfg, drives, max_rounds=12, seed=1, workers=2)
    assert res.violations == 0
    for a in washout_tuning.FREE:
        assert res.tuned_cost[a] <= res.table1_cost[a] * (1 + 1e-12), a
    # The lateral and longitudinal channels have room to improve on Table 1 here.
    assert res.tuned_cost["surge"] < 0.99 * res.table1_cost["surge"]
    assert res.tuned_cost["sway"] < 0.99 * res.table1_cost["sway"]
    text = washout_tuning.format_result(res)
    assert "surge" in text and "hp_omega_rad_s=" in text


def test_evaluate_shows_the_tuned_washout_beside_table_1() -> None:
    cfg = fast_config()
    d = scenarios.drive("double_lane_change", rate_hz=200.0)
    params = {"sway": {"gain": 0.9, "hp_omega_rad_s": 1.0}}
    jobs = evaluate.make_jobs([("c", cfg)], [("dlc", d)], ["washout", "washout_tuned"], params)
    rows = evaluate.run_jobs(jobs, workers=1)
    t1, tuned = rows
    assert tuned["algorithm"] == "washout_tuned" and evaluate.num(tuned, "violations") == 0
    assert evaluate.num(t1, "surge.rmse") == evaluate.num(tuned, "surge.rmse")  # untouched axis
    assert evaluate.num(t1, "sway.rmse") != evaluate.num(tuned, "sway.rmse")
