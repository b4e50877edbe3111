"""Metrics on synthetic signals with known RMSE, correlation, delay and false cues."""

from __future__ import annotations

import math

import numpy as np

from mca_server import config
from mca_server.fidelity import metrics

G = metrics.G_M_S2


def test_rmse_and_correlation_of_known_signals() -> None:
    rng = np.random.default_rng(7)
    a = rng.standard_normal(20000)
    assert math.isclose(metrics.rmse(a + 0.3, a), 0.3, rel_tol=1e-12)
    b = rng.standard_normal(20000)
    # corr(a, a + b) = 1/sqrt(2) for independent unit-variance a, b.
    assert abs(metrics.pearson(a, a + b) - 1 / math.sqrt(2)) < 0.01
    assert math.isclose(metrics.pearson(a, -2 * a + 1), -1.0, rel_tol=1e-12)
    assert math.isnan(metrics.pearson(a, np.zeros_like(a)))


def test_delay_at_the_cross_correlation_peak() -> None:
    dt = 1e-3
    t = np.arange(0, 20, dt)
    x = np.sin(2 * np.pi * 0.3 * t) + 0.5 * np.sin(2 * np.pi * 1.1 * t + 0.4)
    for lag_s in (0.0, 0.05, 0.137, 0.4):
        k = round(lag_s / dt)
        y = np.concatenate([np.full(k, x[0]), x[: len(x) - k]])
        assert abs(metrics.delay_s(x, y, dt) - lag_s) < 1.5e-3
    # A lead is a negative delay.
    y = np.concatenate([x[80:], np.full(80, x[-1])])
    assert abs(metrics.delay_s(x, y, dt) + 0.08) < 1.5e-3


def test_delay_is_nan_when_the_correlation_peaks_outside_the_window() -> None:
    # A slow signal and a copy 1.5 s late: within +-1 s the correlation only rises towards
    # the edge, so there is no delay to report inside the window (not "1.0 s").
    dt = 1e-3
    t = np.arange(0, 60, dt)
    x = np.sin(2 * np.pi * 0.02 * t) + 0.3 * np.sin(2 * np.pi * 0.05 * t + 1.0)
    k = 1500
    y = np.concatenate([np.full(k, x[0]), x[: len(x) - k]])
    assert math.isnan(metrics.delay_s(x, y, dt))
    assert abs(metrics.delay_s(x, y, dt, max_lag_s=2.0) - 1.5) < 0.05  # a broad peak


def test_false_cue_mask_counts_opposite_signs_above_threshold() -> None:
    v = np.array([0.2, 0.2, -0.2, 0.1, 0.5, -0.5])
    s = np.array([-0.2, 0.2, 0.3, -0.3, -0.1, 0.16])
    assert metrics.false_cue_mask(v, s, 0.15).tolist() == [True, False, True, False, False, True]


def _sim_from(t: np.ndarray, fx: np.ndarray, x: np.ndarray) -> np.ndarray:
    sim = np.zeros((len(t), 19))
    sim[:, 0] = t
    sim[:, 1] = x
    sim[:, 16] = fx
    sim[:, 18] = G
    return sim


def test_excess_is_the_cue_beyond_the_vehicle_or_against_it() -> None:
    v = np.array([1.0, 1.0, -2.0, 0.0, 3.0, -1.0])
    s = np.array([0.5, 1.4, -2.5, 0.3, -0.2, 0.0])
    # under the vehicle: 0; beyond it: the difference; from a still vehicle or against it: |s|
    assert np.allclose(metrics.excess(v, s), [0.0, 0.4, 0.5, 0.3, 0.2, 0.0])


def test_axis_metrics_of_a_scaled_and_delayed_cue() -> None:
    cfg = config.default()
    dt = 1e-3
    t = np.arange(0, 10, dt)
    ax = 1.0 * np.sin(2 * np.pi * 0.5 * t)
    vehicle = np.zeros((len(t), 7))
    vehicle[:, 0] = t
    vehicle[:, 1] = ax
    vehicle[:, 3] = G
    k = 100  # 0.1 s
    fx = 0.5 * np.concatenate([np.zeros(k), ax[:-k]])
    x = 1.3 * np.sin(2 * np.pi * 0.1 * t)  # 1.3 m of the 2.6 m rail
    m = metrics.evaluate(vehicle, _sim_from(t, fx, x), cfg)
    surge = m["axes"]["surge"]  # type: ignore[index]
    assert abs(surge["delay_s"] - 0.1) < 2e-3
    assert math.isclose(surge["rmse"], metrics.rmse(fx, ax), rel_tol=1e-12)
    assert abs(surge["pos_use"] - 0.5) < 1e-6
    assert surge["violations"] == 0.0
    assert surge["false_cue_s"] == 0.0  # same sign apart from the short lag
    assert m["summary"]["violations"] == 0.0  # type: ignore[index]
    # Opposite-sign cue: false cues for most of the time where both exceed 0.15 m/s^2.
    m2 = metrics.evaluate(vehicle, _sim_from(t, -ax, x), cfg)
    assert m2["axes"]["surge"]["false_cue_share"] > 0.6  # type: ignore[index]
    assert abs(m2["axes"]["surge"]["excess_max"] - 1.0) < 1e-3  # type: ignore[index]
    assert abs(surge["excess_max"] - 0.5 * math.sin(np.pi * 0.1)) < 1e-3  # the lag's crossings
    assert math.isclose(m2["axes"]["surge"]["corr"], -1.0, rel_tol=1e-9)  # type: ignore[index]


def test_violations_and_active_bounds_are_counted() -> None:
    cfg = config.default()
    t = np.arange(0, 2, 1e-3)
    vehicle = np.column_stack([t, 0 * t, 0 * t, G + 0 * t, 0 * t, 0 * t, 0 * t])
    x = np.where(t > 1.5, 2.7, 2.6 * np.minimum(t, 1.0))  # at the limit from t=1, over at 1.5
    m = metrics.evaluate(vehicle, _sim_from(t, 0 * t, x), cfg)
    surge = m["axes"]["surge"]  # type: ignore[index]
    assert surge["violations"] == np.sum(t > 1.5)
    assert abs(surge["bound_pos"] - np.mean(x >= 2.6 * (1 - 1e-3))) < 1e-12
