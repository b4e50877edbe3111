"""How far each built-in drive is from the best cueing the platform allows.

    python tools/cue_bound.py [DRIVE ...] [--config C.toml]

For every drive: the specific-force RMSE (``rmse_sf``) of the explicit MPC and of the
classical washout (``mca_server.evaluate``), and the lower bound of ``mca_server.cue_bound``
(no algorithm keeping the platform's limits can track better, even knowing the whole drive
in advance), then the ratios MPC/washout and bound/washout. A ratio target below the
bound/washout ratio is out of reach for any algorithm on that platform.
"""

from __future__ import annotations

import argparse
import time

from mca_server import config, cue_bound, scenarios
from mca_server.evaluate import make_jobs, run_jobs


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("drives", nargs="*", default=list(scenarios.NAMES))
    ap.add_argument("--config", help="config TOML (default: the built-in default)")
    args = ap.parse_args()
    cfg = config.load(args.config) if args.config else config.default()
    drives = [(name, scenarios.drive(name)) for name in args.drives]
    rows = run_jobs(make_jobs([("config", cfg)], drives, ["mpc", "washout"]))
    rmse = {(str(r["drive"]), str(r["algorithm"])): float(str(r["rmse_sf"])) for r in rows}
    print(f"{'drive':20s} {'mpc':>7s} {'washout':>8s} {'bound':>7s} {'mpc/wo':>7s} "
          f"{'bound/wo':>8s} {'solve_s':>7s}")  # fmt: skip
    for name, drive in drives:
        t0 = time.perf_counter()
        bound = cue_bound.drive_bound(cfg, drive)["rmse_sf_bound"]
        solve_s = time.perf_counter() - t0
        mpc, wo = rmse[(name, "mpc")], rmse[(name, "washout")]
        print(f"{name:20s} {mpc:7.3f} {wo:8.3f} {bound:7.3f} {mpc / wo:7.3f} "
              f"{bound / wo:8.3f} {solve_s:7.1f}")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
