"""The swing past neutral of the MPC beside its floor, per drive: how much of the swing the
tracking needs (``mca_server.fidelity.swing_floor``).

    python tools/swing_floor.py [--config C.toml] [--algorithm mpc] [DRIVE|@set ...]

For every drive (default ``@test @builtin``) it cues the drive with the core, finds the
largest unasked swing on surge and sway (``return_overshoot``, target <= 0.1) and solves the
floor's linear programme (Clarabel): the least swing share of any cue that tracks at least
as well at every tick from the excursion's peak to the swing's end. Prints both and the
share of drives whose floor is above the target (there the target costs tracking).
"""

from __future__ import annotations

import argparse
import time

from mca_server import config
from mca_server.drives import library
from mca_server.fidelity import evaluate, swing_floor

TARGET = 0.1


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--config", help="config TOML (default: the packaged default)")
    ap.add_argument("--algorithm", default="mpc", choices=("mpc", "washout"))
    ap.add_argument("drives", nargs="*", default=["@test", "@builtin"])
    args = ap.parse_args()
    cfg = config.load(args.config) if args.config else config.default()
    t0 = time.perf_counter()
    above = judged = 0
    print(f"{'drive':24s} {'axis':6s} {'swing':>6s} {'floor':>6s} {'max e':>6s} {'window':>7s}")
    for label, vehicle in library.expand(args.drives):
        sim, _ = evaluate.core_run(cfg, vehicle, args.algorithm)
        for r in swing_floor.swing_floors(cfg, vehicle, sim):
            if r.share <= TARGET:
                continue
            judged += 1
            above += r.floor > TARGET
            print(f"{label:24s} {r.axis:6s} {r.share:6.2f} {r.floor:6.2f} {r.error_m_s2:6.2f}"
                  f" {r.window_s:6.1f}s")  # fmt: skip
    print(
        f"{judged} swings above {TARGET}; floor above {TARGET} on {above} "
        f"({time.perf_counter() - t0:.0f} s)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
