"""The explicit MPC of config variants against the tuned washout, per drive set.

    python tools/mpc_vs_tuned.py [--config C.toml] [--grid KEY=V1,V2,...]... [--variant V.toml]...
                                 [--sets @tune,@test,@builtin] [--per-drive]

Every grid point (``mca tune``'s grid syntax: ``cueing.xy.<key>`` sets surge and sway
together; ``--variant`` adds whole config files; neither = the base config alone) gets its
table built, then the explicit MPC and
the packaged tuned washout of the base config (``mca tune --washout``) cue every drive of
every set (``@tune``, ``@test``, ``@builtin``, or drive names). Per variant and set it prints
the mean and worst ``rmse_sf`` ratio MPC / tuned washout, the number of drives at or below
0.9, and the limit violations (``--per-drive`` adds every drive's ratio). The washout runs
once, in the same run as every variant, so the ratios of one run are comparable.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from mca_server import config
from mca_server.drives import library
from mca_server.fidelity import evaluate, metrics, tuning
from mca_server.fidelity.evaluate import Job


def _light(job: Job) -> tuple[str, str, str, float, float]:
    """(config, drive, algorithm, rmse_sf, violations): the cue and its summary only."""
    sim = evaluate.simulate(job.config, job.drive, job.algorithm, job.washout)
    summ = metrics.evaluate(job.drive, sim, job.config)["summary"]
    assert isinstance(summ, dict)
    return job.config_label, job.drive_label, job.algorithm, summ["rmse_sf"], summ["violations"]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", help="base config TOML (default: the built-in default)")
    ap.add_argument("--grid", action="append", default=[], metavar="KEY=V1,V2,...")
    ap.add_argument("--variant", action="append", default=[], metavar="V.toml")
    ap.add_argument("--sets", default="@tune,@test", help="comma-separated drive sets/names")
    ap.add_argument("--per-drive", action="store_true", help="print every drive's ratio")
    ap.add_argument("--jobs", type=int, default=0, help="worker processes (default: cores)")
    args = ap.parse_args()
    t0 = time.perf_counter()
    sets = [s.strip() for s in args.sets.split(",") if s.strip()]
    drives = {s: library.expand([s]) for s in sets}
    every = [d for s in sets for d in drives[s]]
    base = config.load(args.config) if args.config else config.default()
    grid = tuning.parse_grid(args.grid)
    variants = tuning.variants(args.config, grid) if grid else []
    variants += [(path, config.load(path)) for path in args.variant]
    variants = variants or [("base", base)]
    workers = args.jobs or None
    evaluate.prepare_tables([c for _, c in variants])
    evaluate.tuned(base)
    jobs = evaluate.make_jobs([("tuned", base)], every, ["washout_tuned"])
    jobs += evaluate.make_jobs(variants, every, ["mpc"])
    rows = evaluate._pool_map(_light, jobs, workers)
    ref = {d: r for c, d, a, r, _ in rows if a == "washout_tuned"}
    ref_viol = sum(v for c, d, a, _, v in rows if a == "washout_tuned")
    print(f"tuned washout violations: {ref_viol:g}")
    print(f"{'variant':40s} {'set':10s} {'mean':>6s} {'worst':>6s} {'<=0.9':>6s} {'viol':>5s}")
    for label, _ in variants:
        mine = {d: (r, v) for c, d, a, r, v in rows if c == label and a == "mpc"}
        for s in sets:
            ratios = np.array([mine[n][0] / max(ref[n], 1e-12) for n, _ in drives[s]])
            viol = sum(mine[n][1] for n, _ in drives[s])
            print(f"{label:40s} {s:10s} {ratios.mean():6.3f} {ratios.max():6.3f} "
                  f"{int(np.sum(ratios <= 0.9)):3d}/{len(ratios):<2d} {viol:5g}")  # fmt: skip
            if args.per_drive:
                for (n, _), q in zip(drives[s], ratios, strict=True):
                    print(f"    {n:24s} mpc {mine[n][0]:6.3f} tuned {ref[n]:6.3f} ratio {q:6.3f}")
    print(f"({len(jobs)} cues, {time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
