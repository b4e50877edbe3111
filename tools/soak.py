"""Soak benchmark of the server: N minutes at 1 kHz, figures from the MCAP log.

    python tools/soak.py [--minutes 10] [--realtime-priority 0] [--out out/soak]

Starts ``mca serve`` as its own process (default config, cached default table) and
``mca probe`` as another, simulator and platform at once: it publishes the built-in drives
back to back at 1 kHz over Zenoh on loopback, engages, parks, and stamps every send and
every command received with one clock (the outside view). Like an operator, it engages
again whenever the server parked on its own, and counts those parks. Then the server stops
and ``mca replay`` audits its log (the inside view); both views are printed.

Baseline in the same run: before the soak, ``cyclictest`` (Debian ``rt-tests``, the
reference wake-up latency test: SCHED_FIFO 80, memory locked, 1 ms absolute timer) measures
what this machine itself allows for ``--baseline-s`` seconds; its wake-ups later than 2 ms
are the floor under the server's late ticks.
Prints: late ticks (> 2 ms) and the worst lateness, input→command latency p50/p99/p99.9/max
from the MCAP (server receive → publish), the probe's latency (its send → its receipt of
the first command that used the sample) with its split, unrequested parks and the server's
CPU, lost samples, the server's RSS after warm-up and at the end, the log size and the
audit time. Exit code 1 if a target is missed: no tick later than 2 ms, latency p99 <= 1 ms
(inside), p50 <= 250 us, p99 <= 1.5 ms, p99.9 <= 5 ms (outside), no unrequested park,
0 lost samples, RSS growth < 1 MB after warm-up, audit <= 10 s (for a 10-minute log).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from mca_server import config
from mca_server.drives import scenarios
from mca_server.log.replay import replay
from mca_server.service import probe_report
from mca_server.service.probe import ProbeRecord
from mca_server.service.table_choice import cached_table_for


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _rss_kb(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    return 0


def _machine_floor(seconds: float) -> dict[str, object]:
    """cyclictest's wake-up latencies on this machine (or why there are none)."""
    exe = shutil.which("cyclictest")
    if exe is None or seconds <= 0:
        return {"cyclictest": "not run" if exe else "not installed (apt install rt-tests)"}
    cmd = [exe, "-m", "-p", "80", "-i", "1000", "-D", f"{int(seconds)}", "-q", "-h", "100000"]
    out = subprocess.run(cmd, capture_output=True, text=True, check=False).stdout
    hist = {}
    for line in out.splitlines():
        parts = line.split()
        if len(parts) == 2 and parts[0].isdigit():
            hist[int(parts[0])] = int(parts[1])
    total = sum(hist.values())
    if not total:
        return {"cyclictest": f"no histogram (needs root?): {' '.join(cmd)}"}
    late = {k: v for k, v in hist.items() if v}

    def over(us: int) -> int:
        return sum(v for k, v in hist.items() if k > us)

    return {
        "cyclictest_s": seconds,
        "cyclictest_wakeups": total,
        "cyclictest_max_us": max(late),
        "cyclictest_p99_us": next(k for k in sorted(late) if over(k) <= 0.01 * total),
        "cyclictest_over_1ms": over(1000),
        "cyclictest_over_2ms": over(2000),
    }


