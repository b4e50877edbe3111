"""How far each built-in drive is from the best cueing the platform allows.

    python tools/cue_bound.py [DRIVE ...] [--config C.toml]

For every drive: the specific-force RMSE (``rmse_sf``) of the explicit MPC and of the
classical washout (``mca_server.fidelity.evaluate``), and the lower bound of
``mca_server.fidelity.bound`` (no algorithm keeping the platform's limits can track better,
even knowing the whole drive in advance), then the ratios MPC/washout and bound/washout. A
ratio target below the bound/washout ratio is out of reach for any algorithm on that platform.
"""

from __future__ import annotations

import argparse

from mca_server import config
from mca_server.drives import scenarios
from mca_server.fidelity.evaluate import add_bounds, make_jobs, run_jobs


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("drives", nargs="*", default=list(scenarios.NAMES))
    ap.add_argument("--config", help="config TOML (default: the built-in default)")
    args = ap.parse_args()
    cfg = config.load(args.config) if args.config else config.default()
    drives = [(name, scenarios.drive(name)) for name in args.drives]
    jobs = make_jobs([("config", cfg)], drives, ["mpc", "washout"])
    rows = run_jobs(jobs)
    add_bounds(rows, jobs)
    rmse = {(str(r["drive"]), str(r["algorithm"])): float(str(r["rmse_sf"])) for r in rows}
    bound = {str(r["drive"]): float(str(r["rmse_sf_bound"])) for r in rows}
    print(f"{'drive':20s} {'mpc':>7s} {'washout':>8s} {'bound':>7s} {'mpc/wo':>7s} "
          f"{'bound/wo':>8s}")  # fmt: skip
    for name, _ in drives:
        mpc, wo, b = rmse[(name, "mpc")], rmse[(name, "washout")], bound[name]
        print(f"{name:20s} {mpc:7.3f} {wo:8.3f} {b:7.3f} {mpc / wo:7.3f} {b / wo:8.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
