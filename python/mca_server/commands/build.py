"""``mca build [CONFIG.toml] -o TABLE.mcat``: build, verify and write a config's region table."""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from mca_server import config
from mca_server.errors import BuildError
from mca_server.files import check_output
from mca_server.kinematics import hexapod
from mca_server.offline.build_estimate import long_build_warning
from mca_server.offline.table_builder import build_to_file, table_axes
from mca_server.table.axis import AxisTable
from mca_server.table.check import tree_stats

HELP = "build and verify the explicit-MPC region table of a config (one .mcat, all axes)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "config", nargs="?", help="config TOML (default: the packaged default config)"
    )
    parser.add_argument(
        "-o", "--output", help="table file to write (default: <config name>.mcat here)"
    )
    parser.add_argument(
        "--verify-points",
        type=_positive_int,
        default=10_000,
        metavar="N",
        help="random parameters at which the law is checked against Clarabel (default 10000)",
    )
    parser.add_argument(
        "--workers",
        type=_positive_int,
        default=min(2, os.cpu_count() or 1),
        metavar="N",
        help="processes (default: 2 if the machine has 2 cores): a helper computes region "
        "facets during the mp-QP and the verification's solves run during the tree; "
        "1 = everything in this process (same table either way)",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress, no statistics")


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def run(args: argparse.Namespace) -> int:
    cfg = config.resolve(args.config)
    name = Path(args.config).stem if args.config else "default"
    output = Path(args.output) if args.output else Path(f"{name}.mcat")
    check_output(output, "table", BuildError)  # before the work, not after it
    hexapod.check(cfg)  # a hexapod's box must keep every actuator in its stroke
    axes = table_axes(cfg)

    def say(text: str) -> None:
        if not args.quiet:
            print(text, flush=True)

    say(f"config {cfg.source} ({cfg.hash[:12]}): table axes {', '.join(axes) or 'none'}")
    warning = long_build_warning(cfg)
    if warning:
        print(f"mca build: {warning}", file=sys.stderr, flush=True)
    t0 = time.perf_counter()
    build_to_file(
        cfg,
        output,
        progress=not args.quiet,
        verify_points=args.verify_points,
        verify_workers=args.workers,
        on_axis=lambda t, s: say(_stats(t, s)),
    )
    size = output.stat().st_size
    say(f"wrote {output} ({size} bytes, {len(axes)} axes) in {time.perf_counter() - t0:.2f} s")
    return 0


def _stats(table: AxisTable, seconds: float) -> str:
    depth, max_tests = tree_stats(table)
    ex = table.extra
    verified = "passed"  # build_axis raises BuildError otherwise
    if "verify_points" in ex:
        verified += (
            f" ({ex['verify_points']} points, {ex.get('verify_feasible', '?')} feasible, "
            f"max error {float(ex.get('verify_max_error', float('nan'))):.1e})"
        )
    return (
        f"  {table.name:<6} {table.model}: {table.n_regions} regions, "
        f"{int(table.facets.shape[0])} facets, tree depth {depth}, "
        f"max tests {max_tests}, built in {seconds:.2f} s, "
        f"verification {verified}"
    )
