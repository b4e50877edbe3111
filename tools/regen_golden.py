"""Regenerate the golden files, or check them (``--check``): the tables in tests/golden/ and
the Rust core's resolved default config fixture.

    python tools/regen_golden.py            # rewrite them
    python tools/regen_golden.py --check    # rebuild in memory and compare, exit 1 on a difference

``crates/mca_core/tests/data/default_config.json`` is ``config.default().to_dict()``, the
online config a table built from the defaults carries; it must be byte-identical.

``toy.mcat`` is hand-made (``mca_server.table.toy``) and must be byte-identical.
``heave_small.mcat`` is built by the mp-QP builder from ``tests/golden/small.toml``; Clarabel
and BLAS results can differ in the last bits between machines, so when the bytes differ the
check compares the content instead (see ``tests/golden/README.md`` for the tolerances).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np

from mca_server import config
from mca_server.offline.table_builder import build_table
from mca_server.table import file_format as table_io
from mca_server.table.axis import AxisTable
from mca_server.table.toy import toy_table

ROOT = Path(__file__).resolve().parent.parent
GOLDEN = ROOT / "tests" / "golden"
SMALL_CONFIG = GOLDEN / "small.toml"

# Tolerances of the content comparison of built (not hand-made) golden tables.
MPQP_RTOL, MPQP_ATOL = 1e-9, 1e-12  # H, F, f, A, b, S, box
LAW_RTOL, LAW_ATOL = 1e-7, 1e-9  # laws of regions matched by their optimal active set
EVAL_POINTS, EVAL_ATOL = 2_000, 1e-7  # seeded evaluations: same feasibility, |du| <= atol
GOLDEN_VERIFY_POINTS = 2_000  # verification of the built golden table (kept small: CI time)


def _toy() -> bytes:
    return table_io.write_bytes([toy_table()], config.load(SMALL_CONFIG))


def _heave_small() -> bytes:
    cfg = config.load(SMALL_CONFIG)
    tables = build_table(cfg, verify_points=GOLDEN_VERIFY_POINTS)
    for t in tables:  # timings would make the bytes differ between runs
        t.extra = {k: v for k, v in t.extra.items() if not k.endswith("_time_s")}
    return table_io.write_bytes(tables, cfg)


def _default_config() -> bytes:
    return (json.dumps(config.default().to_dict(), indent=1) + "\n").encode()


#: path -> (builder of its bytes, must the bytes be identical?)
GOLDEN_FILES: dict[Path, tuple[Callable[[], bytes], bool]] = {
    GOLDEN / "toy.mcat": (_toy, True),
    GOLDEN / "heave_small.mcat": (_heave_small, False),
    ROOT / "crates/mca_core/tests/data/default_config.json": (_default_config, True),
}


def compare(stored: bytes, fresh: bytes) -> list[str]:
    """Differences between two table files beyond the documented tolerances ([] = same)."""
    h1, c1, a1 = table_io.read_bytes(stored)
    h2, c2, a2 = table_io.read_bytes(fresh)
    if h1.config_hash != h2.config_hash or c1 != c2:
        return [f"config differs ({h1.config_hash[:12]} vs {h2.config_hash[:12]})"]
    if [a.name for a in a1] != [a.name for a in a2]:
        return [f"axes differ: {[a.name for a in a1]} vs {[a.name for a in a2]}"]
    problems: list[str] = []
    for x, y in zip(a1, a2, strict=True):
        problems += [f"axis '{x.name}': {p}" for p in _compare_axis(x, y)]
    return problems


def _compare_axis(x: AxisTable, y: AxisTable) -> list[str]:
    for key in (
        "model",
        "tracked",
        "tilt",
        "tilt_sign",
        "sample_time_s",
        "horizon",
        "control_horizon",
        "parameter_names",
        "input_names",
    ):
        if getattr(x, key) != getattr(y, key):
            return [f"{key} {getattr(x, key)!r} vs {getattr(y, key)!r}"]
    problems = []
    for key, arr in x.mpqp.items():
        other = y.mpqp[key]
        if arr.shape != other.shape or not np.allclose(arr, other, MPQP_RTOL, MPQP_ATOL):
            problems.append(f"mp-QP array {key} differs")
    if x.n_regions != y.n_regions:
        return [*problems, f"{x.n_regions} regions vs {y.n_regions}"]
    laws_y = {tuple(y.region_active_set(r)): r for r in range(y.n_regions)}
    for r in range(x.n_regions):
        s = tuple(x.region_active_set(r))
        if s not in laws_y:
            problems.append(f"region {r} (active set {list(s)}) has no counterpart")
        elif not np.allclose(x.laws[r], y.laws[laws_y[s]], LAW_RTOL, LAW_ATOL):
            problems.append(f"law of region {r} (active set {list(s)}) differs")
    rng = np.random.default_rng(0)
    for theta in rng.uniform(x.theta_min, x.theta_max, size=(EVAL_POINTS, x.n_theta)):
        u, v = x.evaluate(theta), y.evaluate(theta)
        if (u is None) != (v is None) or (
            u is not None and v is not None and np.max(np.abs(u - v)) > EVAL_ATOL
        ):
            problems.append(f"evaluate differs at theta = {theta.tolist()}: {u} vs {v}")
            break
    return problems


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare instead of writing")
    args = parser.parse_args(argv)
    failed = False
    for path, (make, exact) in GOLDEN_FILES.items():
        name = path.relative_to(ROOT)
        fresh = make()
        if not args.check:
            path.write_bytes(fresh)
            print(f"wrote {path} ({len(fresh)} bytes)")
            continue
        if not path.exists():
            print(f"{name}: MISSING (run python tools/regen_golden.py)")
            failed = True
            continue
        stored = path.read_bytes()
        if stored == fresh:
            print(f"{name}: identical ({len(stored)} bytes)")
            continue
        problems = ["bytes differ"] if exact else compare(stored, fresh)
        if problems:
            failed = True
            print(f"{name}: DIFFERENT: " + "; ".join(problems[:5]))
        else:
            print(f"{name}: equivalent within tolerance (bytes differ)")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
