"""``mca tune``: sweep config keys over the drives, print the Pareto front (fidelity vs
workspace use). Builds and evaluations are pure jobs on every core
(``mca_server.fidelity.tuning``)."""

from __future__ import annotations

import argparse
import time

from mca_server.drives import scenarios
from mca_server.fidelity import evaluate, tuning

HELP = "sweep braking time / weights over the drives; Pareto front of fidelity vs workspace"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "drives",
        nargs="*",
        metavar="DRIVE",
        help=f"drives (default: all built-in: {', '.join(scenarios.NAMES)})",
    )
    parser.add_argument("--config", metavar="C.toml", help="base config (default: packaged)")
    parser.add_argument("--grid", action="append", metavar="KEY=V1,V2,...",
                        help="a swept key (TOML path, units of the file); 'cueing.xy.' sets "
                        "surge and sway together; repeat for a grid (default: "
                        + "; ".join(f"{k}={','.join(map(str, v))}"
                                    for k, v in tuning.DEFAULT_GRID.items()) + ")")  # fmt: skip
    parser.add_argument("--csv", metavar="OUT.csv", help="write every point as CSV")
    parser.add_argument("--jobs", type=int, default=0, help="worker processes (default: cores)")


def run(args: argparse.Namespace) -> int:
    grid = tuning.parse_grid(args.grid) if args.grid else tuning.DEFAULT_GRID
    drives = [scenarios.load(d) for d in (args.drives or scenarios.NAMES)]
    t0 = time.perf_counter()
    points = tuning.sweep(args.config, grid, drives, workers=args.jobs or None)
    elapsed = time.perf_counter() - t0
    print(tuning.format_points(points))
    print(f"{len(points)} configs x {len(drives)} drives in {elapsed:.1f} s "
          f"on {args.jobs or evaluate.default_workers()} workers; * = Pareto front")  # fmt: skip
    if args.csv:
        evaluate.write_csv(args.csv, [p.row() for p in points])
    return 0
