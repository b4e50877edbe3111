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

A split is accepted only if both sides shrink and together list at most ``DUP_LIMIT`` times
the node's regions, ``BIG_DUP_LIMIT`` times for a node of more than ``BIG_NODE`` regions
(there the regions are slivers every hyperplane crosses; a deeper tree costs copies but cuts
the long candidate lists that made the tail of point location); nodes of fewer than
``MIN_SPLIT`` regions are leaves. The tree is grown in Rust (``mca_core::tree_build``, called
through ``_core.build_tree``; seeded and the same on every machine).
``order_for_queries`` then orders candidates (counted in Rust, ``mca_core::tree_order``, on
``order_samples(tree)`` seeded points) and facets and computes the cell masks (``leaf_facet_skip``,
on ``MASK_SAMPLES`` points); none of it changes an answer.

Output: the flat arrays of ``docs/table-format.md`` (``tree_hyperplanes``, ``tree_children``,
``leaf_offsets``, ``leaf_regions``, ``leaf_facet_skip``) plus depth, node count and
``max_tests``; ``neighbour_lists`` gives the walk's ``neighbour_offsets``, ``neighbours``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from mca_server import _core
from mca_server.table.axis import INSIDE_TOL

F64 = NDArray[np.float64]

CANDIDATES = 100  # facet hyperplanes sampled per node
DUP_LIMIT = 1.5  # a split may list at most this times the node's regions on its two sides,
BIG_NODE = 64  # or, at a node of more regions than this,
BIG_DUP_LIMIT = 2.5  # this times
MIN_SPLIT = 4  # nodes with fewer regions are leaves: ordered by hits, their first is the answer


#: The split rule of a tree that only starts the walk (tables with neighbour lists): at
#: ``BIG_DUP_LIMIT`` 2.5 a 6-D table's slivers are copied into most leaves and the tree does
#: not finish in minutes; 1.5 stops at larger leaves, searched only where the walk hands over.
WALK_BIG_DUP_LIMIT = 1.5
#: Tolerance of the neighbour lists: of a row matching another reversed, and of a vertex on
#: a facet's hyperplane.
NEIGHBOUR_TOL = 1e-7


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
    candidates: int = CANDIDATES,
    seed: int = 0,
    max_depth: int = 64,
    min_split: int = MIN_SPLIT,
    dup_limit: float = DUP_LIMIT,
    big_node: int = BIG_NODE,
    big_dup_limit: float = BIG_DUP_LIMIT,
) -> Tree:
    """Tree over regions given their facets ([k, n+1] rows ``[a, c]``) and vertices (built
    by ``mca_core::tree_build``, the algorithm of this module's docstring)."""
    if len(facets) == 0:
        raise ValueError("no regions")
    n = facets[0].shape[1] - 1
    n_facets = np.array([f.shape[0] for f in facets])
    vlist = [v if v is not None else np.zeros((0, n)) for v in vertices]
    if len(vlist) != len(facets):
        raise ValueError(f"{len(facets)} regions have facets, {len(vlist)} vertices")
    hyper, children, offsets, leaf_regions, leaf_depth = _core.build_tree(
        *_stacked(facets, n + 1),
        *_stacked(vlist, n),
        candidates=candidates,
        seed=seed,
        max_depth=max_depth,
        min_split=min_split,
        dup_limit=dup_limit,
        big_node=big_node,
        big_dup_limit=big_dup_limit,
    )
    sizes = np.diff(offsets)
    leaf_of_entry = np.repeat(np.arange(sizes.shape[0]), sizes)
    leaf_facets = np.bincount(
        leaf_of_entry, weights=n_facets[leaf_regions], minlength=sizes.shape[0]
    )
    return Tree(
        tree_hyperplanes=hyper,
        tree_children=children,
        leaf_offsets=offsets,
        leaf_regions=leaf_regions,
        depth=int(leaf_depth.max()),
        n_nodes=int(hyper.shape[0]),
        n_leaves=int(sizes.shape[0]),
        max_tests=int((leaf_depth + leaf_facets.astype(np.int64)).max()),
        max_leaf_regions=int(sizes.max()),
    )


