"""``Cueing.replay`` (bulk supervised re-run in Rust) against the tick-by-tick Python loop of
``request``/``push``/``step`` on the golden heave table: equal bit for bit, with ticks
without inputs, ticks with several inputs, rejected samples and refused requests."""

from __future__ import annotations

import contextlib
from pathlib import Path

import numpy as np
import pytest

from mca_server import _core, errors

TABLE = Path(__file__).parent / "golden" / "heave_small.mcat"
G = 9.80665
N_TICKS = 4000
PRE_TICKS = 7  # ticks stepped before the replay: it starts from the Cueing's current tick


def _session(rng: np.random.Generator) -> tuple[np.ndarray, list[tuple[int, str]]]:
    """Input rows [tick, seq, t, ax, ay, az, p, q, r] (sorted by tick) and requests."""
    rows: list[list[float]] = []
    seq = 0
    for k in range(PRE_TICKS, PRE_TICKS + N_TICKS):
        n = int(rng.choice([0, 1, 1, 1, 2, 3]))  # gaps and jitter bunches
        if 3000 <= k < 3300:
            n = 0  # a long gap: the supervisor's stale-input handling runs too
        for _ in range(n):
            seq += 1
            t = k * 1e-3
            heave = 1.5 * np.sin(2 * np.pi * 0.7 * t) + 0.2 * rng.standard_normal()
            row = [float(k), float(seq), t, 0.3, -0.1, G + heave, 0.0, 0.01, 0.02]
            if rng.random() < 0.01:
                row[5] = float("nan")  # rejected: non-finite
            if rng.random() < 0.01:
                row[1] = float(seq - 1)  # rejected: duplicate / out of order
            rows.append(row)
    requests = [
        (PRE_TICKS + 10, "engage"),
        (PRE_TICKS + 10, "engage"),  # refused (already engaging): ignored
        (PRE_TICKS + 1500, "reset"),  # refused in running: ignored
        (PRE_TICKS + 2500, "park"),
        (PRE_TICKS + 3500, "estop"),
        (PRE_TICKS + 3600, "reset"),
        (PRE_TICKS + 3700, "engage"),
    ]
    return np.array(rows), requests


def _loop(cue: _core.Cueing, inputs: np.ndarray, requests: list[tuple[int, str]]) -> np.ndarray:
    out = np.empty((N_TICKS, 19))
    for i, k in enumerate(range(PRE_TICKS, PRE_TICKS + N_TICKS)):
        for tick, req in requests:
            if tick == k:
                with contextlib.suppress(errors.StateError):
                    cue.request(req)
        for row in inputs[inputs[:, 0] == k]:
            cue.push(row[1:].tolist())
        out[i] = cue.step(None)
    return out


def _fresh() -> _core.Cueing:
    cue = _core.Cueing(str(TABLE), "mpc", 1000.0, True)
    for _ in range(PRE_TICKS):
        cue.step(None)
    return cue


def test_bulk_replay_equals_the_tick_by_tick_loop_bit_for_bit() -> None:
    inputs, requests = _session(np.random.default_rng(20261213))
    by_loop = _fresh()
    expected = _loop(by_loop, inputs, requests)
    bulk = _fresh()
    got = bulk.replay(N_TICKS, inputs, requests)
    assert got.shape == (N_TICKS, 19) and got.dtype == np.float64
    assert np.array_equal(got.view(np.uint64), expected.view(np.uint64))
    # the session really exercised the supervisor and the input checks
    assert bulk.counters == by_loop.counters
    c = bulk.counters
    assert c["ticks"] == PRE_TICKS + N_TICKS
    assert c["rejected_nonfinite"] > 0 and c["rejected_order"] > 0
    assert np.ptp(got[:, 3]) > 0.01  # heave moved
    assert bulk.state == by_loop.state
    assert np.array_equal(bulk.last_tick, by_loop.last_tick)
    # continues from where it stopped: one more tick each, still identical
    assert np.array_equal(bulk.step(None), by_loop.step(None))


def test_bulk_replay_checks_its_arguments_before_running() -> None:
    cue = _fresh()
    rows = np.array([[PRE_TICKS + 1.0, 1, 0.0, 0, 0, G, 0, 0, 0]])
    dtick = np.zeros(9)
    dtick[0] = 1.0
    bad = [
        (rows[:, :8], []),  # shape
        (np.vstack([rows, rows - dtick]), []),  # not sorted by tick
        (rows - (PRE_TICKS + 1) * dtick, []),  # tick 0 < current tick
        (rows + 10 * dtick, []),  # beyond n_ticks
        (rows + 0.5 * dtick, []),  # not an integer tick
        (rows, [(PRE_TICKS, "jump")]),  # unknown request
        (rows, [(PRE_TICKS + 10, "engage")]),  # request beyond n_ticks
    ]
    for inputs, requests in bad:
        with pytest.raises(errors.InputError):
            cue.replay(5, inputs, requests)
    assert cue.counters["ticks"] == PRE_TICKS  # nothing ran
    out = cue.replay(5, rows, [(PRE_TICKS, "engage")])
    assert out.shape == (5, 19) and cue.state == "engaging"
    assert cue.replay(0, np.zeros((0, 9)), []).shape == (0, 19)
