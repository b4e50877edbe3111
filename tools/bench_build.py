"""Benchmark the offline build against PPOPT (and pdaqp if importable) in the same run.

For each case (axis, horizon N, control horizon Nc) this builds the mp-QP once, then

* mca: ``builder.build_axis`` (mp-QP exploration + tree + verification at 10 000 points),
  with the mp-QP time reported separately;
* PPOPT 1.6.12 (``pip install ppopt==1.6.12``): the same H, F, f, A, b, S with the box as
  ``A_t θ ≤ b_t``, by its combinatorial algorithm, in a child process with a timeout;
* pdaqp: tried once; reported as unavailable if it cannot be imported (it needs Julia);

and checks the coverage of both by sampling: at seeded random θ in the box, Clarabel decides
feasibility, and a feasible θ outside every region is a hole.

Usage: ``python tools/bench_build.py [--cases surge:5:2,heave:20:2] [--timeout 300]``
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import time
from typing import Any

import numpy as np

from mca_server import config
from mca_server.offline.axis_builder import build_axis
from mca_server.offline.problem import MpQp, build_problem
from mca_server.offline.qp import QpSolver

DEFAULT_CASES = "heave:5:2,heave:10:2,heave:20:2,surge:5:2,surge:10:2"


def _config(horizon: int, control_horizon: int) -> config.Config:
    text = config.default_text().replace("horizon = 10 ", f"horizon = {horizon} ")
    text = text.replace("control_horizon = 2", f"control_horizon = {control_horizon}")
    return config.loads(text)


def _samples(p: MpQp, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Random θ and whether Clarabel finds the QP feasible there."""
    rng = np.random.default_rng(seed)
    pts = rng.uniform(p.theta_min, p.theta_max, (n, p.n_theta))
    solver = QpSolver(p.H, p.A, tight=False)
    feas = np.array([solver.solve(p.F @ t + p.f, p.b + p.S @ t).status == "optimal" for t in pts])
    return pts, feas


def _ppopt_child(p: MpQp, pts: np.ndarray, feas: np.ndarray, out: Any) -> None:
    from ppopt.mp_solvers.solve_mpqp import mpqp_algorithm, solve_mpqp
    from ppopt.mpqp_program import MPQP_Program

    n = p.n_theta
    a_t = np.vstack([np.eye(n), -np.eye(n)])
    b_t = np.concatenate([p.theta_max, -p.theta_min]).reshape(-1, 1)
    prog = MPQP_Program(p.A, p.b.reshape(-1, 1), p.f.reshape(-1, 1), p.F, p.H, a_t, b_t, p.S)
    t0 = time.perf_counter()
    sol = solve_mpqp(prog, mpqp_algorithm.combinatorial)
    dt = time.perf_counter() - t0
    holes = sum(
        1 for t, f in zip(pts, feas, strict=True) if f and sol.get_region(t.reshape(-1, 1)) is None
    )
    out.put({"time_s": dt, "regions": len(sol.critical_regions), "holes": holes})


def run_ppopt(p: MpQp, pts: np.ndarray, feas: np.ndarray, timeout_s: float) -> dict[str, Any]:
    ctx = mp.get_context("fork")
    q: Any = ctx.Queue()
    proc = ctx.Process(target=_ppopt_child, args=(p, pts, feas, q))
    t0 = time.perf_counter()
    proc.start()
    proc.join(timeout_s)
    if proc.is_alive():
        proc.terminate()
        proc.join()
        return {
            "time_s": float("nan"),
            "regions": -1,
            "holes": -1,
            "note": f"timeout after {timeout_s:.0f} s",
        }
    if q.empty():
        return {
            "time_s": time.perf_counter() - t0,
            "regions": -1,
            "holes": -1,
            "note": f"failed (exit {proc.exitcode})",
        }
    res: dict[str, Any] = q.get()
    return res


def pdaqp_status() -> str:
    try:
        import pdaqp  # noqa: F401
    except Exception as exc:  # any import failure: report, do not crash the benchmark
        return f"unavailable ({type(exc).__name__}: {str(exc).splitlines()[0][:80]})"
    return "importable (not benchmarked)"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default=DEFAULT_CASES, help="axis:N:Nc,...")
    ap.add_argument("--timeout", type=float, default=300.0, help="PPOPT timeout per case (s)")
    ap.add_argument("--samples", type=int, default=5000, help="coverage samples per case")
    ap.add_argument("--no-ppopt", action="store_true")
    args = ap.parse_args()
    print(f"load average at start: {os.getloadavg()}")
    print(f"pdaqp: {pdaqp_status()}")
    rows = []
    for case in args.cases.split(","):
        axis, n_s, nc_s = case.split(":")
        cfg = _config(int(n_s), int(nc_s))
        p = build_problem(cfg, axis)
        pts, feas = _samples(p, args.samples, seed=123)
        t0, c0 = time.perf_counter(), time.process_time()
        table = build_axis(cfg, axis, verify_points=10_000)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        holes = sum(1 for t, f in zip(pts, feas, strict=True) if f and table.evaluate(t) is None)
        ours = {
            "time_s": wall,
            "cpu_s": cpu,
            "mpqp_s": table.extra["mpqp_time_s"],
            "regions": table.n_regions,
            "holes": holes,
            "depth": table.extra["tree_depth"],
            "max_tests": table.extra["max_tests"],
            "lps": table.extra["mpqp_lps"],
            "qps": table.extra["mpqp_qps"],
        }
        pp = (
            {"time_s": float("nan"), "regions": -1, "holes": -1, "note": "skipped"}
            if args.no_ppopt
            else run_ppopt(p, pts, feas, args.timeout)
        )
        rows.append((case, p.n_constraints, ours, pp))
        print(f"{case}: mca {ours}  ppopt {pp}", flush=True)
    print()
    print(
        f"{'case':>12} {'q':>4} | {'mca build s':>11} {'cpu s':>6} {'mp-QP s':>7} "
        f"{'regions':>7} {'holes':>5} {'depth':>5} {'tests':>5} | {'ppopt s':>8} "
        f"{'regions':>7} {'holes':>5} | {'ratio':>6}"
    )
    for case, q, o, pp in rows:
        ratio = pp["time_s"] / o["time_s"] if np.isfinite(pp["time_s"]) else float("nan")
        print(
            f"{case:>12} {q:>4} | {o['time_s']:>11.2f} {o['cpu_s']:>6.2f} {o['mpqp_s']:>7.2f} "
            f"{o['regions']:>7} {o['holes']:>5} {o['depth']:>5} {o['max_tests']:>5} | "
            f"{pp['time_s']:>8.2f} {pp['regions']:>7} {pp['holes']:>5} | {ratio:>6.1f}"
            + (f"  ({pp['note']})" if "note" in pp else "")
        )
    print("ratio = PPOPT time / mca build time (mca includes tree and 10 000-point verification)")
    print(f"load average at end: {os.getloadavg()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