def neighbour_lists(
    facets: list[F64], vertices: list[F64 | None], *, threads: int = 1
) -> tuple[NDArray[np.uint32], NDArray[np.uint32]]:
    """Per facet row (regions' ``facets`` stacked in the table's order), the regions across
    it: ``(neighbour_offsets, neighbours)`` (``mca_core::offline::neighbours``)."""
    n = facets[0].shape[1] - 1
    vlist = [v if v is not None else np.zeros((0, n)) for v in vertices]
    offsets, regions = _core.region_neighbours(
        *_stacked(facets, n + 1), *_stacked(vlist, n), tol=NEIGHBOUR_TOL, threads=threads
    )
    return offsets, regions


def _stacked(blocks: list[F64], width: int) -> tuple[F64, NDArray[np.uint32]]:
    """The row blocks of every region stacked (C order, float64) and the offsets where each
    starts, as the ``_core`` tree functions take them."""
    rows = np.vstack([np.zeros((0, width)), *blocks])
    counts = np.array([b.shape[0] for b in blocks], dtype=np.int64)
    offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.uint32)
    return np.ascontiguousarray(rows, dtype=np.float64), offsets


ORDER_SAMPLES_PER_LEAF = 64  # seeded points that order the candidates, per leaf of the tree
ORDER_SAMPLES_MAX = 4_000_000  # ... at most (~2 s on one core)
MASK_SAMPLES = 200_000  # seeded points whose leaves get cell masks (and check them)


def order_samples(tree: Tree) -> int:
    """Seeded points that order a tree's candidates: ``ORDER_SAMPLES_PER_LEAF`` per leaf (the
    2-DOF seed problem: 30 523 leaves, 1 953 472 points), at least ``MASK_SAMPLES``, at most
    ``ORDER_SAMPLES_MAX``."""
    return min(ORDER_SAMPLES_MAX, max(MASK_SAMPLES, ORDER_SAMPLES_PER_LEAF * tree.n_leaves))


@dataclass
class QueryOrder:
    """Orders that make typical queries cheap; neither changes any answer."""

    leaf_regions: NDArray[np.uint32]  # each leaf's candidates, most often the answer first
    facet_order: list[NDArray[np.int64]]  # per region: its facets, most often violated first
    leaf_facet_skip: NDArray[np.uint64]  # per leaf_regions entry: facets the cell implies


