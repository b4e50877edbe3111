"""How well a causal algorithm could cue a drive at best, when it cannot know how long the
drive's sustained phase lasts, or whether its manoeuvre goes on.

    python tools/causal_bound.py [DRIVE|@SET ...] [--config C.toml] [--rounds N]
                                 [--family stretch [--stretch F,F,...] | --family lobes]

For every drive (default: test:braking_stop and test:launch), a family of members that start
alike. ``--family stretch`` (the default): the ``fidelity.causal_bound.stretched`` members,
the drive with its longest sustained phase (``causal_bound.sustained_phase``) made longer or
shorter by the ``--stretch`` fractions of its length (default -0.25, 0, +0.25, +0.5, +1: 0 is
the drive itself). ``--family lobes``: the drive itself and the drive ending before each of
its later lobes (``causal_bound.ended`` at every ``causal_bound.lobe_ends``): a double lane
change that might have been a single one. Per member it prints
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

import numpy as np
from numpy.typing import NDArray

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


Family = tuple[str, list[str], list[NDArray[np.float64]]]


def _family(name: str, drive: NDArray[np.float64], args: argparse.Namespace) -> Family:
    """(description, member labels, members) of one drive; McaError if it has none."""
    if not drive[:, 1:3].any():
        raise McaError(f"drive '{name}' has no surge or sway motion")
    if args.family == "stretch":
        split_s, length_s = causal_bound.sustained_phase(drive)
        labels = [f"phase {length_s * (1 + x):.2f} s" for x in args.stretch]
        members = [causal_bound.stretched(drive, split_s, x * length_s) for x in args.stretch]
        return f"sustained phase {length_s:.2f} s ending at {split_s:.2f} s", labels, members
    ends_s = causal_bound.lobe_ends(drive)
    if not ends_s:
        raise McaError(f"drive '{name}' has a single lobe: --family lobes has nothing to end")
    labels = ["the drive", *(f"ends at {t:.2f} s" for t in ends_s)]
    members = [drive, *(causal_bound.ended(drive, t) for t in ends_s)]
    return f"{len(ends_s) + 1} lobes", labels, members


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("drives", nargs="*", default=list(DEFAULT_DRIVES))
    ap.add_argument("--config", help="config TOML (default: the built-in default)")
    ap.add_argument("--family", choices=("stretch", "lobes"), default="stretch")
    ap.add_argument("--stretch", type=_fractions, default=_fractions("-0.25,0.25,0.5,1"))
    ap.add_argument("--rounds", type=int, default=3, help="weight rounds per bound")
    args = ap.parse_args()
    try:
        cfg = config.load(args.config) if args.config else config.default()
        drives = library.expand(args.drives)
        families = [(name, _family(name, drive, args)) for name, drive in drives]
    except McaError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    margin = cfg.cueing["surge"].cue_margin
    if cfg.cueing["sway"].cue_margin != margin:
        ap.error("the guard's bound needs one cue_margin for surge and sway")
    for name, (what, labels, members) in families:
        t0 = time.monotonic()
        rmse = {
            alg: [metrics.summary(m, evaluate.simulate(cfg, m, alg), cfg)["rmse_sf"]
                  for m in members]
            for alg in ("washout_tuned", "mpc")
        }  # fmt: skip
        tuned = rmse["washout_tuned"]
        causal = causal_bound.family_bound(cfg, members, tuned, args.rounds)
        guard = causal_bound.family_bound(cfg, members, tuned, args.rounds, margin)
        print(f"{name}: {what}, {len(members)} members")
        print(f"  {'member':>16s} {'tuned':>6s} {'mpc':>6s} {'mpc/tuned':>9s} "
              f"{'at rest':>7s} {'causal':>6s} {'+guard':>6s}")  # fmt: skip
        for j, label in enumerate(labels):
            rest = bound.drive_at_rest_bound(cfg, members[j])["rmse_sf_bound"]
            tu, mpc = tuned[j], rmse["mpc"][j]
            print(f"  {label:>16s} {tu:6.3f} {mpc:6.3f} {mpc / tu:9.3f} "
                  f"{rest / tu:7.3f} {causal.rmse[j] / tu:6.3f} "
                  f"{guard.rmse[j] / tu:6.3f}")  # fmt: skip
        mpc_worst = max(m / t for m, t in zip(rmse["mpc"], tuned, strict=True))
        print(f"  causal worst >= {causal.worst_ratio_floor:.3f}, +guard worst >= "
              f"{guard.worst_ratio_floor:.3f} (m = {margin} m/s^2), the MPC's worst "
              f"{mpc_worst:.3f} ({time.monotonic() - t0:.0f} s)", flush=True)  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
