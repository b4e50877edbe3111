"""The hexapod examples against their derived limits: seeded random poses and rates inside
each example's box, and every built-in drive cued on it (tables from the build cache).

    python tools/hexapod_check.py [--samples 1000000] [CONFIG.toml ...]

Prints per config the worst lengths and speed over the samples and the violations (target
0), then per drive the share of the stroke and of the speed used and the violations.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from mca_server import config
from mca_server.drives import scenarios
from mca_server.fidelity import actuators_plot
from mca_server.kinematics import hexapod
from mca_server.online.cue import cue

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def sampled(cfg: config.Config, n: int, seed: int = 16) -> tuple[float, float, float, int]:
    """Worst (shortest, longest, fastest) over ``n`` poses and rates, and the violations."""
    core, h = hexapod.build(cfg), cfg.hexapod
    assert core is not None and h is not None
    pose_half, rate_half = (np.array(b) for b in hexapod.config_box(cfg))
    rng = np.random.default_rng(seed)
    lo, hi, fast, bad = np.inf, 0.0, 0.0, 0
    for start in range(0, n, 100_000):
        m = min(100_000, n - start)
        q, v = rng.uniform(-1.0, 1.0, (2, m, 6))
        q = np.where(rng.random((m, 6)) < 0.125, np.sign(q), q) * pose_half
        v = np.where(rng.random((m, 6)) < 0.125, np.sign(v), v) * rate_half
        lengths, rates = core.actuators(np.ascontiguousarray(q), np.ascontiguousarray(v))
        out = (lengths < h.length_min_m) | (lengths > h.length_max_m)
        out |= np.abs(rates) > h.velocity_m_s
        bad += int(out.any(axis=1).sum())
        lo, hi = min(lo, float(lengths.min())), max(hi, float(lengths.max()))
        fast = max(fast, float(np.abs(rates).max()))
    return lo, hi, fast, bad


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("configs", nargs="*", default=[str(EXAMPLES / "hexapod.toml"),
                        str(EXAMPLES / "hexapod-rails.toml")])  # fmt: skip
    parser.add_argument("--samples", type=int, default=1_000_000)
    args = parser.parse_args()
    total_bad = 0
    for path in args.configs:
        cfg = config.load(path)
        h = cfg.hexapod
        assert h is not None, f"{path}: no [platform.hexapod]"
        lo, hi, fast, bad = sampled(cfg, args.samples)
        total_bad += bad
        print(f"{path}: {args.samples} poses+rates: lengths {lo:.4f}..{hi:.4f} m in "
              f"[{h.length_min_m}, {h.length_max_m}], |rate| <= {fast:.4f} m/s "
              f"(limit {h.velocity_m_s}); violations {bad}")  # fmt: skip
        for drive in scenarios.NAMES:
            commands = cue(cfg, scenarios.drive(drive))
            s = actuators_plot.summary(cfg, commands)
            bad = int(s["length_min_m"] < h.length_min_m or s["length_max_m"] > h.length_max_m)
            bad += int(s["rate_max_m_s"] > h.velocity_m_s)
            total_bad += bad
            print(f"  {drive:<20} stroke used {s['stroke_used']:.3f}, speed used "
                  f"{s['speed_used']:.3f}, violations {bad}")  # fmt: skip
    return 1 if total_bad else 0


if __name__ == "__main__":
    sys.exit(main())
