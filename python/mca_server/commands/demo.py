"""``mca demo [--out DIR]``: a simulated drive cued over Zenoh, logged, audited, plotted."""

from __future__ import annotations

import argparse

from mca_server.service.demo import print_summary, run_demo

HELP = "one command: server + simulated double lane change over Zenoh, MCAP log, audit, plot"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="out/demo", help="output directory (out/demo)")
    parser.add_argument(
        "--config",
        help="config TOML (default: the built-in default), e.g. examples/hexapod.toml: "
        "a hexapod's actuators are published, logged and checked too",
    )
    parser.add_argument("--table", help="its table (default: the cached build of the config)")


def run(args: argparse.Namespace) -> int:
    summary = run_demo(args.out, config_path=args.config, table=args.table)
    print_summary(summary)
    ok = summary["limit_violations"] == 0 and summary["commands_finite"]
    ok = ok and summary.get("actuators", {}).get("violations", 0) == 0
    return 0 if ok else 1
