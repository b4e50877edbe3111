"""The mp-QP exploration with and without mirror images (docs/formulation.md §5), same run.

    python tools/bench_mirror.py [--config C.toml] [AXIS ...]     # default: surge sway

Per axis: wall time, regions, LPs and QPs of ``solve_mpqp`` (helper process on) with the
mirror images and with ``mirror_permutation`` switched off, and the ratio; the two must find
the same number of regions.
"""

from __future__ import annotations

import argparse
import time

from mca_server import config
from mca_server.offline import mirror
from mca_server.offline.mpqp import solve_mpqp
from mca_server.offline.problem import build_problem


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--config", help="config TOML (default: the packaged default)")
    ap.add_argument("axes", nargs="*", default=["surge", "sway"])
    args = ap.parse_args()
    cfg = config.load(args.config) if args.config else config.default()
    symmetric = mirror.mirror_permutation
    for axis in args.axes:
        p = build_problem(cfg, axis)
        runs = {}
        for name, perm in (("mirror", symmetric), ("explore", lambda _s: None)):
            mirror.mirror_permutation = perm  # type: ignore[assignment]
            t0 = time.perf_counter()
            st = solve_mpqp(p, progress=False, helper=True).stats
            runs[name] = (time.perf_counter() - t0, st)
            counts = f"regions {st['regions']}  mirrored {st['mirrored']}  LPs {st['lps']}"
            print(f"{axis:6s} {name:8s} {runs[name][0]:6.1f} s  {counts}", flush=True)
        mirror.mirror_permutation = symmetric
        (t_m, s_m), (t_e, s_e) = runs["mirror"], runs["explore"]
        same = s_m["regions"] == s_e["regions"]
        print(f"{axis:6s} ratio mirror/explore: time {t_m / t_e:.2f}, LPs "
              f"{s_m['lps'] / s_e['lps']:.2f}; same regions: {same}")  # fmt: skip
        if not same:
            return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
