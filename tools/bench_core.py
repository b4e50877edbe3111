"""Offline cueing throughput: the Rust core from Python against Python baselines, one run.

    python tools/bench_core.py [--minutes 10] [--reference-s 2] [--clarabel-s 0.5]

Prints µs per 1 kHz tick of
- ``mca_server.online.cue`` (validation + ``_core.Cueing.run``, GIL released) on a ``--minutes``
  drive (1 kHz input; target ≤ 3 µs per tick), and ``_core.Cueing.run`` alone;
- the core's classical washout on the same drive (baseline in the same core);
- the core's tick with its law handed in from Python (``_core.Cueing.run_with_law`` with
  ``AxisTable.locate`` / ``law_at``: the cost of a Python law per axis and tick) on the first
  ``--reference-s``;
- the same with the law an online Clarabel solve of each axis's mp-QP per tick (the implicit
  MPC, ``baselines.implicit``) on the first ``--clarabel-s``;
and the ratios. The table is the config's (default: the packaged default), from the
build cache (built if missing).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from mca_server import _core, config
from mca_server.drives import scenarios
from mca_server.fidelity import baselines
from mca_server.offline.table_builder import cached_table_path
from mca_server.online.cue import cue

DRIVES = ("double_lane_change", "slalom", "braking_step", "sustained_curve", "step_accel")


def long_drive(minutes: float, rate_hz: float = 1000.0) -> np.ndarray:
    """Built-in drives back to back (times shifted) until ``minutes`` are covered."""
    parts = []
    t_end = 0.0
    i = 0
    while t_end < minutes * 60.0:
        d = scenarios.drive(DRIVES[i % len(DRIVES)], rate_hz=rate_hz).copy()
        d[:, 0] += t_end - d[0, 0] + (1.0 / rate_hz if parts else 0.0)
        parts.append(d)
        t_end = float(d[-1, 0])
        i += 1
    drive = np.concatenate(parts)
    return np.ascontiguousarray(drive[drive[:, 0] <= minutes * 60.0])


def per_tick_us(seconds: float, commands: np.ndarray) -> float:
    return seconds / commands.shape[0] * 1e6


def timed(fn, *args, repeat: int = 1):  # type: ignore[no-untyped-def]
    best = float("inf")
    out = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn(*args)
        best = min(best, time.perf_counter() - t0)
    return best, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--reference-s", type=float, default=2.0)
    ap.add_argument("--clarabel-s", type=float, default=0.5)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--engine-s", type=float, default=5.0)
    ap.add_argument("--config", help="config TOML (default: the packaged default config)")
    args = ap.parse_args()

    cfg = config.resolve(args.config)
    t0 = time.perf_counter()
    table = cached_table_path(cfg)
    print(f"table {table} ({time.perf_counter() - t0:.1f} s to find/build)")
    rust = _core.Table(str(table))
    print("axes " + ", ".join(f"{a}: {rust.n_regions(a)} regions" for a in rust.axes))

    vehicle = long_drive(args.minutes)
    print(f"drive: {vehicle.shape[0]} input rows at 1 kHz, {vehicle[-1, 0] - vehicle[0, 0]:.1f} s")

    s_cue, cmd = timed(cue, cfg, vehicle, repeat=args.repeat)
    core = _core.Cueing(str(table), "mpc", 1000.0, False)
    s_run, cmd_run = timed(core.run, vehicle, repeat=args.repeat)
    assert np.array_equal(cmd, cmd_run)
    wash = _core.Cueing(str(table), "washout", 1000.0, False)
    s_wash, cmd_wash = timed(wash.run, vehicle, repeat=args.repeat)
    us_cue = per_tick_us(s_cue, cmd)
    us_run = per_tick_us(s_run, cmd_run)
    us_wash = per_tick_us(s_wash, cmd_wash)
    print(
        f"mca_server.online.cue (mpc)    {us_cue:8.3f} us/tick  ({cmd.shape[0]} ticks, "
        f"{s_cue:.2f} s; target <= 3 us)"
    )
    print(f"_core.Cueing.run (mpc)  {us_run:8.3f} us/tick")
    print(
        f"_core.Cueing.run (wash) {us_wash:8.3f} us/tick  (ratio mpc/washout "
        f"{us_run / us_wash:.2f})"
    )

    short = vehicle[vehicle[:, 0] <= vehicle[0, 0] + args.reference_s]
    s_ref, ref = timed(_python_law_run, short, table)
    us_ref = per_tick_us(s_ref, ref)
    agree = float(np.max(np.abs(ref - cmd[: ref.shape[0]])))
    print(
        f"Python law in the tick  {us_ref:8.1f} us/tick  ({ref.shape[0]} ticks; "
        f"max |Python law - Rust| = {agree:.3g}); ratio = {us_ref / us_run:.0f}x"
    )

    shorter = vehicle[vehicle[:, 0] <= vehicle[0, 0] + args.clarabel_s]
    stats = baselines.ImplicitStats()
    s_qp, qp = timed(baselines.implicit, cfg, shorter, table, stats)
    us_qp = per_tick_us(s_qp, qp)
    print(
        f"online Clarabel loop    {us_qp:8.1f} us/tick  ({qp.shape[0]} ticks, "
        f"{len(rust.axes)} QPs per tick, {stats.infeasible} infeasible θ); "
        f"ratio Clarabel/Rust = {us_qp / us_run:.0f}x"
    )
    engine_figures(str(table), args.engine_s)


def _python_law_run(vehicle: np.ndarray, table: str) -> np.ndarray:
    """The core's tick with the table's law evaluated in Python (``AxisTable``)."""
    from mca_server.table import Table

    t = Table.load(table)
    axes = {a: t.axis(a) for a in t.axes}

    def law(axis: str, theta: np.ndarray) -> tuple[np.ndarray, bool]:
        region, inside = axes[axis].locate(theta)
        return axes[axis].law_at(region, theta), inside

    rows, _ = _core.Cueing(table).run_with_law(vehicle, law)
    return np.asarray(rows)


def engine_figures(table: str, seconds: float) -> None:
    """The real-time engine for ``seconds``: lateness, compute, and consumer wake-up delay."""
    cols = {c: i for i, c in enumerate(_core.TICK_COLUMNS)}
    engine = _core.Engine(table, realtime_priority=10)
    engine.start()
    engine.request("engage")
    wake_us = []
    ticks = []
    t0 = time.monotonic()
    seq = 0
    while time.monotonic() - t0 < seconds:
        seq += 1
        engine.push_input(seq, time.monotonic(), [0.5, -0.3, 9.80665, 0.0, 0.0, 0.05])
        if engine.wait(0.1):
            woke = _core.monotonic_ns()
            _, rows, _ = engine.drain()
            if rows.shape[0]:
                wake_us.append((woke - rows[-1, cols["end_ns"]]) / 1e3)
                ticks.append(rows)
    engine.stop()
    status = engine.status()
    rows = np.concatenate(ticks)
    late = rows[:, cols["lateness_us"]]
    comp = rows[:, cols["compute_us"]]
    w = np.asarray(wake_us)
    print(
        f"engine {seconds:g} s: {status['ticks']} ticks, realtime={status['realtime']}, "
        f"missed(>2 ms)={status['missed_ticks']}, inputs {status['inputs_received']} "
        f"dropped {status['inputs_dropped']}"
    )
    for name, v in (("lateness", late), ("compute", comp), ("consumer wake-up", w)):
        p50, p99, p999 = np.percentile(v, [50, 99, 99.9])
        print(
            f"  {name:<17} p50 {p50:8.1f} us  p99 {p99:8.1f} us  p99.9 {p999:8.1f} us  "
            f"max {v.max():8.1f} us"
        )


if __name__ == "__main__":
    main()