def order_for_queries(
    tree: Tree,
    facets: list[F64],
    theta_min: F64,
    theta_max: F64,
    *,
    samples: int | None = None,
    mask_samples: int = MASK_SAMPLES,
    seed: int = 0,
    threads: int = 1,
) -> QueryOrder:
    """Orders and masks that make typical queries cheap, from seeded θ uniform in the box.

    The online scan (``mca_core::locate``, two passes) stops testing a candidate at its first
    violated facet and stops the leaf at the first candidate containing θ. So: each leaf
    lists the candidate that most often holds θ first (``_core.order_candidates``, from
    ``samples`` points, by default ``order_samples(tree)``: 64 per leaf);
    each leaf candidate gets the mask of its facets implied by the leaf's cell
    (``cell_implied``, on ``mask_samples`` points: never tested there for θ in the box);
    each region lists first the facets that its busiest leaf must test, the one that most
    often rejects a query first, then those that leaf skips, then its box facets
    (``box_implied``; skipped for θ in the box): the rows a query reads are then contiguous.
    None of this changes an answer: the answer is the first containing candidate in stored
    order, and a point on a facet shared by two candidates gets either law (the law is
    continuous). The fallback's ties are broken by the new order (docs/table-format.md)."""
    n = theta_min.shape[0]
    stacked, offsets = _stacked(facets, n + 1)
    leaf_regions, hits, rejects_all = _core.order_candidates(
        stacked,
        offsets,
        np.ascontiguousarray(theta_min, dtype=np.float64),
        np.ascontiguousarray(theta_max, dtype=np.float64),
        np.ascontiguousarray(tree.tree_hyperplanes, dtype=np.float64).reshape(-1, n + 1),
        np.ascontiguousarray(tree.tree_children, dtype=np.int32).reshape(-1, 2),
        np.ascontiguousarray(tree.leaf_offsets, dtype=np.uint32),
        np.ascontiguousarray(tree.leaf_regions, dtype=np.uint32),
        samples=order_samples(tree) if samples is None else samples,
        seed=seed,
        threads=threads,
    )
    rejects = np.split(rejects_all, offsets[1:-1].astype(np.int64))
    busiest = _busiest_entries(leaf_regions, hits, len(facets))
    rng = np.random.default_rng(seed)
    pts = rng.uniform(theta_min, theta_max, size=(mask_samples, n))
    leaf = _leaf_of_many(tree, pts)
    by_leaf = np.argsort(leaf, kind="stable")
    bounds = np.searchsorted(leaf[by_leaf], np.arange(tree.n_leaves + 1))
    implied = cell_implied(tree, leaf_regions, facets, theta_min, theta_max, pts[by_leaf], bounds)
    facet_order = []
    for r, f in enumerate(facets):
        in_busiest = implied.get(int(busiest[r]), np.zeros(f.shape[0], dtype=bool))
        most_first = -rejects[r].astype(np.int64)
        facet_order.append(
            np.lexsort((most_first, in_busiest, box_implied(f, theta_min, theta_max)))
        )
    skip = np.zeros(leaf_regions.shape[0], dtype=np.uint64)
    for k, mask in implied.items():
        positions = np.flatnonzero(mask[facet_order[int(leaf_regions[k])]])
        positions = positions[positions < 64].astype(np.uint64)
        if positions.size:
            skip[k] = np.bitwise_or.reduce(np.left_shift(np.uint64(1), positions))
    return QueryOrder(np.ascontiguousarray(leaf_regions), facet_order, skip)


def _busiest_entries(
    leaf_regions: NDArray[np.uint32], hits: NDArray[np.uint64], n_regions: int
) -> NDArray[np.int64]:
    """Per region, the ``leaf_regions`` entry that holds the most samples (the first such;
    −1 for a region that holds none)."""
    busiest = np.full(n_regions, -1, dtype=np.int64)
    held = np.flatnonzero(hits > 0)
    # entries by region, most hits first, then by position: the first of each region wins
    order = held[np.lexsort((held, -hits[held].astype(np.int64), leaf_regions[held]))]
    regions = leaf_regions[order]
    first = np.ones(order.shape[0], dtype=bool)
    first[1:] = regions[1:] != regions[:-1]
    busiest[regions[first]] = order[first]
    return busiest


SKIP_MARGIN = 1e-10  # a facet is implied by a cell if its value at every cell vertex is ≤ this


