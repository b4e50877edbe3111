"""How well a causal algorithm could cue a drive at best, when it cannot know how long the
drive's sustained phase lasts.

    python tools/causal_bound.py [DRIVE|@SET ...] [--config C.toml] [--stretch F,F,...]
                                 [--rounds N]

For every drive (default: test:braking_stop and test:launch), the family of
``fidelity.causal_bound.stretched`` members: the drive with its longest sustained phase
(``causal_bound.sustained_phase``) made longer or shorter by the ``--stretch`` fractions of
its length (default -0.25, 0, +0.25, +0.5, +1: 0 is the drive itself). Per member it prints
the ``rmse_sf`` of the tuned washout (the ratios' denominator) and of the explicit MPC, then
three lower bounds as ratios to the tuned washout:
- ``at rest``: ``bound.at_rest_bound``, knowing the member's whole drive after its onset;
- ``causal``: the member's RMSE at the family's joint causal optimum;
- ``+guard``: the same with the cue guard (``cueing.<axis>.cue_margin``: no cue beyond the
  vehicle's signal or against it by more than the margin).

Then the family's floors: no causal algorithm within the platform's limits has a worst ratio
over the family below ``causal worst >=`` (below ``+guard worst >=`` if it keeps the guard
too). The MPC's own worst ratio is beside them. A target of 0.9 on every drive is out of
reach for any causal algorithm serving the family when the floor is above 0.9. Slow: one
Clarabel problem over all members at 1 kHz per round, axis and bound (~15-30 s each for a
10 s drive and five members).
"""

from __future__ import annotations

import argparse
import sys
import time

from mca_server import config
from mca_server.drives import library
from mca_server.errors import McaError
from mca_server.fidelity import bound, causal_bound, evaluate, metrics

DEFAULT_DRIVES = ("test:braking_stop", "test:launch")


def _fractions(text: str) -> list[float]:
    out = sorted({float(x) for x in text.split(",")} | {0.0})
    if any(x <= -1.0 for x in out):
        raise argparse.ArgumentTypeError("a stretch must be > -1 (a phase cannot go below 0 s)")
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("drives", nargs="*", default=list(DEFAULT_DRIVES))
    ap.add_argument("--config", help="config TOML (default: the built-in default)")
    ap.add_argument("--stretch", type=_fractions, default=_fractions("-0.25,0.25,0.5,1"))
    ap.add_argument("--rounds", type=int, default=3, help="weight rounds per bound")
    args = ap.parse_args()
    try:
        cfg = config.load(args.config) if args.config else config.default()
        drives = library.expand(args.drives)
        for name, drive in drives:  # every drive needs surge or sway motion to stretch
            if not drive[:, 1:3].any():
                raise McaError(f"drive '{name}' has no surge or sway motion")
    except McaError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    margin = cfg.cueing["surge"].cue_margin
    if cfg.cueing["sway"].cue_margin != margin:
        ap.error("the guard's bound needs one cue_margin for surge and sway")
    for name, drive in drives:
        t0 = time.monotonic()
        split_s, length_s = causal_bound.sustained_phase(drive)
        members = [causal_bound.stretched(drive, split_s, x * length_s) for x in args.stretch]
        rmse = {
            alg: [metrics.summary(m, evaluate.simulate(cfg, m, alg), cfg)["rmse_sf"]
                  for m in members]
            for alg in ("washout_tuned", "mpc")
        }  # fmt: skip
        tuned = rmse["washout_tuned"]
        causal = causal_bound.family_bound(cfg, members, tuned, args.rounds)
        guard = causal_bound.family_bound(cfg, members, tuned, args.rounds, margin)
        print(f"{name}: sustained phase {length_s:.2f} s ending at {split_s:.2f} s, "
              f"{len(members)} members")  # fmt: skip
        print(f"  {'stretch':>7s} {'phase s':>7s} {'tuned':>6s} {'mpc':>6s} {'mpc/tuned':>9s} "
              f"{'at rest':>7s} {'causal':>6s} {'+guard':>6s}")  # fmt: skip
        for j, x in enumerate(args.stretch):
            rest = bound.drive_at_rest_bound(cfg, members[j])["rmse_sf_bound"]
            tu, mpc = tuned[j], rmse["mpc"][j]
            print(f"  {x:+7.2f} {length_s * (1 + x):7.2f} {tu:6.3f} {mpc:6.3f} {mpc / tu:9.3f} "
                  f"{rest / tu:7.3f} {causal.rmse[j] / tu:6.3f} "
                  f"{guard.rmse[j] / tu:6.3f}")  # fmt: skip
        mpc_worst = max(m / t for m, t in zip(rmse["mpc"], tuned, strict=True))
        print(f"  causal worst >= {causal.worst_ratio_floor:.3f}, +guard worst >= "
              f"{guard.worst_ratio_floor:.3f} (m = {margin} m/s^2), the MPC's worst "
              f"{mpc_worst:.3f} ({time.monotonic() - t0:.0f} s)", flush=True)  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
