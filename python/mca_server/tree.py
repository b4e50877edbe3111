"""Point-location binary search tree over region hyperplanes (after Tøndel et al., 2003).

At each node, from a seeded sample of the facet hyperplanes of the node's regions, the one
that best balances the regions on its two sides is taken (minimise the larger side, then
the total). The side test is exact for convex polytopes given their vertices: a region is
listed left of ``h·θ ≤ c`` if ``min_v h·v < c − tol`` and right if ``max_v h·v > c + tol``,
so a region is in every leaf whose cell it intersects by more than ``SIDE_TOL``; a point of
a region within ``SIDE_TOL`` of a hyperplane is on the far side within ``INSIDE_TOL`` of the
neighbouring region there, which the leaf lists (or within that distance of the feasible
set's boundary). Regions touching a hyperplane are therefore not duplicated. A region whose
vertices are unknown (qhull failed) is listed on both sides.

Output: the flat arrays of ``docs/table-format.md`` (``tree_hyperplanes``, ``tree_children``,
``leaf_offsets``, ``leaf_regions``) plus depth, node count and ``max_tests``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

F64 = NDArray[np.float64]

SCORE_VERTICES = 8  # vertices per region used to score candidate hyperplanes
EXACT_CANDIDATES = 6  # best-scored candidates whose exact split is computed
DUP_LIMIT = 1.5  # a split may list at most this times the node's regions on its two sides
SIDE_TOL = 5e-10  # side-test margin (physical, unit-norm rows); < axis_table.INSIDE_TOL


@dataclass
class Tree:
    tree_hyperplanes: F64  # [n_nodes, n+1]
    tree_children: NDArray[np.int32]  # [n_nodes, 2]
    leaf_offsets: NDArray[np.uint32]  # [n_leaves + 1]
    leaf_regions: NDArray[np.uint32]
    depth: int
    n_nodes: int
    n_leaves: int
    max_tests: int
    max_leaf_regions: int


def build_tree(
    facets: list[F64],
    vertices: list[F64 | None],
    *,
    candidates: int = 400,
    seed: int = 0,
    max_depth: int = 64,
) -> Tree:
    """Tree over regions given their facets ([k, n+1] rows ``[a, c]``) and vertices."""
    n_regions = len(facets)
    if n_regions == 0:
        raise ValueError("no regions")
    n = facets[0].shape[1] - 1
    rng = np.random.default_rng(seed)
    n_facets = np.array([f.shape[0] for f in facets])
    # vertex store; regions without vertices get none and are sent to both sides
    has_v = np.array([v is not None and v.shape[0] > 0 for v in vertices])
    vlist = [v if v is not None else np.zeros((0, n)) for v in vertices]
    v_all = np.vstack(vlist) if any(has_v) else np.zeros((0, n))
    v_start = np.concatenate([[0], np.cumsum([v.shape[0] for v in vlist])])

    hyper: list[F64] = []
    children: list[list[int]] = []
    leaves: list[NDArray[np.int64]] = []
    leaf_depth: list[int] = []

    # a few vertices per region (the extremes along random directions) score candidates
    # cheaply; the exact extent over all vertices decides the chosen hyperplane
    sub_v = np.zeros((n_regions, SCORE_VERTICES, n))
    dirs = rng.normal(size=(n, SCORE_VERTICES // 2))
    for r in range(n_regions):
        if has_v[r]:
            v = vlist[r]
            proj = v @ dirs
            pick_v = np.concatenate([proj.argmin(axis=0), proj.argmax(axis=0)])
            sub_v[r] = v[pick_v]

    def extent(regs: NDArray[np.int64], h: F64) -> tuple[F64, F64]:
        """min and max of h·v over the vertices of each region: [len(regs), K]."""
        k = h.shape[0]
        lo = np.full((regs.shape[0], k), -np.inf)
        hi = np.full((regs.shape[0], k), np.inf)
        withv = has_v[regs]
        if withv.any():
            rv = regs[withv]
            idx = np.concatenate([np.arange(v_start[r], v_start[r + 1]) for r in rv])
            starts = np.concatenate([[0], np.cumsum(v_start[rv + 1] - v_start[rv])[:-1]])
            vals = v_all[idx] @ h[:, :n].T  # [verts, K]
            lo[withv] = np.minimum.reduceat(vals, starts, axis=0)
            hi[withv] = np.maximum.reduceat(vals, starts, axis=0)
        return lo, hi

    def approx_extent(regs: NDArray[np.int64], h: F64) -> tuple[F64, F64]:
        vals = sub_v[regs] @ h[:, :n].T  # [regs, S, K]
        lo, hi = vals.min(axis=1), vals.max(axis=1)
        lo[~has_v[regs]] = -np.inf
        hi[~has_v[regs]] = np.inf
        return lo, hi

    def sides(lo: F64, hi: F64, c: F64) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
        left = lo < c[None, :] - SIDE_TOL
        right = hi > c[None, :] + SIDE_TOL
        thin = ~(left | right)  # within SIDE_TOL of the hyperplane: list on both sides
        return left | thin, right | thin

    # iterative construction; each stack item: (regions, depth, parent, side)
    stack: list[tuple[NDArray[np.int64], int, int, int]] = [
        (np.arange(n_regions, dtype=np.int64), 0, -1, 0)
    ]
    while stack:
        regs, depth, parent, side = stack.pop()
        split = None
        if regs.shape[0] > 1 and depth < max_depth:
            pool = np.concatenate([facets[r] for r in regs])
            pick = (
                pool
                if pool.shape[0] <= candidates
                else pool[rng.choice(pool.shape[0], candidates, replace=False)]
            )
            n_here = regs.shape[0]
            left, right = sides(*approx_extent(regs, pick), pick[:, n])
            nl, nr = left.sum(axis=0), right.sum(axis=0)
            score = np.maximum(nl, nr) * (2 * n_here + 1) + nl + nr
            top = pick[np.argsort(score, kind="stable")[:EXACT_CANDIDATES]]
            left, right = sides(*extent(regs, top), top[:, n])
            nl, nr = left.sum(axis=0), right.sum(axis=0)
            worst = np.maximum(nl, nr)
            score = worst * (2 * n_here + 1) + nl + nr
            best = int(np.argmin(score))
            # progress: both sides smaller and bounded duplication (else the tree can grow
            # exponentially when every split only peels one region off)
            if worst[best] < n_here and nl[best] + nr[best] <= DUP_LIMIT * n_here:
                split = (top[best], regs[left[:, best]], regs[right[:, best]])
        if split is None:
            code = -len(leaves) - 1
            leaves.append(regs)
            leaf_depth.append(depth)
        else:
            code = len(hyper)
            hyper.append(split[0])
            children.append([0, 0])
            # push right first so the left subtree is numbered first (cosmetic)
            stack.append((split[2], depth + 1, code, 1))
            stack.append((split[1], depth + 1, code, 0))
        if parent >= 0:
            children[parent][side] = code

    n_nodes = len(hyper)
    n_leaves = len(leaves)
    tests = [d + int(n_facets[lv].sum()) for d, lv in zip(leaf_depth, leaves, strict=True)]
    offsets = np.concatenate([[0], np.cumsum([lv.shape[0] for lv in leaves])])
    return Tree(
        tree_hyperplanes=np.ascontiguousarray(
            np.array(hyper, dtype=np.float64).reshape(n_nodes, n + 1)
        ),
        tree_children=np.ascontiguousarray(np.array(children, dtype=np.int32).reshape(n_nodes, 2)),
        leaf_offsets=np.ascontiguousarray(offsets.astype(np.uint32)),
        leaf_regions=np.ascontiguousarray(np.concatenate(leaves).astype(np.uint32)),
        depth=max(leaf_depth),
        n_nodes=n_nodes,
        n_leaves=n_leaves,
        max_tests=max(tests),
        max_leaf_regions=max(lv.shape[0] for lv in leaves),
    )
