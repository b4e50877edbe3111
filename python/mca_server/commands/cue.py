"""``mca cue [--config C.toml] INPUT.csv -o OUTPUT.csv``: offline cueing of a recorded drive."""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from mca_server import config
from mca_server.errors import InputError
from mca_server.files import check_output
from mca_server.kinematics import hexapod
from mca_server.online.cue import (
    ALGORITHMS,
    COMMAND_COLUMNS,
    TICK_RATE_HZ,
    cue_counted,
    read_vehicle_csv,
    rejections,
    write_command_csv,
)

HELP = "cue a vehicle drive CSV (t,ax,ay,az,p,q,r at any rate) into 1 kHz platform commands"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("input", metavar="INPUT.csv", help="vehicle drive: header t,ax,ay,az,p,q,r")
    parser.add_argument(
        "-o",
        "--output",
        required=True,
        metavar="OUTPUT.csv",
        help=f"commands at 1 kHz: {','.join(COMMAND_COLUMNS)} (with a hexapod also "
        "l1..l6 in m, l1_rate..l6_rate in m/s)",
    )
    parser.add_argument(
        "--config", metavar="C.toml", help="config TOML (default: the packaged default config)"
    )
    parser.add_argument(
        "--table",
        metavar="T.mcat",
        help="table built from the config (default: cached, built on first use)",
    )
    parser.add_argument(
        "--algorithm",
        choices=ALGORITHMS,
        default="mpc",
        help="explicit MPC (default) or the classical washout baseline",
    )
    parser.add_argument("--quiet", action="store_true", help="print nothing on success")


def run(args: argparse.Namespace) -> int:
    check_output(args.output, "output", InputError)  # before the work, not after it
    vehicle = read_vehicle_csv(args.input)
    t0 = time.perf_counter()
    cfg = config.resolve(args.config)
    try:
        result = cue_counted(cfg, vehicle, algorithm=args.algorithm, table=args.table)
    except InputError as exc:  # about the drive: name its file
        raise InputError(f"{args.input}: {exc}") from None
    commands = result.commands
    elapsed_s = time.perf_counter() - t0
    if result.rejected:
        print(
            f"mca cue: warning: {args.input}: {rejections(result.counters, vehicle.shape[0])}; "
            "the last accepted sample was held",
            file=sys.stderr,
        )
    if cfg.hexapod is None:
        write_command_csv(args.output, commands)
    else:  # a hexapod: its actuator lengths and rates beside the pose
        lengths, rates = hexapod.actuators(cfg, commands)
        rows = np.column_stack([commands, lengths, rates])
        write_command_csv(args.output, rows, COMMAND_COLUMNS + hexapod.ACTUATOR_COLUMNS)
    if not args.quiet:
        print(
            f"{args.input}: {vehicle.shape[0]} samples -> {commands.shape[0]} commands at "
            f"{TICK_RATE_HZ:g} Hz ({args.algorithm}, {elapsed_s:.2f} s) -> {args.output}"
        )
    return 0
