"""The explicit MPC of config variants against the tuned washout, per drive set.

    python tools/mpc_vs_tuned.py [--config C.toml] [--grid KEY=V1,V2,...]... [--variant V.toml]...
                                 [--tuned-washout W.toml] [--sets @tune,@test,@builtin]
                                 [--per-drive]

Every grid point (``mca tune``'s grid syntax: ``cueing.xy.<key>`` sets surge and sway
together; ``--variant`` adds whole config files; neither = the base config alone) gets its
table built (a variant whose table fails to build is listed, not fatal), then the explicit
MPC and the tuned washout (the packaged file of ``mca tune --washout``, or
``--tuned-washout``; with the base config's saturation) cue every drive of every set
(``@tune``, ``@test``, ``@builtin``, or drive names). Per variant and set it prints the mean
and worst ``rmse_sf`` ratio MPC / tuned washout, the number of drives at or below 0.9, the
limit violations and the worst swing past neutral after a manoeuvre (``swing``: the larger
``<surge|sway>.return_overshoot`` of ``fidelity.transitions``, the rail's unasked swing as a
share of the excursion before it, target <= 0.1); ``--per-drive`` adds every drive's ratio
and swing, the tuned washout's swing beside it. The washout runs once, in the same run as
every variant, so the ratios of one run are comparable.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from mca_server import config
from mca_server.drives import library
from mca_server.errors import BuildError
from mca_server.fidelity import evaluate, metrics, transitions, tuned_washout, tuning
from mca_server.fidelity.evaluate import Job

Row = tuple[str, str, str, float, float, float]


def _light(job: Job) -> Row:
    """(config, drive, algorithm, rmse_sf, violations, swing): the cue, its summary and the
    larger of ``surge.return_overshoot`` and ``sway.return_overshoot`` (the rail's swing past
    neutral the drive did not ask for, as a share of the excursion before it)."""
    sim = evaluate.simulate(job.config, job.drive, job.algorithm, job.washout)
    summ = metrics.evaluate(job.drive, sim, job.config)["summary"]
    assert isinstance(summ, dict)
    swing = max(transitions.overshoot_metrics(job.drive, sim, job.config).values())
    return (job.config_label, job.drive_label, job.algorithm, summ["rmse_sf"],
            summ["violations"], swing)  # fmt: skip


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", help="base config TOML (default: the built-in default)")
    ap.add_argument("--grid", action="append", default=[], metavar="KEY=V1,V2,...")
    ap.add_argument("--variant", action="append", default=[], metavar="V.toml")
    ap.add_argument("--tuned-washout", metavar="W.toml",
                    help="the tuned washout's parameters (default: the packaged file)")  # fmt: skip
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
    failed = []
    for label, cfg in variants:
        try:
            evaluate.prepare_tables([cfg])
        except BuildError as e:  # listed, not fatal (as in ``mca tune``)
            failed.append((label, str(e)))
    variants = [(lab, c) for lab, c in variants if lab not in {f for f, _ in failed}]
    washout = tuned_washout.load(args.tuned_washout) if args.tuned_washout else None
    evaluate.tuned(base, washout)
    jobs = evaluate.make_jobs([("tuned", base)], every, ["washout_tuned"], washout)
    jobs += evaluate.make_jobs(variants, every, ["mpc"])
    rows = evaluate._pool_map(_light, jobs, workers)
    ref = {d: (r, w) for c, d, a, r, _, w in rows if a == "washout_tuned"}
    ref_viol = sum(v for c, d, a, _, v, _ in rows if a == "washout_tuned")
    print(f"tuned washout violations: {ref_viol:g}")
    print(f"{'variant':40s} {'set':10s} {'mean':>6s} {'worst':>6s} {'<=0.9':>6s} {'viol':>5s} "
          f"{'swing':>6s}")  # fmt: skip
    for label, _ in variants:
        mine = {d: (r, v, w) for c, d, a, r, v, w in rows if c == label and a == "mpc"}
        for s in sets:
            ratios = np.array([mine[n][0] / max(ref[n][0], 1e-12) for n, _ in drives[s]])
            viol = sum(mine[n][1] for n, _ in drives[s])
            swing = max(mine[n][2] for n, _ in drives[s])
            wins = f"{int(np.sum(ratios <= 0.9)):3d}/{len(ratios):<2d}"
            print(f"{label:40s} {s:10s} {ratios.mean():6.3f} {ratios.max():6.3f} "
                  f"{wins} {viol:5g} {swing:6.2f}")  # fmt: skip
            if args.per_drive:
                for (n, _), q in zip(drives[s], ratios, strict=True):
                    print(
                        f"    {n:24s} mpc {mine[n][0]:6.3f} tuned {ref[n][0]:6.3f} ratio {q:6.3f}"
                        f" swing {mine[n][2]:5.2f} (tuned {ref[n][1]:5.2f})"
                    )
    for label, err in failed:
        print(f"{label:40s} table failed to build: {err}")
    print(f"({len(jobs)} cues, {time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