def cell_implied(
    tree: Tree,
    leaf_regions: NDArray[np.uint32],
    facets: list[F64],
    theta_min: F64,
    theta_max: F64,
    pts_by_leaf: F64,
    bounds: NDArray[np.int64],
) -> dict[int, NDArray[np.bool_]]:
    """Per ``leaf_regions`` entry k, the facets of that candidate that hold on the whole cell
    of the leaf (its path half-spaces and the box): ``max_v a·v − c ≤ SKIP_MARGIN`` over the
    cell's vertices (qhull, from a sampled interior point). For θ of the box in that cell the
    computed value is then at most SKIP_MARGIN plus rounding, below INSIDE_TOL, so the online
    scan need not test them. Only leaves holding a sample are done (the others hold a
    negligible share of the box and test every facet). Each result is checked on the
    samples of its leaf; one a sample contradicts is dropped (a qhull failure)."""
    from scipy.spatial import HalfspaceIntersection, QhullError

    n = theta_min.shape[0]
    mid, half = 0.5 * (theta_min + theta_max), 0.5 * (theta_max - theta_min)
    box = np.vstack(
        [np.hstack([np.eye(n), theta_max[:, None]]), np.hstack([-np.eye(n), -theta_min[:, None]])]
    )
    offsets = tree.leaf_offsets.astype(np.int64)
    out: dict[int, NDArray[np.bool_]] = {}
    cells = leaf_cells(tree, n)
    for j in np.flatnonzero(np.diff(bounds)):  # the leaves holding a sample
        cell, here = cells[j], pts_by_leaf[bounds[j] : bounds[j + 1]]
        rows = np.vstack([cell, box])
        slack = rows[:, n][None, :] - here @ rows[:, :n].T
        inner = np.nonzero(slack.min(axis=1) > 1e-9)[0]
        if inner.size == 0:
            continue
        a, c = rows[:, :n] * half, rows[:, n] - rows[:, :n] @ mid  # in [-1, 1]^n
        scale = np.linalg.norm(a, axis=1)
        try:
            hs = HalfspaceIntersection(
                np.hstack([a / scale[:, None], -(c / scale)[:, None]]),
                (here[inner[0]] - mid) / half,
            )
        except (QhullError, ValueError):
            continue
        verts = hs.intersections * half + mid
        for k in range(offsets[j], offsets[j + 1]):
            f = facets[int(leaf_regions[k])]
            implied = (verts @ f[:, :n].T - f[:, n]).max(axis=0) <= SKIP_MARGIN
            if implied.any() and not np.any(here @ f[implied, :n].T - f[implied, n] > INSIDE_TOL):
                out[k] = implied
    return out


def leaf_cells(tree: Tree, n_theta: int) -> list[F64]:
    """Per leaf, the rows ``[a, c]`` (``a·θ ≤ c``) of its root-to-leaf path: left of node
    k is ``h·θ ≤ c``, right is ``h·θ > c`` (closed here as ``−h·θ ≤ −c``)."""
    cells: list[F64] = [np.zeros((0, n_theta + 1))] * tree.n_leaves
    if tree.n_nodes == 0:
        return cells
    stack: list[tuple[int, list[F64]]] = [(0, [])]
    while stack:
        k, path = stack.pop()
        h = tree.tree_hyperplanes[k]
        for side, row in ((0, h), (1, -h)):
            child = int(tree.tree_children[k, side])
            if child < 0:
                cells[-child - 1] = np.array([*path, row])
            else:
                stack.append((child, [*path, row]))
    return cells


def box_implied(rows: F64, theta_min: F64, theta_max: F64) -> NDArray[np.bool_]:
    """Rows ``[a, c]`` that every θ of the box satisfies as computed: one nonzero ``a_i``
    (the left-to-right dot product is then exactly ``a_i·θ_i``) and ``a_i·far − c ≤
    INSIDE_TOL`` at the far end of the box. Listed last in each region, they are skipped by
    the online scan for θ inside the box (``mca_core::table``, the same test)."""
    n = theta_min.shape[0]
    a = rows[:, :n]
    single = np.count_nonzero(a, axis=1) == 1
    i = np.argmax(a != 0, axis=1)
    ai = a[np.arange(rows.shape[0]), i]
    far = np.where(ai > 0, theta_max[i], theta_min[i])
    return np.asarray(single & (ai * far - rows[:, n] <= INSIDE_TOL))


def _leaf_of_many(tree: Tree, pts: F64) -> NDArray[np.int64]:
    """The leaf of every row of ``pts`` (the descent of ``AxisTable.leaf_of``, vectorised;
    a point exactly on a hyperplane may differ in rounding, which only affects the order)."""
    n = pts.shape[1]
    leaf = np.zeros(pts.shape[0], dtype=np.int64)
    if tree.n_nodes == 0:
        return leaf
    node = np.zeros(pts.shape[0], dtype=np.int64)
    active = np.arange(pts.shape[0])
    while active.size:
        h = tree.tree_hyperplanes[node[active]]
        left = np.einsum("ij,ij->i", h[:, :n], pts[active]) <= h[:, n]
        child = tree.tree_children[node[active], np.where(left, 0, 1)].astype(np.int64)
        done = child < 0
        leaf[active[done]] = -child[done] - 1
        node[active[~done]] = child[~done]
        active = active[~done]
    return leaf