def _drive(minutes: float) -> np.ndarray:
    parts, t0 = [], 0.0
    names = [n for n in scenarios.NAMES]
    i = 0
    while t0 < minutes * 60.0:
        d = scenarios.drive(names[i % len(names)]).copy()
        d[:, 0] += t0 - d[0, 0]
        parts.append(d[:-1])
        t0 = d[-1, 0]
        i += 1
    drive = np.vstack(parts)
    return drive[drive[:, 0] < minutes * 60.0]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--realtime-priority", type=int, default=0,
                    help="SCHED_FIFO priority of the server (0 = off; needs root)")  # fmt: skip
    ap.add_argument("--out", default="out/soak")
    # the server's RSS settles within ~30 s (table, zenoh and recorder buffers touched);
    # growth is judged after this warm-up (docs/service.md §6)
    ap.add_argument("--warmup-s", type=float, default=30.0)
    ap.add_argument("--baseline-s", type=float, default=60.0,
                    help="seconds of cyclictest before the soak (0 = skip)")  # fmt: skip
    ap.add_argument("--config", help="base config TOML (default: the built-in default)")
    ap.add_argument("--table", help="its table (default: the cached build of the config)")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rig = f"soak{os.getpid()}"
    base = Path(args.config).read_text() if args.config else config.default_text()
    cfg_text = base + f'\n[service]\nrig = "{rig}"\nlog_dir = "{out}"\n'
    cfg_text += f"\n[engine]\nrealtime_priority = {args.realtime_priority}\n"
    cfg_path = out / "soak.toml"
    cfg_path.write_text(cfg_text)
    cfg = config.load(cfg_path)
    table = Path(args.table) if args.table else cached_table_for(cfg)
    log = out / "soak.mcap"
    ep = f"tcp/127.0.0.1:{_free_port()}"
    ready = out / "ready.json"
    ready.unlink(missing_ok=True)
    drive = _drive(args.minutes)
    floor = _machine_floor(args.baseline_s)
    print("machine floor:", floor, flush=True)
    print(f"soak: {args.minutes} min, {len(drive)} samples at 1 kHz, table {table}", flush=True)
    server = subprocess.Popen(
        [sys.executable, "-m", "mca_server", "serve", "--config", str(cfg_path), "--table",
         str(table), "--log", str(log), "--listen", ep, "--ready-file", str(ready)]
    )  # fmt: skip
    while not ready.exists():
        if server.poll() is not None:
            return 2
        time.sleep(0.05)
    drive_csv = out / "soak_drive.csv"
    scenarios.save_csv(drive_csv, drive)
    record_path = out / "probe.npz"
    record_path.unlink(missing_ok=True)
    # The simulator and the platform: `mca probe` in a process of its own. Like an operator,
    # it engages again whenever the server parked on its own, and counts those parks.
    probe = subprocess.Popen(
        [sys.executable, "-m", "mca_server", "probe", str(drive_csv), "--config", str(cfg_path),
         "--connect", ep, "--first-seq", "1", "--re-engage", "--record", str(record_path),
         "--realtime-priority", str(max(0, args.realtime_priority - 10)), "--json"],
        stdout=subprocess.DEVNULL,
    )  # fmt: skip
    t_start = time.monotonic()
    rss: list[tuple[float, int]] = []
    next_rss = 0.0
    while probe.poll() is None:
        now = time.monotonic()
        if now - t_start >= next_rss:
            rss.append((now - t_start, _rss_kb(server.pid)))
            next_rss += 5.0
        time.sleep(0.2)
    rss.append((time.monotonic() - t_start, _rss_kb(server.pid)))
    server.send_signal(signal.SIGTERM)
    server.wait(timeout=30)
    if not record_path.exists():
        print(f"the probe failed (exit {probe.returncode})")
        return 2
    t0 = time.perf_counter()
    rep = replay(log)
    audit_s = time.perf_counter() - t0
    after = [kb for ts, kb in rss if ts >= args.warmup_s] or [rss[-1][1]]
    growth_kb = after[-1] - after[0]
    lat = rep["latency_us"]
    outside = probe_report.summarise(ProbeRecord.load(record_path), log)
    o_lat = outside["latency_us"]
    figures = {
        "minutes": args.minutes,
        "ticks": rep["ticks"],
        "late_ticks_over_2ms": rep["late_ticks"],
        "max_lateness_us": rep["max_lateness_us"],
        "latency_us": lat,
        "period_jitter_us": rep["period_jitter_us"],
        "lost_samples": rep["lost_samples"],
        "rejected_samples": rep["rejected_samples"],
        "command_seq_gaps": rep["command_seq_gaps"],
        "limit_violations": rep["limit_violations"],
        "deterministic": rep["deterministic"],
        "rss_kb_after_warmup": after[0],
        "rss_kb_end": after[-1],
        "rss_growth_kb": growth_kb,
        "rss_kb_per_minute": [kb for ts, kb in rss if int(ts) % 60 < 5],
        "log_mb": round(log.stat().st_size / 1e6, 1),
        "audit_s": rep["audit_time_s"],
        "determinism_s": rep["determinism_time_s"],
        "replay_total_s": round(audit_s, 2),
        "outside": outside,
        "machine_floor": floor,
    }
    print(json.dumps(figures, indent=1))
    print("\n".join(probe_report.text(outside)))
    print(f"inside view (the log's audit), server receive -> publish, us: {lat}")
    targets = {
        "no tick later than 2 ms": rep["late_ticks"] == 0,
        "latency p99 <= 1 ms (inside view)": lat["p99"] is not None and lat["p99"] <= 1000.0,
        "outside view p50 <= 250 us, p99 <= 1.5 ms, p99.9 <= 5 ms": o_lat["p50"] is not None
        and o_lat["p50"] <= 250.0
        and o_lat["p99"] <= 1500.0
        and o_lat["p999"] <= 5000.0,
        "no unrequested park": outside["unrequested_parks"] == 0,
        "0 lost samples": rep["lost_samples"] == 0,
        "RSS growth < 1 MB after warm-up": growth_kb < 1024,
        "audit <= 10 s per 10 min": rep["audit_time_s"] <= 10.0 * max(args.minutes, 1e-9) / 10.0,
        "audit + determinism <= 10 s per 10 min": audit_s <= 10.0 * max(args.minutes, 1e-9) / 10.0,
    }
    for name, ok in targets.items():
        print(f"  {'PASS' if ok else 'MISS'}  {name}")
    return 0 if all(targets.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
