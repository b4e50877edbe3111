"""The MCAP log writers side by side: the Python ``Recorder`` and the Rust ``_core.McapLog``.

    python tools/recorder_bench.py [--seconds 60] [--flush-interval-s 0.05] [--json]

Feeds each writer in turn, each in a fresh child process (so that one's heap does not serve
the next), ``--seconds`` of a server-like log in real time: per 1 kHz tick a ReceivedMotion
(92 B), a PlatformCommand (196 B) and a TickTiming (106 B), a ``/status`` JSON at 10 Hz and
a few ``/events``. A first pass with no writer gives the producer's own cost (the baseline).
Prints per writer: process CPU per second of log (CPU s / log s, as % of one core, and less
the baseline), the writer thread's own CPU, the mean and longest wall time of a flush (chunk
close and write), the producer's lateness (p99 / max: what the writer costs the other
threads of the process, e.g. through the GIL), the peak RSS growth, the close (finish) time
and the file size; then the Rust/Python ratios.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from mca_server.log.channels import open_mcap_log
from mca_server.log.recorder import Recorder
from mca_server.wire import protocol

PERIOD_NS = 1_000_000
#: distinct ticks of payloads, cycled (more than a chunk holds at a 50 ms flush)
POOL_TICKS = 1000
_CLK_TCK = os.sysconf("SC_CLK_TCK")


def payload_pool() -> list[tuple[bytes, bytes, bytes]]:
    """Encoded (motion, command, tick) payloads of a smooth drive, one triple per tick."""
    out = []
    for k in range(POOL_TICKS):
        t_s = k * 1e-3
        acc = [np.sin(t_s * 3.0), 0.5 * np.cos(t_s * 2.0), 9.81 + 0.1 * np.sin(t_s)]
        rate = [0.01 * np.sin(t_s), 0.02 * np.cos(t_s), 0.1 * np.sin(2 * t_s)]
        stamp = 10_000_000_000 + k * PERIOD_NS
        motion = protocol.encode_received_motion(0, k + 1, stamp, stamp + 300_000, k, acc, rate)
        row = [t_s, *(0.01 * np.sin(t_s + j) for j in range(18))]
        command = protocol.encode_platform_command(2, k + 1, k, stamp + 50_000, k + 1, row)
        tick = protocol.encode_tick_timing(
            2, 15, k, k + 1, stamp, stamp + 1000, stamp + 6000, stamp - 300_000,
            stamp + 50_000, 1.0 + (k % 7), 4.0, [k % 97, k % 31, k % 13, 3], [0] * 4, [0, 0],
        )  # fmt: skip
        out.append((motion, command, tick))
    return out


def _rss_kib() -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    return 0


def _thread_cpu_s(tid: int | None) -> float:
    if not tid:
        return 0.0
    try:
        with open(f"/proc/self/task/{tid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
    except OSError:  # the thread has ended
        return 0.0
    return (int(fields[11]) + int(fields[12])) / _CLK_TCK  # utime + stime


class _NoWriter:
    """The baseline: takes the records and does nothing."""

    native_id = None

    def put(self, topic: str, time_ns: int, data: bytes, publish_ns: int | None = None) -> None:
        pass

    def put_json(self, topic: str, time_ns: int, obj: Any) -> None:
        json.dumps(obj, separators=(",", ":"))

    def close(self) -> None:
        return None


def run_one(
    make: Callable[[], Any], seconds: float, pool: list[tuple[bytes, bytes, bytes]]
) -> dict[str, float]:
    """Feed one writer ``seconds`` of log in real time; its figures."""
    rss0 = _rss_kib()
    rec = make()
    tid = rec.native_id
    cpu0, wall0 = time.process_time(), time.monotonic()
    t0 = time.monotonic_ns()
    n_ticks = int(seconds * 1000)
    lateness_ns = np.zeros(n_ticks, dtype=np.int64)
    rss_peak = _rss_kib()
    for k in range(n_ticks):
        due = t0 + k * PERIOD_NS
        now = time.monotonic_ns()
        if due > now:
            time.sleep((due - now) * 1e-9)
            now = time.monotonic_ns()
        lateness_ns[k] = now - due
        motion, command, tick = pool[k % POOL_TICKS]
        rec.put("/vehicle/motion", now - 300_000, motion)
        rec.put("/platform/command", now + 50_000, command)
        rec.put("/tick", now, tick)
        if k % 100 == 0:
            rec.put_json("/status", now, {"state": "running", "tick": k, "late_ticks": 0})
            rss_peak = max(rss_peak, _rss_kib())
        if k % 2000 == 0:
            rec.put_json("/events", now, {"kind": "info", "tick": k, "time_ns": now})
    thread_cpu = _thread_cpu_s(tid)  # before close: the thread ends there
    close_start = time.monotonic()
    stats = rec.close()
    close_s = time.monotonic() - close_start
    cpu_s = time.process_time() - cpu0
    log_s = time.monotonic() - wall0
    rss_peak = max(rss_peak, _rss_kib())
    late_us = lateness_ns / 1e3
    return {
        "log_s": log_s,
        "cpu_per_log_s": cpu_s / log_s,
        "writer_thread_cpu_per_log_s": thread_cpu / log_s,
        "longest_flush_ms": stats.longest_flush_s * 1e3 if stats else 0.0,
        "mean_flush_ms": stats.total_flush_s * 1e3 / max(1, stats.flushes) if stats else 0.0,
        "flushes": float(stats.flushes) if stats else 0.0,
        "dropped": float(stats.dropped) if stats else 0.0,
        "producer_late_p99_us": float(np.percentile(late_us, 99)),
        "producer_late_max_us": float(late_us.max()),
        "rss_peak_growth_mib": (rss_peak - rss0) / 1024,
        "close_ms": close_s * 1e3,
    }


def _child(name: str, seconds: float, flush_interval_s: float) -> dict[str, float]:
    """One writer's figures, in this process."""
    pool = payload_pool()
    assert [len(p) for p in pool[0]] == [92, 196, 106], [len(p) for p in pool[0]]
    with tempfile.TemporaryDirectory(prefix="recorder-bench-") as tmp:
        path = Path(tmp) / f"{name}.mcap"
        makers: dict[str, Callable[[], Any]] = {
            "baseline": _NoWriter,
            "python": lambda: Recorder(path, flush_interval_s=flush_interval_s),
            "rust": lambda: open_mcap_log(path, flush_interval_s=flush_interval_s),
        }
        out = run_one(makers[name], seconds, pool)
        if path.exists():
            out["file_mib"] = path.stat().st_size / 2**20
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="log seconds per writer")
    ap.add_argument("--flush-interval-s", type=float, default=0.05)
    ap.add_argument("--json", action="store_true", help="print the figures as JSON")
    ap.add_argument("--only", choices=("baseline", "python", "rust"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    fi = args.flush_interval_s
    if args.only:  # a child: one writer, figures as JSON
        print(json.dumps(_child(args.only, args.seconds, fi)))
        return
    results: dict[str, dict[str, float]] = {}
    for name in ("baseline", "python", "rust"):
        cmd = [sys.executable, __file__, "--only", name, "--seconds", str(args.seconds),
               "--flush-interval-s", str(fi)]  # fmt: skip
        done = subprocess.run(cmd, capture_output=True, text=True, check=True)
        results[name] = json.loads(done.stdout)
    base = results["baseline"]["cpu_per_log_s"]
    for name in ("python", "rust"):
        results[name]["cpu_less_baseline_per_log_s"] = results[name]["cpu_per_log_s"] - base
    ratio = {
        k: results["rust"][k] / results["python"][k]
        for k in results["rust"]
        if k in results["python"] and results["python"][k] and k not in ("log_s", "flushes")
    }
    if args.json:
        print(json.dumps({"results": results, "rust_over_python": ratio}, indent=2))
        return
    print(f"{args.seconds:.0f} s of 1 kHz log per writer, flush every {fi * 1e3:.0f} ms")
    rows = [
        ("process CPU per log second (% of one core)", "cpu_per_log_s", 100.0, "{:.1f} %"),
        ("  less the producer's own (baseline)", "cpu_less_baseline_per_log_s", 100.0, "{:.1f} %"),
        ("writer thread CPU (% of one core)", "writer_thread_cpu_per_log_s", 100.0, "{:.1f} %"),
        ("mean flush (chunk close + write)", "mean_flush_ms", 1.0, "{:.3f} ms"),
        ("longest flush", "longest_flush_ms", 1.0, "{:.2f} ms"),
        ("producer lateness p99", "producer_late_p99_us", 1.0, "{:.0f} µs"),
        ("producer lateness max", "producer_late_max_us", 1.0, "{:.0f} µs"),
        ("peak RSS growth", "rss_peak_growth_mib", 1.0, "{:.1f} MiB"),
        ("close (finish the file)", "close_ms", 1.0, "{:.1f} ms"),
        ("file size", "file_mib", 1.0, "{:.2f} MiB"),
        ("records dropped", "dropped", 1.0, "{:.0f}"),
    ]
    print(f"{'':46} {'baseline':>10} {'python':>10} {'rust':>10} {'rust/python':>12}")
    for label, key, scale, fmt in rows:
        cells = [
            fmt.format(results[w][key] * scale) if key in results[w] else "-"
            for w in ("baseline", "python", "rust")
        ]
        r = f"{ratio[key]:.2f}" if key in ratio else "-"
        print(f"{label:46} {cells[0]:>10} {cells[1]:>10} {cells[2]:>10} {r:>12}")


if __name__ == "__main__":
    main()
