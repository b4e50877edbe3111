"""Input-synchronised tick phase of the real Engine at 1 kHz: a Python thread sends a sample
every 1 ms on its own absolute grid, placed at a chosen phase of the engine's grid. The
automatic lock slews the engine's grid until samples arrive ~125 µs before the tick start;
``shift_phase`` moves the grid by hand. The tick count always follows the wall clock.
Every test here judges wall-clock phase (tens of µs), so the module is ``timing``: it runs in
``make test-timing`` on a quiet machine, not in the default gate. The lock's logic itself is
tested deterministically in ``crates/mca_core/src/engine/phase.rs``."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np
import pytest

from mca_server import _core, errors

TABLE = str(Path(__file__).parent / "golden" / "heave_small.mcat")
G = 9.80665
PERIOD_NS = 1_000_000
MAX_SLEW_NS = 20_000
COL = {name: i for i, name in enumerate(_core.TICK_COLUMNS)}

pytestmark = pytest.mark.timing


class Feeder:
    """Pushes one sample per period at ``first_ns + k · period`` (sleep to the grid point);
    every ``late_every``-th sample (0 = none) ``late_ns`` later than that."""

    def __init__(
        self, engine: _core.Engine, first_ns: int, late_every: int = 0, late_ns: int = 0
    ) -> None:
        self.engine, self.first_ns = engine, first_ns
        self.late_every, self.late_ns = late_every, late_ns
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.sent = 0

    def _run(self) -> None:
        k = 0
        while not self.stop.is_set():
            due = self.first_ns + k * PERIOD_NS
            if self.late_every and (k + 1) % self.late_every == 0:
                due += self.late_ns
            wait_ns = due - time.monotonic_ns()
            if wait_ns > 0:
                time.sleep(wait_ns * 1e-9)
            k += 1
            self.sent += 1
            self.engine.push_input(k, k * 1e-3, [0.0, 0.0, G, 0.0, 0.0, 0.0])

    def __enter__(self) -> Feeder:
        self.thread.start()
        return self

    def __exit__(self, *_: object) -> None:
        self.stop.set()
        self.thread.join()


def _ticks(engine: _core.Engine) -> np.ndarray:
    _, ticks, _ = engine.drain()
    return ticks


def _leads_us(ticks: np.ndarray) -> np.ndarray:
    """tick start − receive of the newest sample, on ticks that took a new sample (µs)."""
    recv = ticks[:, COL["input_receive_ns"]]
    new = np.r_[False, np.diff(recv) != 0] & (recv > 0)
    leads: np.ndarray = (ticks[new, COL["start_ns"]] - recv[new]) / 1e3
    return leads


def _started(phase_lock: bool, target_us: float = 125.0) -> tuple[_core.Engine, int]:
    """A running engine and the deadline of its first tick (ns)."""
    engine = _core.Engine(
        TABLE,
        spin_us=100.0,
        phase_lock=phase_lock,
        phase_target_us=target_us,
        input_wait_us=0.0,
        early_start_us=0.0,  # the lead measured here is the lock's alone
    )
    engine.start()
    assert engine.wait(1.0)
    first = _ticks(engine)
    return engine, int(first[0, COL["deadline_ns"]])


def _check_grid(ticks: np.ndarray, wall_s: float) -> np.ndarray:
    """No tick skipped or doubled; returns the deadline steps minus the period (ns)."""
    n = len(ticks)
    np.testing.assert_array_equal(np.diff(ticks[:, COL["tick"]]), np.ones(n - 1))
    steps = np.diff(ticks[:, COL["deadline_ns"]]) - PERIOD_NS
    assert np.all(steps > -PERIOD_NS)  # strictly increasing deadlines
    assert abs(n - 1000 * wall_s) < 0.1 * 1000 * wall_s, (n, wall_s)
    return steps


def test_the_lock_pulls_inputs_to_just_before_the_tick() -> None:
    engine, d0 = _started(phase_lock=True)
    try:
        # samples 100 µs after a deadline: without the lock they would wait ~900 µs (less
        # Python's late wake-up); the lock takes the short way round: later ticks
        t0 = time.monotonic()
        with Feeder(engine, d0 + 20 * PERIOD_NS + 100_000):
            time.sleep(1.2)
            status = engine.status()
        wall_s = time.monotonic() - t0
        engine.stop()
        ticks = _ticks(engine)
    finally:
        engine.stop()
    steps = _check_grid(ticks, wall_s)
    if status["resyncs"] == 0:
        assert np.all(np.abs(steps) <= MAX_SLEW_NS)  # every move of the lock is a slew
    leads = _leads_us(ticks)
    early, late = leads[:15], leads[len(leads) // 2 :]
    assert np.median(early) > 300.0, np.median(early)  # the starting phase was off target
    assert 60.0 <= np.median(late) <= 250.0, np.median(late)
    assert np.mean((late >= 25.0) & (late <= 350.0)) > 0.7
    assert status["phase_lock"] in ("locked", "slewing")
    assert status["phase_target_us"] == 125.0
    assert isinstance(status["phase_lead_us"], float)
    # moved by the shortest way from the initial lead to 125 µs (mod 1 ms): its size depends
    # on how late Python wakes (tens to hundreds of µs), a few hundred µs either way
    assert 150.0 < abs(float(status["phase_shift_us"])) < 700.0, status["phase_shift_us"]


def test_shift_phase_moves_the_grid_and_the_lock_holds_without_inputs() -> None:
    engine, d0 = _started(phase_lock=False)
    try:
        with pytest.raises(errors.InputError):
            engine.shift_phase(PERIOD_NS)
        with pytest.raises(errors.InputError):
            engine.shift_phase(-PERIOD_NS - 5)
        t0 = time.monotonic()
        with Feeder(engine, d0 + 20 * PERIOD_NS + 400_000):
            time.sleep(0.4)
            before = _ticks(engine)
            engine.shift_phase(-300_000)  # ticks 300 µs earlier: samples wait 300 µs less
            time.sleep(0.4)
            after = _ticks(engine)
            status = engine.status()
        wall_s = time.monotonic() - t0
        engine.stop()
        rest = _ticks(engine)
    finally:
        engine.stop()
    ticks = np.concatenate([before, after, rest])
    steps = _check_grid(ticks, wall_s)
    if status["resyncs"] == 0:
        assert sorted(set(steps.tolist())) == [-300_000.0, 0.0]  # one move, exactly
    assert status["phase_lock"] == "off" and status["phase_shift_us"] == -300.0
    moved = np.median(_leads_us(after)[50:]) - np.median(_leads_us(before)[50:])
    assert -380.0 < moved < -220.0, moved


def test_a_configured_target_and_the_lock_keeps_the_grid_when_inputs_stop() -> None:
    with pytest.raises(errors.ConfigError):
        _core.Engine(TABLE, phase_target_us=1000.0)
    engine, d0 = _started(phase_lock=True, target_us=250.0)
    try:
        with Feeder(engine, d0 + 20 * PERIOD_NS + 100_000):
            time.sleep(0.5)
            locked = engine.status()
        time.sleep(0.15)  # > 100 ticks without a sample: holding from now on
        shift_us = engine.status()["phase_shift_us"]
        time.sleep(0.3)
        status = engine.status()
        engine.stop()
        ticks = _ticks(engine)
    finally:
        engine.stop()
    assert locked["phase_target_us"] == 250.0
    assert 150.0 < float(locked["phase_lead_us"]) < 350.0, locked["phase_lead_us"]
    assert status["phase_lock"] == "holding"
    assert status["phase_shift_us"] == shift_us  # no move after the inputs stopped
    assert shift_us != 0.0
    np.testing.assert_array_equal(np.diff(ticks[:, COL["tick"]]), np.ones(len(ticks) - 1))


def _late_sample_run(wait_us: float) -> tuple[dict[str, object], np.ndarray]:
    """Samples sent 350 µs before each deadline (Python wakes ~50..300 µs late), every 5th one
    450 µs later, so that it misses its deadline by ~100..400 µs. Returns the status and, for
    those late samples, start of the tick that used them − their receive time (ns)."""
    engine = _core.Engine(
        TABLE, spin_us=100.0, phase_lock=False, input_wait_us=wait_us, early_start_us=0.0
    )
    engine.start()
    try:
        assert engine.wait(1.0)
        d0 = int(_ticks(engine)[0, COL["deadline_ns"]])
        with Feeder(engine, d0 + 20 * PERIOD_NS - 350_000, late_every=5, late_ns=450_000):
            time.sleep(1.0)
        engine.stop()
        status = engine.status()
        _, ticks, events = engine.drain()
    finally:
        engine.stop()
    deadlines = ticks[:, COL["deadline_ns"]]
    # the grid itself does not move: deadlines stay one period apart, no tick skipped
    np.testing.assert_array_equal(np.diff(deadlines), np.full(len(deadlines) - 1, PERIOD_NS))
    tick_ids = ticks[:, COL["tick"]].astype(int).tolist()
    start = dict(zip(tick_ids, ticks[:, COL["start_ns"]].tolist(), strict=True))
    late = [e for e in events if e["kind"] == "input" and e["seq"] % 5 == 0]
    return status, np.array([start[e["tick"]] - e["receive_ns"] for e in late])


def test_a_due_sample_that_misses_its_deadline_is_waited_for() -> None:
    with pytest.raises(errors.ConfigError):
        _core.Engine(TABLE, input_wait_us=1000.0)
    waited, with_wait = _late_sample_run(800.0)
    plain, without = _late_sample_run(0.0)
    n = len(with_wait)
    assert n > 150 and len(without) > 150
    assert waited["input_wait_us"] == 800.0 and plain["input_wait_us"] == 0.0
    # without the wait a late sample waits for the next tick; with it, its own tick starts
    # as soon as it is there. Loose shares: on a loaded machine Python's sleep overshoots by
    # up to ~1 ms for stretches, and then the sample is later than the wait allows.
    assert np.median(without) > 400_000, np.median(without)
    prompt_without = float(np.mean(without < 100_000))
    prompt_with = float(np.mean(with_wait < 100_000))
    assert prompt_without < 0.1, np.sort(without)
    assert prompt_with > max(0.25, prompt_without + 0.2), np.sort(with_wait)
    assert int(waited["input_waits"]) >= n // 4, (waited, n)  # type: ignore[call-overload]
    assert plain["input_waits"] == 0 and plain["input_wait_timeouts"] == 0
