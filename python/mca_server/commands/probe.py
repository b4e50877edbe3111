"""``mca probe [DRIVE]``: measure a running ``mca serve`` from outside, as simulator and platform.

Publishes the drive at ``--rate-hz``, subscribes to the commands, engages, parks, and prints
the latency from its send to the first command that used the sample (one clock), its split,
unrequested parks, command spacing, sender pauses and the server's CPU
(``mca_server.service.probe_report``). ``--log`` names the server's MCAP log for the split and the
tick lateness (read after the run; the part flushed so far is enough).
"""

from __future__ import annotations

import argparse
import json
import time

import zenoh

from mca_server import config as config_mod
from mca_server.drives import scenarios
from mca_server.service import probe_report
from mca_server.service.probe import ProbeOptions, run_probe
from mca_server.service.sim import load_drive
from mca_server.service.zenoh_config import DEFAULT_ENDPOINT, client_config
from mca_server.wire.keys import RigKeys

HELP = "measure a running server from outside: latency, its split, parks, CPU (one clock)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "drive",
        nargs="?",
        default="double_lane_change",
        help=f"one of {', '.join(scenarios.NAMES)}, or a .csv/.mcap drive (double_lane_change)",
    )
    parser.add_argument("--rate-hz", type=float, default=1000.0, help="send rate, Hz (1000)")
    parser.add_argument("--config", help="config TOML: prefix and rig names (default config)")
    parser.add_argument("--connect", default=DEFAULT_ENDPOINT, help="zenoh endpoint of the server")
    parser.add_argument("--zenoh-config", help="zenoh JSON5 file for this client (TLS, auth...)")
    parser.add_argument(
        "--pid", type=int, help="server process id (default: from its config reply)"
    )
    parser.add_argument("--log", help="the server's MCAP log: split and tick lateness from it")
    parser.add_argument(
        "--idle-s",
        type=float,
        default=2.0,
        help="seconds of idle server before the drive (its idle CPU), 2",
    )
    parser.add_argument(
        "--lead-s",
        type=float,
        default=None,
        help="first sample held before the drive, s (engage ramp + 0.5)",
    )
    parser.add_argument("--tail-s", type=float, default=0.3, help="last sample held, s (0.3)")
    parser.add_argument(
        "--realtime-priority",
        type=int,
        default=0,
        help="SCHED_FIFO priority of the sending thread (0 = off; best effort)",
    )
    parser.add_argument("--first-seq", type=int, default=0, help="first seq (default: clock µs)")
    parser.add_argument(
        "--pause-ms",
        type=float,
        default=0.0,
        help="stop sending this long once (a host stall of the simulator)",
    )
    parser.add_argument(
        "--pause-at-s",
        type=float,
        default=None,
        help="when the pause starts, s after the first sample",
    )
    parser.add_argument(
        "--re-engage", action="store_true", help="engage again after an unrequested park (counted)"
    )
    parser.add_argument("--record", help="write the raw record here (.npz, probe_report reads it)")
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")


def run(args: argparse.Namespace) -> int:
    cfg = config_mod.resolve(args.config)
    keys = RigKeys(cfg.service.prefix, cfg.service.rig)
    drive = load_drive(args.drive, args.rate_hz)
    opts = ProbeOptions(
        rate_hz=args.rate_hz,
        idle_s=args.idle_s,
        lead_s=args.lead_s,
        tail_s=args.tail_s,
        realtime_priority=args.realtime_priority,
        pause_at_s=args.pause_at_s,
        pause_ms=args.pause_ms,
        re_engage=args.re_engage,
        first_seq=args.first_seq,
        pid=args.pid,
    )
    session = zenoh.open(client_config(args.connect, args.zenoh_config))
    try:
        record = run_probe(
            session, keys, drive, opts, label=args.drive, say=None if args.json else print
        )
    finally:
        session.close()  # type: ignore[no-untyped-call]
    if args.record:
        record.save(args.record)
    if args.log:
        time.sleep(2 * cfg.service.flush_interval_s)  # the server's recorder flushes the rest
    summary = probe_report.summarise(record, args.log)
    if args.json:
        print(json.dumps(summary, indent=1))
    else:
        print("\n".join(probe_report.text(summary)))
    return 0 if summary["unrequested_parks"] == 0 and summary["latency_samples"] > 0 else 1
