"""``mca sim SCENARIO [--rate HZ]``: publish a manoeuvre (or a CSV drive) as vehicle motion."""

from __future__ import annotations

import argparse
import time

import zenoh

from mca_server import config as config_mod
from mca_server.drives import scenarios
from mca_server.service.sim import load_drive, publish_drive
from mca_server.service.zenoh_config import DEFAULT_ENDPOINT, client_config
from mca_server.wire.keys import RigKeys

HELP = "publish a built-in manoeuvre or a CSV drive as vehicle motion over Zenoh"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", help=f"one of {', '.join(scenarios.NAMES)}, or a .csv file")
    parser.add_argument("--rate", type=float, default=1000.0, help="sample rate, Hz (1000)")
    parser.add_argument("--config", help="config TOML: prefix and rig names (default config)")
    parser.add_argument("--connect", default=DEFAULT_ENDPOINT, help="zenoh endpoint of the server")
    parser.add_argument("--zenoh-config", help="zenoh JSON5 file for this client (TLS, auth...)")
    parser.add_argument("--first-seq", type=int, default=0,
                        help="first sequence number (default: from the clock, so a rerun "
                        "is never 'older' than the previous one)")  # fmt: skip
    parser.add_argument("--hold", type=float, default=0.0, help="keep sending the last sample, s")
    parser.add_argument("--realtime-priority", type=int, default=0,
                        help="SCHED_FIFO priority of the sending thread (0 = off)")  # fmt: skip
    parser.add_argument("--wait", type=float, default=0.5, help="wait before sending, s")


def run(args: argparse.Namespace) -> int:
    cfg = config_mod.resolve(args.config)
    keys = RigKeys(cfg.service.prefix, cfg.service.rig)
    drive = load_drive(args.scenario, args.rate)
    first_seq = args.first_seq or time.time_ns() // 1000  # microseconds: always increasing
    session = zenoh.open(client_config(args.connect, args.zenoh_config))
    try:
        time.sleep(args.wait)
        res = publish_drive(session, keys, drive, rate_hz=args.rate, first_seq=first_seq,
                            hold_s=args.hold, realtime_priority=args.realtime_priority)  # fmt: skip
    finally:
        session.close()  # type: ignore[no-untyped-call]
    print(f"mca sim: {res.sent} samples on {keys.vehicle_motion} in {res.duration_s:.2f} s "
          f"(seq {res.first_seq}..{res.last_seq}, "
          f"worst send lateness {res.max_late_us:.0f} us)")  # fmt: skip
    return 0
