"""Hexapod inverse kinematics (six lengths + six rates through the Jacobian) per pose: the
Rust core (criterion, ``benches/hexapod.rs``) against a numpy reference, in one run.

    python tools/bench_hexapod.py [--skip-criterion]

Prints ns per pose of the criterion bench (its point estimate, from
``target/criterion/hexapod_ik_lengths_and_rates/new/estimates.json``), of the numpy reference
one pose per call (what a Python tick would do) and batched over 100 000 poses, and the
ratios. The reference also checks the core's answers (``_core.Hexapod.actuators``).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from mca_server import _core

ROOT = Path(__file__).resolve().parents[1]


def joints() -> tuple[np.ndarray, np.ndarray]:
    """The driving hexapod of examples/hexapod.toml (as in the bench)."""
    k = np.arange(6) // 2
    s = np.where(np.arange(6) % 2 == 1, 1.0, -1.0)
    b = np.radians(120.0 * k + s * 10.0)
    p = np.radians(120.0 * k + s * 50.0)
    base = np.column_stack([1.1 * np.cos(b), 1.1 * np.sin(b), np.zeros(6)])
    plat = np.column_stack([0.7 * np.cos(p), 0.7 * np.sin(p), np.zeros(6)])
    return base, plat


def reference(base: np.ndarray, plat: np.ndarray, h: float, q: np.ndarray, v: np.ndarray):  # type: ignore[no-untyped-def]
    """Lengths and rates of poses ``q`` (n, 6) at rates ``v`` (n, 6), numpy, vectorised."""
    sr, cr = np.sin(q[:, 3]), np.cos(q[:, 3])
    sp, cp = np.sin(q[:, 4]), np.cos(q[:, 4])
    sy, cy = np.sin(q[:, 5]), np.cos(q[:, 5])
    rot = np.stack(
        [
            np.stack([cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr], -1),
            np.stack([sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr], -1),
            np.stack([-sp, cp * sr, cp * cr], -1),
        ],
        1,
    )
    p = np.column_stack([q[:, 0], q[:, 1], h + q[:, 2]])
    r = np.einsum("nij,aj->nai", rot, plat)
    d = p[:, None, :] + r - base[None]
    length = np.linalg.norm(d, axis=-1)
    u = d / length[..., None]
    k_roll = rot[:, :, 0]
    k_pitch = np.column_stack([-sy, cy, np.zeros_like(sy)])
    ru = np.cross(r, u)
    rate = np.einsum("nak,nk->na", u, v[:, :3])
    rate += np.einsum("nak,nk->na", ru, k_roll) * v[:, 3:4]
    rate += np.einsum("nak,nk->na", ru, k_pitch) * v[:, 4:5]
    rate += ru[..., 2] * v[:, 5:6]
    return length, rate


def poses(n: int) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(n) * 0.01
    q = np.column_stack(
        [
            0.2 * np.sin(0.7 * t),
            0.15 * np.cos(1.1 * t),
            0.1 * np.sin(1.9 * t),
            0.2 * np.sin(0.5 * t),
            0.2 * np.cos(0.3 * t),
            0.3 * np.sin(0.2 * t),
        ]
    )
    v = np.array([0.3, -0.2, 0.1, 0.4, -0.3, 0.2]) * np.cos(t + 1.0)[:, None]
    return q, v


def criterion_ns(skip: bool) -> float | None:
    if not skip:
        subprocess.run(
            ["cargo", "bench", "-p", "mca_core", "--bench", "hexapod"], cwd=ROOT, check=True
        )
    est = ROOT / "target/criterion/hexapod_ik_lengths_and_rates/new/estimates.json"
    if not est.exists():
        return None
    return float(json.loads(est.read_text())["mean"]["point_estimate"])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--skip-criterion", action="store_true", help="reuse the last criterion estimate"
    )
    args = parser.parse_args()
    base, plat = joints()
    h = 1.1
    q, v = poses(100_000)
    core = _core.Hexapod(base.tolist(), plat.tolist(), h, 1.0, 1.65, 0.6)
    want_l, want_r = reference(base, plat, h, q, v)
    got_l, got_r = core.actuators(q, v)
    err = max(float(np.abs(got_l - want_l).max()), float(np.abs(got_r - want_r).max()))
    print(f"core vs numpy reference: max |difference| {err:.2e} (lengths m, rates m/s)")
    assert err < 1e-12, err

    t0 = time.perf_counter()
    reference(base, plat, h, q, v)
    batch_ns = (time.perf_counter() - t0) / q.shape[0] * 1e9
    n_single = 5_000
    t0 = time.perf_counter()
    for k in range(n_single):
        reference(base, plat, h, q[k : k + 1], v[k : k + 1])
    single_ns = (time.perf_counter() - t0) / n_single * 1e9

    rust_ns = criterion_ns(args.skip_criterion)
    print(f"numpy reference, one pose per call:   {single_ns:10.0f} ns/pose")
    print(f"numpy reference, 100 000 poses batch: {batch_ns:10.1f} ns/pose")
    if rust_ns is None:
        print("criterion estimate missing (run without --skip-criterion)")
        return 1
    print(f"Rust core (criterion, one pose):      {rust_ns:10.1f} ns/pose")
    print(f"ratio: numpy per call / Rust = {single_ns / rust_ns:.0f}x, ", end="")
    print(f"numpy batched / Rust = {batch_ns / rust_ns:.1f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
