"""The outside view of the server on this machine: ``mca probe`` runs against one ``mca serve``.

    python tools/probe_bench.py [--runs 3] [--drive double_lane_change] [--out out/probe]
                                [--engine early_start_us=0] [--service KEY=VALUE]

Starts ``mca serve`` (default config as a new user runs it, its cached table) on a free
loopback port, then runs ``mca probe --json --log`` as a process of its own, ``--runs``
times in each condition below. ``--server-python PY`` runs the server with another
interpreter, i.e. another install of mca (the baseline, measured in the same run
with the same probe).

- ``quiet``: nothing else started by this tool;
- ``busy``: one busy process beside it (``python -c 'while 1: pass'``, ended after the run);
- ``100hz``: the sender at 100 Hz (quiet);
- ``pause40`` (not in the default list): the sender stops for 40 ms once, mid-drive.

Prints one line per run (latency p50/p99/p99.9/max, the slowest 1 %'s split, unrequested
parks, late ticks, the sender's longest gap, server CPU running/idle, the load average) and
the time from SIGINT to the server's exit; every summary goes to OUT/bench.json.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from mca_server import config
from mca_server.service.table_choice import cached_table_for


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _line(name: str, s: dict[str, Any], load: float) -> str:
    lat, sp = s["latency_us"], s["split"]["slowest_1pct_mean_us"]
    t = s.get("tick_lateness_log", {})
    cpu = s["server_cpu"]
    ms = "/".join(f"{lat[k] / 1e3:.2f}" for k in ("p50", "p99", "p999", "max"))
    split = "/".join("-" if v is None else f"{v / 1e3:.1f}" for v in sp.values())
    return (
        f"{name:7s} load {load:4.1f}  latency ms {ms:26s} slowest 1 % split ms {split:14s} "
        f"parks {s['unrequested_parks']}  late ticks {t.get('late_over_period_pct')} % "
        f"(>2 ms {t.get('late_over_2ms')})  max send gap {s['sender']['gap_ms']['max']} ms  "
        f"CPU {cpu.get('running_pct_of_one_core')}/{cpu.get('idle_pct_of_one_core')} %"
    )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--drive", default="double_lane_change")
    ap.add_argument("--conditions", default="quiet,busy,100hz")
    ap.add_argument("--out", default="out/probe")
    ap.add_argument("--idle-s", type=float, default=2.0, help="the probe's idle window, s")
    ap.add_argument("--server-python", help="interpreter of the server (default: this one)")
    ap.add_argument(
        "--engine",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="an [engine] key of the server's config, e.g. early_start_us=0 (repeatable)",
    )
    ap.add_argument(
        "--service",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a [service] key, e.g. rest_command_rate_hz=1000 (every tick at rest; repeatable)",
    )
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rig = f"bench{os.getpid()}"
    cfg_path = out / "bench.toml"
    engine, service = ("".join(f"{k} = {v}\n" for k, v in (kv.split("=", 1) for kv in kvs))
                       for kvs in (args.engine, args.service))  # fmt: skip
    text = config.default_text() + f'\n[service]\nrig = "{rig}"\n{service}'
    cfg_path.write_text(text + (f"\n[engine]\n{engine}" if engine else ""))
    cfg = config.load(cfg_path)
    # another interpreter's server picks its own cached table (its defaults may differ)
    table = [] if args.server_python else ["--table", str(cached_table_for(cfg))]
    ep = f"tcp/127.0.0.1:{_free_port()}"
    log, ready = out / "bench.mcap", out / "ready.json"
    ready.unlink(missing_ok=True)
    serve = ["serve", "--config", str(cfg_path), *table, "--log", str(log), "--listen", ep]
    server = subprocess.Popen(
        [
            args.server_python or sys.executable,
            "-m",
            "mca_server",
            *serve,
            "--ready-file",
            str(ready),
        ],
        stdout=subprocess.DEVNULL,
    )
    while not ready.exists():
        if server.poll() is not None:
            return 2
        time.sleep(0.05)
    results: dict[str, list[dict[str, Any]]] = {}
    try:
        for cond in args.conditions.split(","):
            for _ in range(args.runs):
                busy = None
                if cond == "busy":
                    busy = subprocess.Popen([sys.executable, "-c", "while 1: pass"])
                try:
                    rate_hz = 100.0 if cond == "100hz" else 1000.0
                    extra = ["--pause-ms", "40"] if cond == "pause40" else []
                    extra += ["--idle-s", f"{args.idle_s:g}"]
                    s = _probe(ep, log, args.drive, rate_hz, cfg_path, server.pid, extra)
                finally:
                    if busy is not None:
                        busy.kill()
                        busy.wait()
                s["load_average_1min"] = os.getloadavg()[0]
                results.setdefault(cond, []).append(s)
                print(_line(cond, s, s["load_average_1min"]), flush=True)
    finally:
        t0 = time.monotonic()
        server.send_signal(signal.SIGINT)
        server.wait(timeout=60)
        exit_s = time.monotonic() - t0
    print(f"SIGINT -> server exit: {exit_s:.2f} s (exit code {server.returncode})")
    (out / "bench.json").write_text(json.dumps({"runs": results, "sigint_exit_s": exit_s}))
    return 0


def _probe(
    ep: str, log: Path, drive: str, rate_hz: float, cfg_path: Path, pid: int, extra: list[str]
) -> dict[str, Any]:
    args = ["probe", drive, "--connect", ep, "--log", str(log), "--rate-hz", f"{rate_hz:g}"]
    args += ["--config", str(cfg_path), "--pid", str(pid), "--json", *extra]
    cmd = [sys.executable, "-m", "mca_server", *args]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=300, check=False)
    if not out.stdout.strip():
        raise SystemExit(f"probe failed ({out.returncode}): {out.stderr[-2000:]}")
    return dict(json.loads(out.stdout))


if __name__ == "__main__":
    sys.exit(main())
