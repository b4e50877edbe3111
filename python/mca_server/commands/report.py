"""``mca report --config C.toml DRIVE.csv|DRIVE.mcap|SCENARIO ... --out DIR`` (contract)."""

from __future__ import annotations

import argparse

from mca_server import config
from mca_server.drives import scenarios
from mca_server.fidelity import evaluate, report

HELP = "HTML report (plots, OMCT Bode, metrics with baselines) of one or more drives"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("drives", nargs="+", metavar="DRIVE",
                        help="drive .csv, server .mcap, a built-in name "
                        f"({', '.join(scenarios.NAMES)}), a library drive (set:kind) or "
                        "set (@tune, @test, @builtin)")  # fmt: skip
    parser.add_argument("--config", metavar="C.toml", help="config (default: packaged default)")
    parser.add_argument("--out", required=True, metavar="DIR", help="output directory")
    parser.add_argument("--algorithm", action="append", choices=evaluate.ALGORITHMS,
                        help="algorithms to compare (default: "
                        f"{', '.join(evaluate.DEFAULT_ALGORITHMS)})")  # fmt: skip
    parser.add_argument("--no-omct", action="store_true", help="skip the OMCT")
    parser.add_argument("--jobs", type=int, default=0, help="worker processes (default: cores)")


def run(args: argparse.Namespace) -> int:
    cfg = config.load(args.config) if args.config else config.default()
    rep = report.build(
        cfg,
        args.drives,
        args.out,
        algorithms=args.algorithm or evaluate.DEFAULT_ALGORITHMS,
        with_omct=not args.no_omct,
        workers=args.jobs or None,
    )
    print(f"{rep.html_path} ({len(rep.drives)} drives, {rep.elapsed_s:.1f} s)")
    return 0
