"""Vestibular filters against their analytic step responses (exact ZOH discretisation)."""

from __future__ import annotations

import numpy as np
import pytest

from mca_server.fidelity import vestibular


def _otolith_step(t: np.ndarray, m: vestibular.Otolith) -> np.ndarray:
    # K (ta s + 1) / ((tL s + 1)(ts s + 1)) * 1/s, by partial fractions.
    K, ta, tl, ts = m.gain, m.tau_a_s, m.tau_l_s, m.tau_s_s
    return K * (
        1.0 - (tl - ta) / (tl - ts) * np.exp(-t / tl) - (ta - ts) / (tl - ts) * np.exp(-t / ts)
    )


def _canal_step(t: np.ndarray, m: vestibular.Canal) -> np.ndarray:
    # K ta tL s / (ta tL ts prod(s - p_i)): residues at the three poles p_i = -1/tau_i.
    K, ta, tl, ts = m.gain, m.tau_a_s, m.tau_l_s, m.tau_s_s
    poles = [-1 / ta, -1 / tl, -1 / ts]
    y = np.zeros_like(t)
    for i, p in enumerate(poles):
        den = np.prod([p - q for j, q in enumerate(poles) if j != i])
        y += p * np.exp(p * t) / den
    return K * ta * tl / (ta * tl * ts) * y


@pytest.mark.parametrize("dt_s", [1e-3, 1e-2])
def test_otolith_step_matches_the_analytic_response(dt_s: float) -> None:
    m = vestibular.Otolith()
    n = round(60.0 / dt_s)
    x = np.ones(n)
    x[0] = 0.0  # at rest, then a unit step held from sample 1 on
    y = vestibular.otolith(x, dt_s)
    t = np.arange(n) * dt_s
    expected = np.concatenate([[0.0], _otolith_step(t[:-1], m)])
    assert np.max(np.abs(y - expected)) < 1e-9
    assert abs(y[-1] - m.gain) < 0.01  # DC gain K = 0.4 (after 60 s, tau_L = 5.33 s)
    assert y.max() > 2 * m.gain  # overshoot: the band gain K tau_a / tau_L exceeds K


@pytest.mark.parametrize("dt_s", [1e-3, 1e-2])
def test_canal_step_matches_the_analytic_response(dt_s: float) -> None:
    m = vestibular.Canal()
    n = round(30.0 / dt_s)
    x = np.ones(n)
    x[0] = 0.0
    y = vestibular.canal(x, dt_s)
    t = np.arange(n) * dt_s
    expected = np.concatenate([[0.0], _canal_step(t[:-1], m)])
    assert np.max(np.abs(y - expected)) < 1e-8
    # Rate estimate close to 1 right after the step, then decays with tau_L = 5.73 s.
    assert 0.95 < y[round(0.1 / dt_s)] <= 1.0
    assert abs(y[round(5.73 / dt_s) + 1] - np.exp(-1)) < 0.05


def test_filters_start_in_steady_state() -> None:
    y = vestibular.otolith(np.full(1000, 2.0), 1e-3)
    assert np.allclose(y, 0.8)  # 2 m/s^2 held: perceived K * 2 from the start
    assert np.allclose(vestibular.canal(np.full(1000, 0.3), 1e-3), 0.0, atol=1e-12)
