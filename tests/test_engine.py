"""The real-time engine (`_core.Engine`): a real 1 kHz Rust thread for about 2 s.

The default tests assert only gross timing (a loaded 2-core machine is not a benchmark rig):
the tick count follows wall time, no input is lost, control requests are honoured in order,
stop joins. The tight figures (lateness, stalls) are ``timing`` tests (``make test-timing``).
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np
import pytest

from mca_server import _core, errors
from synthetic_table import write_grid_table

G = 9.80665
COL = {name: i for i, name in enumerate(_core.TICK_COLUMNS)}


@pytest.fixture
def table(tmp_path: Path) -> str:
    return str(write_grid_table(tmp_path / "grid.mcat", k=2, stable_law=True))


def _collect(
    engine: _core.Engine,
    parts: list[tuple[np.ndarray, np.ndarray]],
    events: list[dict[str, object]],
) -> None:
    commands, ticks, evs = engine.drain()
    parts.append((commands, ticks))
    events.extend(evs)


def _two_seconds_at_1khz(
    table: str,
) -> tuple[np.ndarray, np.ndarray, list[dict[str, object]], dict[str, object], float, int]:
    """Engage, feed a sample per loop, park at 1.5 s, stop at 2 s: commands, ticks, events,
    status, wall time (s) and the last input seq."""
    # SCHED_FIFO where permitted (root, CI), normal scheduling otherwise (reported in status).
    engine = _core.Engine(
        table, tick_rate_hz=1000.0, spin_us=100.0, realtime_priority=10, phase_lock=False
    )
    assert engine.state == "idle" and not engine.running
    parts: list[tuple[np.ndarray, np.ndarray]] = []
    events: list[dict[str, object]] = []
    engine.start()
    assert engine.running
    with pytest.raises(errors.StateError):
        engine.start()
    t0 = time.monotonic()
    engine.request("engage")
    seq = 0
    parked = False
    while (elapsed := time.monotonic() - t0) < 2.0:
        seq += 1
        assert engine.push_input(seq, elapsed, [0.0, 0.0, G + 0.5, 0.0, 0.0, 0.0])
        if not parked and elapsed > 1.5:
            engine.request("park")
            parked = True
        if engine.wait(0.05):
            _collect(engine, parts, events)
    engine.stop()
    wall_s = time.monotonic() - t0
    assert not engine.running
    _collect(engine, parts, events)
    status = engine.status()
    commands = np.concatenate([p[0] for p in parts])
    ticks = np.concatenate([p[1] for p in parts])
    return commands, ticks, events, status, wall_s, seq


def test_engine_runs_at_1khz_and_loses_nothing(table: str) -> None:
    commands, ticks, events, status, wall_s, seq = _two_seconds_at_1khz(table)
    # Tick count follows wall time (catch-up keeps the grid); indices are consecutive.
    n = ticks.shape[0]
    assert n == status["ticks"] == commands.shape[0]
    assert abs(n - 1000 * wall_s) < 0.5 * 1000 * wall_s
    np.testing.assert_array_equal(ticks[:, COL["tick"]], np.arange(n))
    deadlines = ticks[:, COL["deadline_ns"]]
    assert np.all(np.diff(deadlines) == 1e6) or status["resyncs"] > 0
    # never before the early-start window (an input queued there starts its tick)
    assert np.all(ticks[:, COL["start_ns"]] >= deadlines - status["early_start_us"] * 1e3)
    assert np.all(ticks[:, COL["end_ns"]] >= ticks[:, COL["start_ns"]])
    assert np.isfinite(commands).all()

    # Every input reached the core exactly once, in order, accepted.
    inputs = [e for e in events if e["kind"] == "input"]
    assert [e["seq"] for e in inputs] == list(range(1, seq + 1))
    assert all(e["verdict"] == "accepted" for e in inputs)
    assert status["inputs_received"] == seq and status["inputs_dropped"] == 0
    assert status["records_dropped"] == 0 and status["events_dropped"] == 0
    assert status["counters"]["accepted"] == seq
    assert ticks[-1, COL["input_seq"]] == seq
    receive = [e["receive_ns"] for e in inputs]
    assert receive == sorted(receive)

    # Requests honoured in order: idle -> engaging -> (running) -> parking.
    requests = [(e["request"], e["accepted"]) for e in events if e["kind"] == "request"]
    assert requests == [("engage", True), ("park", True)]
    states = [e["to"] for e in events if e["kind"] == "state"]
    assert states[0] == "engaging" and "parking" in states
    assert ticks[0, COL["state"]] == 1  # engaging from the first tick

    # The counters agree with the rows.
    lateness_us = ticks[:, COL["lateness_us"]]
    assert status["missed_ticks"] == int((lateness_us > 2000.0).sum())
    assert status["max_lateness_us"] == pytest.approx(lateness_us.max(), abs=1e-3)
    assert status["realtime"] in ("applied", "failed")


@pytest.mark.timing
def test_engine_ticks_are_rarely_late(table: str) -> None:
    # Ticks are rarely more than 2 ms late. A VM itself stalls now and then for tens of ms
    # (cyclictest sees it too, docs/service.md); one stall makes a run of late ticks while
    # the grid catches up, so runs are counted.
    _commands, ticks, _events, status, _wall_s, _seq = _two_seconds_at_1khz(table)
    lateness_us = ticks[:, COL["lateness_us"]]
    assert np.percentile(lateness_us, 50) < 200.0
    late = lateness_us > 2000.0
    stalls = int(np.sum(np.diff(np.r_[0, late.astype(np.int64)]) == 1))
    assert stalls <= (2 if status["realtime"] == "applied" else 5), lateness_us[late]
    assert late.sum() <= 0.1 * ticks.shape[0], lateness_us[late]


def test_stop_joins_the_tick_thread(table: str) -> None:
    engine = _core.Engine(table, phase_lock=False)
    engine.start()
    time.sleep(0.05)
    engine.stop()
    n = engine.status()["ticks"]
    assert n > 0
    commands, _ticks, _events = engine.drain()
    assert commands.shape[0] == n
    time.sleep(0.02)
    assert engine.status()["ticks"] == n
    assert not engine.wait(0.01)


def test_engine_restarts_and_keeps_its_state(table: str) -> None:
    engine = _core.Engine(table)
    engine.start()
    engine.request("engage")
    assert engine.wait(1.0)
    engine.stop()
    first = engine.status()["ticks"]
    assert first >= 1
    assert engine.state == "engaging"
    engine.start()
    time.sleep(0.05)
    engine.stop()
    _, ticks, _ = engine.drain()
    assert ticks[0, COL["tick"]] == 0 and ticks[-1, COL["tick"]] == engine.status()["ticks"] - 1
    assert engine.status()["ticks"] > first


def test_requests_while_stopped_apply_at_once(table: str) -> None:
    engine = _core.Engine(table)
    with pytest.raises(errors.StateError, match="not allowed"):
        engine.request("park")  # idle: nothing to park
    engine.request("estop")
    assert engine.state == "fault"
    engine.request("reset")
    assert engine.state == "idle"
    _, _, events = engine.drain()
    assert [e["request"] for e in events if e["kind"] == "request"] == ["park", "estop", "reset"]
    assert [e["accepted"] for e in events if e["kind"] == "request"] == [False, True, True]


def test_full_input_queue_counts_drops(table: str) -> None:
    engine = _core.Engine(table, queue_capacity=4)
    pushed = [engine.push_input(k + 1, 0.0, [0.0, 0.0, G, 0.0, 0.0, 0.0]) for k in range(10)]
    assert pushed == [True] * 4 + [False] * 6
    assert engine.status()["inputs_dropped"] == 6
    engine.start()
    assert engine.wait(1.0)
    engine.stop()
    _, _, events = engine.drain()
    assert [e["seq"] for e in events if e["kind"] == "input"] == [1, 2, 3, 4]
    with pytest.raises(errors.InputError, match="6 values"):
        engine.push_input(11, 0.0, [0.0])


def test_full_record_queue_never_blocks_the_tick(table: str) -> None:
    engine = _core.Engine(table, queue_capacity=16)
    engine.start()
    time.sleep(0.1)
    engine.stop()
    status = engine.status()
    commands, _, _ = engine.drain()
    assert commands.shape[0] == 16
    assert status["records_dropped"] == status["ticks"] - 16 > 50


def test_wait_releases_the_gil(table: str) -> None:
    engine = _core.Engine(table)  # not started: wait times out
    count = 0
    stop = threading.Event()

    def spin() -> None:
        nonlocal count
        while not stop.is_set():
            count += 1

    worker = threading.Thread(target=spin)
    worker.start()
    time.sleep(0.01)
    before = count
    t0 = time.monotonic()
    assert engine.wait(0.3) is False
    waited = time.monotonic() - t0
    during = count - before
    stop.set()
    worker.join()
    assert 0.29 < waited < 5.0
    assert during > 0  # the other thread ran while this one waited (it could not otherwise)


def test_realtime_priority_is_applied_or_reported(table: str) -> None:
    engine = _core.Engine(table, realtime_priority=5)
    assert engine.status()["realtime"] == "pending"
    engine.start()
    assert engine.wait(1.0)
    engine.stop()
    status = engine.status()
    assert status["realtime"] in ("applied", "failed")
    assert (status["realtime_errno"] != 0) == (status["realtime"] == "failed")


def test_bad_engine_settings_are_config_errors(table: str) -> None:
    with pytest.raises(errors.ConfigError, match="realtime_priority"):
        _core.Engine(table, realtime_priority=100)
    with pytest.raises(errors.ConfigError, match="queue_capacity"):
        _core.Engine(table, queue_capacity=0)
    with pytest.raises(errors.InputError, match="tick_rate_hz"):
        _core.Engine(table, tick_rate_hz=-1.0)
