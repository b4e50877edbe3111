"""``mca tune``: sweep config keys over the drives, print the Pareto front (fidelity vs
workspace use); ``mca tune --washout``: tune the classical washout on the drives and write
its parameters (``mca_server.fidelity.washout_tuning``). Builds and evaluations are pure
jobs on every core."""

from __future__ import annotations

import argparse
import time

from mca_server import config
from mca_server.drives import library, scenarios
from mca_server.fidelity import evaluate, tuned_washout, tuning, washout_tuning

HELP = "sweep MPC keys (Pareto front of fidelity vs workspace), or tune the washout (--washout)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("drives", nargs="*", metavar="DRIVE",
                        help="drives: built-in names, library drives (set:kind), sets (@tune, "
                        "@test, @builtin) or files (default: all built-in: "
                        f"{', '.join(scenarios.NAMES)}; --washout: @tune)")  # fmt: skip
    parser.add_argument("--config", metavar="C.toml", help="base config (default: packaged)")
    parser.add_argument("--grid", action="append", metavar="KEY=V1,V2,...",
                        help="a swept key (TOML path, units of the file); 'cueing.xy.' sets "
                        "surge and sway together; repeat for a grid (default: "
                        + "; ".join(f"{k}={','.join(map(str, v))}"
                                    for k, v in tuning.DEFAULT_GRID.items()) + ")")  # fmt: skip
    parser.add_argument("--washout", action="store_true",
                        help="tune the washout.<axis> keys (Table 1 structure) for least mean "
                        "RMSE over the drives instead of sweeping a grid")  # fmt: skip
    parser.add_argument("--out", metavar="W.toml",
                        help="--washout: write the tuned parameters here (the packaged file "
                        f"is python/mca_server/{tuned_washout.PACKAGED})")  # fmt: skip
    parser.add_argument(
        "--rounds",
        type=int,
        default=150,
        help="--washout: at most this many search rounds (default: 150)",
    )
    parser.add_argument("--seed", type=int, default=0, help="--washout: search seed")
    parser.add_argument("--csv", metavar="OUT.csv", help="write every point as CSV")
    parser.add_argument("--jobs", type=int, default=0, help="worker processes (default: cores)")


def run(args: argparse.Namespace) -> int:
    if args.washout:
        return run_washout(args)
    grid = tuning.parse_grid(args.grid) if args.grid else tuning.DEFAULT_GRID
    drives = library.expand(args.drives or ["@builtin"])
    t0 = time.perf_counter()
    points = tuning.sweep(args.config, grid, drives, workers=args.jobs or None)
    elapsed = time.perf_counter() - t0
    print(tuning.format_points(points))
    print(f"{len(points)} configs x {len(drives)} drives in {elapsed:.1f} s "
          f"on {args.jobs or evaluate.default_workers()} workers; * = Pareto front")  # fmt: skip
    if args.csv:
        evaluate.write_csv(args.csv, [p.row() for p in points])
    return 0


def run_washout(args: argparse.Namespace) -> int:
    cfg = config.load(args.config) if args.config else config.default()
    sources = args.drives or ["@tune"]
    drives = library.expand(sources)
    t0 = time.perf_counter()
    res = washout_tuning.tune(
        cfg, [d for _, d in drives], max_rounds=args.rounds, seed=args.seed,
        workers=args.jobs or None,
    )  # fmt: skip
    elapsed = time.perf_counter() - t0
    print(washout_tuning.format_result(res))
    print(f"{len(drives)} drives in {elapsed:.1f} s on "
          f"{args.jobs or evaluate.default_workers()} workers")  # fmt: skip
    if args.out:
        header = (
            "Classical washout (seed Table 1 structure) tuned by `mca tune --washout`:\n"
            "least mean RMSE per axis over the drives below, platform limits of the config kept.\n"
            f"Regenerate: mca tune --washout {' '.join(sources)} --seed {args.seed} "
            f"--rounds {args.rounds} --out FILE"
            + (f" --config {args.config}" if args.config else "")
            + "\n"
            f"config: {cfg.source} ({cfg.hash[:12]})\n"
            f"drives: {', '.join(label for label, _ in drives)}\n"
            + "".join(
                f"{a}: mean RMSE {res.table1_cost[a]:.4f} (Table 1) -> {res.tuned_cost[a]:.4f}\n"
                for a in washout_tuning.FREE
            )
            + f"{res.rounds} rounds, violations {res.violations:g}"
        )
        with open(args.out, "w", encoding="utf-8") as fh:
            fh.write(tuned_washout.to_toml(res.params, header))
        print(f"wrote {args.out}")
    return 0
