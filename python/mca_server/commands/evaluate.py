"""``mca evaluate``: drives x algorithms x configs -> a metrics table (CSV / JSON)."""

from __future__ import annotations

import argparse
import time

from mca_server import config
from mca_server.drives import library, scenarios
from mca_server.fidelity import evaluate, tuned_washout

HELP = "objective cueing metrics of drives x algorithms x configs (CSV/JSON table)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("drives", nargs="*", metavar="DRIVE",
                        help="built-in drive names, library drives (set:kind) or sets "
                        "(@tune, @test, @builtin), drive .csv or server .mcap files "
                        f"(default: all built-in: {', '.join(scenarios.NAMES)})")  # fmt: skip
    parser.add_argument(
        "--config",
        action="append",
        metavar="C.toml",
        help="config TOML; repeat for several (default: the packaged default)",
    )
    parser.add_argument("--algorithm", action="append", choices=evaluate.ALGORITHMS,
                        help="repeat for several (default: "
                        f"{', '.join(evaluate.DEFAULT_ALGORITHMS)})")  # fmt: skip
    parser.add_argument("--bound", action="store_true",
                        help="add rmse_sf_bound: the least rmse_sf any algorithm could "
                        "reach within the config's limits (a QP per drive, cue_bound)")  # fmt: skip
    parser.add_argument("--tuned-washout", metavar="W.toml",
                        help="parameters of washout_tuned (default: the packaged file made "
                        "by `mca tune --washout`)")  # fmt: skip
    parser.add_argument("--csv", metavar="OUT.csv", help="write every metric as CSV")
    parser.add_argument("--json", metavar="OUT.json", help="write every metric as JSON")
    parser.add_argument(
        "--jobs", type=int, default=0, help="worker processes (default: one per core)"
    )


def run(args: argparse.Namespace) -> int:
    configs = [(p, config.load(p)) for p in args.config] if args.config else [
        ("default", config.default())
    ]  # fmt: skip
    drives = library.expand(args.drives or ["@builtin"])
    algorithms = args.algorithm or list(evaluate.DEFAULT_ALGORITHMS)
    washout = tuned_washout.load(args.tuned_washout) if args.tuned_washout else None
    jobs = evaluate.make_jobs(configs, drives, algorithms, washout)
    t0 = time.perf_counter()
    rows = evaluate.run_jobs(jobs, workers=args.jobs or None)
    if args.bound:
        evaluate.add_bounds(rows, jobs, workers=args.jobs or None)
    elapsed = time.perf_counter() - t0
    print(evaluate.format_table(rows))
    print(f"{len(jobs)} jobs on {args.jobs or evaluate.default_workers()} workers in "
          f"{elapsed:.1f} s")  # fmt: skip
    if args.csv:
        evaluate.write_csv(args.csv, rows)
    if args.json:
        evaluate.write_json(args.json, rows)
    return 0
