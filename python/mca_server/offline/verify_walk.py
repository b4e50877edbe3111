"""Verification of the walk (``crates/mca_core/src/walk.rs``) on a written table: for every
axis with neighbour lists, the Rust core walks a seeded sequence of θ that jumps by 0.1 % to
100 % of the box and must find, at every θ, a region holding it exactly where the tree does,
with the same first move there (the law is continuous across shared boundaries). Run by
``table_builder.build_to_file`` on the file before it replaces the target: a table whose
lists miss a neighbour is not written."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from mca_server import _core
from mca_server.errors import BuildError
from mca_server.table.axis import INSIDE_TOL, AxisTable

F64 = NDArray[np.float64]

WALK_POINTS = 20_000  # θ of the seeded sequence, per axis
LAW_TOL = 1e-7  # first moves of the walk's and the tree's regions, relative to the largest


def jumpy_sequence(axis: AxisTable, n: int, seed: int) -> F64:
    """``n`` θ in the box from its centre, each a step of 10^U(−3, 0) of the half box (a
    uniform direction per entry) from the last, clipped: slow drifts and jumps. Seeded."""
    rng = np.random.default_rng(seed)
    lo, hi = axis.theta_min, axis.theta_max
    half = 0.5 * (hi - lo)
    theta = 0.5 * (hi + lo)
    out = np.empty((n, axis.n_theta))
    for k in range(n):
        scale = 10.0 ** rng.uniform(-3.0, 0.0)
        theta = np.clip(theta + scale * half * rng.uniform(-1.0, 1.0, axis.n_theta), lo, hi)
        out[k] = theta
    return out


def holds(axis: AxisTable, region: int, theta: F64) -> bool:
    """Whether ``region`` of ``axis`` holds θ (every facet within ``INSIDE_TOL``)."""
    rows = axis.region_facets(region)
    return bool(np.max(rows[:, :-1] @ theta - rows[:, -1]) <= INSIDE_TOL)


def verify_walk(path: Path, tables: list[AxisTable], *, seed: int = 0) -> int:
    """Walk every axis of ``path`` that has neighbour lists (the module's check); the θ
    checked. Raises ``BuildError`` naming the first θ that fails."""
    core = _core.Table(str(path))
    checked = 0
    for axis in tables:
        if axis.neighbour_offsets.size == 0:
            continue
        thetas = np.ascontiguousarray(jumpy_sequence(axis, WALK_POINTS, seed))
        u_walk, r_walk, in_walk, _ = core.walk_many(axis.name, thetas)
        u_tree, _, in_tree, _ = core.evaluate_many(axis.name, thetas)
        scale = 1.0 + float(np.abs(u_tree).max())
        for k in range(thetas.shape[0]):
            inside = holds(axis, int(r_walk[k]), thetas[k])
            off = float(np.abs(u_walk[k] - u_tree[k]).max())
            if in_walk[k] != in_tree[k] or (in_walk[k] and (not inside or off > LAW_TOL * scale)):
                raise BuildError(
                    f"axis '{axis.name}': walk verification failed at θ={thetas[k].tolist()}: "
                    f"walk region {int(r_walk[k])} inside={bool(in_walk[k])} (holds θ: "
                    f"{inside}), tree inside={bool(in_tree[k])}, first moves {off:.3g} apart"
                )
        checked += thetas.shape[0]
    return checked
