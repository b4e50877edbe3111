"""``mca workspace CONFIG.toml [--json] [-o OUT.toml]``: per-DOF limits proven to keep every
actuator of the configured hexapod within its stroke and speed (docs/hexapod.md)."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from mca_server import config
from mca_server.kinematics import hexapod
from mca_server.kinematics.limits_toml import limits_table, with_limits

HELP = "derive per-DOF limits that keep every hexapod actuator in its stroke (with a proof)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("config", help="config TOML with [platform.hexapod]")
    parser.add_argument("--json", action="store_true", help="print the limits as JSON")
    parser.add_argument("-o", "--output", help="write the config with the derived limits")


def run(args: argparse.Namespace) -> int:
    cfg = config.load(args.config)
    t0 = time.perf_counter()
    derived = hexapod.derive(cfg)
    seconds = time.perf_counter() - t0
    limits = limits_table(derived.pose, derived.rate)
    if args.output:
        text = with_limits(Path(args.config).read_text(encoding="utf-8"), limits)
        config.loads(text, source=args.output, base_dir=cfg.base_dir)  # still a valid config
        Path(args.output).write_text(text, encoding="utf-8")
    if args.json:
        print(json.dumps(limits, indent=2))
        return 0
    assert cfg.hexapod is not None  # derive raised otherwise
    h = cfg.hexapod
    print(
        f"{cfg.source}: hexapod, strokes [{h.length_min_m}, {h.length_max_m}] m, "
        f"speed {h.velocity_m_s} m/s, rails x={h.rails_x} y={h.rails_y}"
    )
    for axis, keys in limits.items():
        print(f"  {axis:<6} " + ", ".join(f"{k} {v}" for k, v in keys.items()))
    print(
        f"proven in {seconds:.1f} s: every pose and rate of this box keeps each actuator in "
        f"its stroke; speed bound {derived.speed_bound_m_s:.4f} m/s (largest found "
        f"{derived.speed_reached_m_s:.4f} m/s)"
    )
    if args.output:
        print(f"wrote {args.output}")
    return 0
