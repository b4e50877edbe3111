"""OMCT on systems with known frequency responses: a pure gain and a first-order filter."""

from __future__ import annotations

import math

import numpy as np

from mca_server.fidelity import omct

G = omct.G_M_S2


def _sim(drive: np.ndarray, fx: np.ndarray) -> np.ndarray:
    sim = np.zeros((len(drive), 19))
    sim[:, 0] = drive[:, 0]
    sim[:, 16] = fx
    sim[:, 18] = drive[:, 3]
    return sim


def test_pure_gain_recovers_gain_and_zero_phase() -> None:
    def run(drive: np.ndarray) -> np.ndarray:
        return _sim(drive, 0.7 * drive[:, 1])

    res = omct.omct(run, tests=("surge",), rate_hz=200.0)
    assert len(res["surge"]) == 12
    assert math.isclose(res["surge"][0].omega_rad_s, 0.1)
    assert math.isclose(res["surge"][-1].omega_rad_s, 15.848931924611133)
    for p in res["surge"]:
        assert abs(p.gain - 0.7) < 1e-9
        assert abs(p.phase_deg) < 1e-6
        assert p.residual < 1e-9


def test_first_order_filter_recovers_the_analytic_gain_and_phase() -> None:
    tau, rate = 0.5, 1000.0
    dt = 1.0 / rate
    lam = math.exp(-dt / tau)

    def run(drive: np.ndarray) -> np.ndarray:
        # 1/(tau s + 1), exact ZOH: the sampled-and-held input adds a dt/2 delay.
        from scipy.signal import lfilter

        y = lfilter([0.0, 1.0 - lam], [1.0, -lam], drive[:, 1])
        return _sim(drive, y)

    freqs = omct.FREQUENCIES_RAD_S[::3]
    res = omct.omct(run, tests=("surge",), frequencies=freqs, rate_hz=rate)
    for p in res["surge"]:
        w = p.omega_rad_s
        gain = 1.0 / math.sqrt(1.0 + (w * tau) ** 2)
        phase = -math.degrees(math.atan(w * tau) + w * dt / 2)
        assert abs(p.gain - gain) < 1e-4 * gain
        assert abs(p.phase_deg - phase) < 0.02
        assert p.residual < 1e-3


def test_cross_coupling_shares_the_run_and_rate_amplitudes_follow_the_limits() -> None:
    from mca_server import config

    cfg = config.default()
    calls = []

    def run(drive: np.ndarray) -> np.ndarray:
        calls.append(1)
        sim = _sim(drive, drive[:, 1])
        sim[:, 5] = -drive[:, 1] / G  # pitch = -tilt: full tilt coordination
        return sim

    res = omct.omct(run, cfg, tests=("surge", "surge_pitch"), frequencies=(0.5,))
    assert len(calls) == 1
    p = res["surge_pitch"][0]
    assert abs(p.gain - 1 / G) < 1e-9 and abs(abs(p.phase_deg) - 180.0) < 1e-6
    yaw = omct.TESTS["yaw"]
    lim = cfg.rotation["yaw"]
    for w in omct.FREQUENCIES_RAD_S:
        a = omct.amplitude(yaw, w, cfg)
        assert a <= 0.3 * lim.rate_rad_s + 1e-15
        assert a / w <= 0.3 * lim.angle_rad + 1e-15
        assert a * w <= 0.3 * lim.acceleration_rad_s2 + 1e-15
