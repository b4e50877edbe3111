"""Build the explicit law of one axis: problem → mp-QP → tree (+ the walk's neighbour lists
for a table with a trend parameter) → verification → AxisTable."""

from __future__ import annotations

import time

import numpy as np

from mca_server.config import Config
from mca_server.offline.mpqp import solve_mpqp
from mca_server.offline.problem import build_problem
from mca_server.offline.reference_solves import start_references
from mca_server.offline.tree import (
    BIG_DUP_LIMIT,
    WALK_BIG_DUP_LIMIT,
    build_tree,
    neighbour_lists,
    order_for_queries,
)
from mca_server.offline.verify import verify_table
from mca_server.table.axis import AxisTable


def _u32(values: list[int]) -> np.ndarray:
    return np.ascontiguousarray(np.array(values, dtype=np.uint32))


def build_axis(
    cfg: Config,
    axis: str,
    *,
    progress: bool = False,
    verify_points: int = 10_000,
    seed: int = 0,
    verify_workers: int = 1,
) -> AxisTable:
    """The verified explicit law of ``axis``; raises ``BuildError`` if verification fails.

    ``verify_workers`` > 1 uses other processes (forked: call it from a process without
    threads): a helper computes region facets during the mp-QP, and the verification's
    Clarabel solves run in the background while the tree is built; the candidate order is
    counted on as many threads. The regions, laws and tree are the same for any value."""
    t0 = time.perf_counter()
    p = build_problem(cfg, axis)
    # progress bar when asked for, or automatically when stderr is a terminal
    # verify_workers > 1: a forked helper computes region facets meanwhile (same regions)
    sol = solve_mpqp(p, progress=True if progress else None, seed=seed, helper=verify_workers > 1)
    t_mpqp = time.perf_counter() - t0
    regions = sol.regions
    centres = np.array([r.centre for r in regions])
    # the verification's Clarabel solves need only the QP and the points: with
    # verify_workers > 1 they run in the background while the tree is built
    refs = start_references(
        p, n_points=verify_points, seed=seed + 1, extra_points=centres, workers=verify_workers
    )
    n, m = p.n_theta, p.n_u
    facet_counts = [r.facets.shape[0] for r in regions]
    active_counts = [len(r.active) for r in regions]
    t1 = time.perf_counter()
    # a table with a trend parameter (6-D, 4-D) is located by the walk from the last tick's
    # region (walk.rs); its tree only starts the walk, so it may stop at larger leaves
    walks = cfg.cueing[axis].reference_trend_s > 0.0
    tree = build_tree(
        [r.facets for r in regions],
        [r.vertices for r in regions],
        seed=seed,
        big_dup_limit=WALK_BIG_DUP_LIMIT if walks else BIG_DUP_LIMIT,
    )
    # candidates and facets in the order that makes typical queries cheapest
    order = order_for_queries(
        tree,
        [r.facets for r in regions],
        p.theta_min,
        p.theta_max,
        seed=seed,
        threads=max(1, verify_workers),
    )
    facets = [r.facets[k] for r, k in zip(regions, order.facet_order, strict=True)]
    t_tree = time.perf_counter() - t1
    empty = np.zeros(0, dtype=np.uint32)
    nb_offsets, nb = (
        neighbour_lists(facets, [r.vertices for r in regions], threads=max(1, verify_workers))
        if walks
        else (empty, empty)
    )
    t_walk = time.perf_counter() - t1 - t_tree
    f64 = np.float64
    table = AxisTable(
        name=axis,
        model=p.model,
        tracked=p.tracked,
        tilt=p.tilt,
        tilt_sign=float(p.tilt_sign),
        sample_time_s=p.sample_time_s,
        horizon=p.horizon,
        control_horizon=p.control_horizon,
        parameter_names=list(p.parameter_names),
        input_names=list(p.input_names),
        H=np.ascontiguousarray(p.H, dtype=f64),
        F=np.ascontiguousarray(p.F, dtype=f64),
        f=np.ascontiguousarray(p.f, dtype=f64),
        A=np.ascontiguousarray(p.A, dtype=f64),
        b=np.ascontiguousarray(p.b, dtype=f64),
        S=np.ascontiguousarray(p.S, dtype=f64),
        theta_min=np.ascontiguousarray(p.theta_min, dtype=f64),
        theta_max=np.ascontiguousarray(p.theta_max, dtype=f64),
        region_facet_offsets=_u32([0, *np.cumsum(facet_counts).tolist()]),
        facets=np.ascontiguousarray(np.vstack(facets), dtype=f64),
        laws=np.ascontiguousarray(
            np.stack([r.law for r in regions]).reshape(-1, m, n + 1), dtype=f64
        ),
        region_active_offsets=_u32([0, *np.cumsum(active_counts).tolist()]),
        active=_u32([i for r in regions for i in r.active]),
        tree_hyperplanes=tree.tree_hyperplanes,
        tree_children=tree.tree_children,
        leaf_offsets=tree.leaf_offsets,
        leaf_regions=order.leaf_regions,
        leaf_facet_skip=order.leaf_facet_skip,
        neighbour_offsets=nb_offsets,
        neighbours=nb,
    )
    rep = verify_table(
        table,
        n_points=verify_points,
        seed=seed + 1,
        extra_points=centres,
        input_scale=p.input_scale,
        references=refs,
    )
    table.extra = {
        "tree_depth": tree.depth,
        "max_tests": tree.max_tests,
        "n_nodes": tree.n_nodes,
        "n_leaves": tree.n_leaves,
        "max_leaf_regions": tree.max_leaf_regions,
        "n_constraints": p.n_constraints,
        "n_facets": int(sum(facet_counts)),
        "mpqp_time_s": t_mpqp,
        "tree_time_s": t_tree,
        **({"neighbour_time_s": t_walk, "neighbour_entries": int(nb.shape[0])} if walks else {}),
        **{f"mpqp_{k}": v for k, v in sol.stats.items()},
        **rep.as_dict(),
        "build_time_s": time.perf_counter() - t0,
    }
    return table
