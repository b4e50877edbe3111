"""How far each drive is from the best cueing the platform allows.

    python tools/cue_bound.py [DRIVE|@SET ...] [--config C.toml]

For every drive (default: the built-in ones; ``@test`` is the library's test set): the
specific-force RMSE (``rmse_sf``) of the explicit MPC, of the Table 1 washout and of the
tuned washout (``mca_server.fidelity.evaluate``), and the lower bound of
``mca_server.fidelity.bound`` (no algorithm keeping the platform's limits can track better,
even knowing the whole drive in advance), then the ratios MPC/tuned washout and bound/tuned
washout. A ratio target below the bound/tuned ratio is out of reach for any algorithm on
that platform (``0.9x`` says whether the 0.9 target is). ``at rest/tuned`` is the bound of an
algorithm held at neutral until the vehicle first moves (``bound.drive_at_rest_bound``:
every algorithm here; it knows the drive after its onset): what is left once the preview
before the onset is taken away.
"""

from __future__ import annotations

import argparse

from mca_server import config
from mca_server.drives import library, scenarios
from mca_server.fidelity.bound import drive_at_rest_bound
from mca_server.fidelity.evaluate import add_bounds, make_jobs, run_jobs


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("drives", nargs="*", default=list(scenarios.NAMES))
    ap.add_argument("--config", help="config TOML (default: the built-in default)")
    args = ap.parse_args()
    cfg = config.load(args.config) if args.config else config.default()
    drives = library.expand(args.drives)
    jobs = make_jobs([("config", cfg)], drives, ["mpc", "washout", "washout_tuned"])
    rows = run_jobs(jobs)
    add_bounds(rows, jobs)
    rmse = {(str(r["drive"]), str(r["algorithm"])): float(str(r["rmse_sf"])) for r in rows}
    bound = {str(r["drive"]): float(str(r["rmse_sf_bound"])) for r in rows}
    print(f"{'drive':20s} {'mpc':>7s} {'washout':>8s} {'tuned':>7s} {'bound':>7s} "
          f"{'mpc/tuned':>9s} {'bound/tuned':>11s} {'0.9x':>5s} "
          f"{'at rest/tuned':>13s}")  # fmt: skip
    for name, drive in drives:
        mpc, wo, b = rmse[(name, "mpc")], rmse[(name, "washout")], bound[name]
        tu = rmse[(name, "washout_tuned")]
        reach = "yes" if b / tu < 0.9 else "no"
        rest = drive_at_rest_bound(cfg, drive)["rmse_sf_bound"]
        print(f"{name:20s} {mpc:7.3f} {wo:8.3f} {tu:7.3f} {b:7.3f} {mpc / tu:9.3f} "
              f"{b / tu:11.3f} {reach:>5s} {rest / tu:13.3f}")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
