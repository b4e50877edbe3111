"""Point-location tree: the same region as a linear scan; flat arrays as docs/table-format.md."""

from __future__ import annotations

import numpy as np
import pytest

from mca_server import _core, config
from mca_server.errors import InputError
from mca_server.offline.axis_builder import build_axis
from mca_server.offline.mpqp import solve_mpqp
from mca_server.offline.problem import build_problem
from mca_server.offline.tree import build_tree, order_for_queries, order_samples
from mca_server.table.axis import INSIDE_TOL


@pytest.fixture(scope="module")
def yaw_table():
    return build_axis(config.default(), "yaw", verify_points=500, seed=0)


def _scan(table, theta):
    """Linear scan over every region (reference for the tree)."""
    n = table.n_theta
    hits = []
    for r in range(table.n_regions):
        rows = table.region_facets(r)
        if np.max(rows[:, :n] @ theta - rows[:, n]) <= INSIDE_TOL:
            hits.append(r)
    return hits


def test_arrays_follow_the_table_format(yaw_table):
    t = yaw_table
    n = t.n_theta
    assert t.tree_hyperplanes.dtype == np.float64 and t.tree_hyperplanes.shape[1] == n + 1
    assert t.tree_children.dtype == np.int32 and t.tree_children.shape[1] == 2
    assert t.leaf_offsets.dtype == np.uint32 and t.leaf_regions.dtype == np.uint32
    n_nodes = t.tree_hyperplanes.shape[0]
    n_leaves = t.leaf_offsets.shape[0] - 1
    assert n_leaves == n_nodes + 1  # a full binary tree
    assert np.all(np.diff(t.leaf_offsets.astype(np.int64)) > 0)  # every leaf non-empty
    assert t.leaf_offsets[-1] == t.leaf_regions.shape[0]
    assert t.leaf_regions.max() < t.n_regions
    kids = t.tree_children
    assert np.all(kids[kids >= 0] < n_nodes) and np.all(-kids[kids < 0] - 1 < n_leaves)
    for arr in (t.tree_hyperplanes, t.tree_children, t.leaf_offsets, t.leaf_regions):
        assert arr.flags["C_CONTIGUOUS"]
    assert t.extra["tree_depth"] >= 1 and t.extra["max_tests"] >= t.extra["tree_depth"]
    assert t.extra["n_nodes"] == n_nodes


def test_tree_finds_the_region_of_a_linear_scan(yaw_table):
    t = yaw_table
    rng = np.random.default_rng(5)
    checked = 0
    for theta in rng.uniform(t.theta_min, t.theta_max, (3000, t.n_theta)):
        hits = _scan(t, theta)
        region, inside = t.locate(theta)
        if hits:
            checked += 1
            assert inside and region in hits, f"θ={theta}"
        else:
            assert not inside  # outside the feasible set: fallback region, inside = False
            assert 0 <= region < t.n_regions
    assert checked > 2500


def test_max_tests_is_a_work_bound(yaw_table):
    t = yaw_table
    n_facets = np.diff(t.region_facet_offsets.astype(np.int64))
    # depth of each leaf by walking the tree
    depth = {}
    stack = [(0, 0)]
    while stack:
        node, d = stack.pop()
        for child in t.tree_children[node]:
            if child < 0:
                depth[int(-child - 1)] = d + 1
            else:
                stack.append((int(child), d + 1))
    worst = max(
        depth[j] + int(n_facets[t.leaf_regions[t.leaf_offsets[j] : t.leaf_offsets[j + 1]]].sum())
        for j in depth
    )
    assert worst == t.extra["max_tests"]
    assert max(depth.values()) == t.extra["tree_depth"]


def test_single_region_has_no_nodes():
    facets = [np.array([[1.0, 1.0], [-1.0, 1.0]])]
    tree = build_tree(facets, [np.array([[-1.0], [1.0]])])
    assert tree.n_nodes == 0 and tree.n_leaves == 1
    assert tree.leaf_regions.tolist() == [0]


def test_regions_without_vertices_go_to_both_sides():
    # intervals [-1, 0], [0, 1], [1, 2]; the middle one has no vertex list (qhull fallback)
    facets = [
        np.array([[1.0, 0.0], [-1.0, 1.0]]),
        np.array([[1.0, 1.0], [-1.0, 0.0]]),
        np.array([[1.0, 2.0], [-1.0, -1.0]]),
    ]
    vertices = [np.array([[-1.0], [0.0]]), None, np.array([[1.0], [2.0]])]
    tree = build_tree(facets, vertices, min_split=2)
    assert tree.n_nodes >= 1
    leaves = [
        tree.leaf_regions[tree.leaf_offsets[j] : tree.leaf_offsets[j + 1]].tolist()
        for j in range(tree.n_leaves)
    ]
    assert all(1 in leaf for leaf in leaves)


def test_two_dof_tree_matches_scan():
    text = (
        config.default_text()
        .replace("horizon = 10 ", "horizon = 3 ")
        .replace("control_horizon = 2", "control_horizon = 1")
    )
    p = build_problem(config.loads(text), "surge")
    sol = solve_mpqp(p, progress=False)
    tree = build_tree([r.facets for r in sol.regions], [r.vertices for r in sol.regions])
    facets = np.vstack([r.facets for r in sol.regions])
    starts = np.cumsum([0] + [r.facets.shape[0] for r in sol.regions[:-1]])
    rng = np.random.default_rng(6)
    n = p.n_theta
    for theta in rng.uniform(p.theta_min, p.theta_max, (3000, n)):
        worst = np.maximum.reduceat(facets[:, :n] @ theta - facets[:, n], starts)
        hits = set(np.nonzero(worst <= INSIDE_TOL)[0].tolist())
        node = 0
        leaf = 0
        if tree.n_nodes:
            while True:
                row = tree.tree_hyperplanes[node]
                child = tree.tree_children[node, 0 if row[:n] @ theta <= row[n] else 1]
                if child < 0:
                    leaf = -child - 1
                    break
                node = child
        cands = set(
            tree.leaf_regions[tree.leaf_offsets[leaf] : tree.leaf_offsets[leaf + 1]].tolist()
        )
        assert not hits or hits & cands, f"θ={theta}: regions {hits} not in leaf {cands}"


def _square_halves() -> tuple[list[np.ndarray], list[np.ndarray]]:
    """[0, 1]² cut at x = 0.5 into two regions (facets: the cut, then the box sides)."""
    left = np.array([[1.0, 0.0, 0.5], [-1.0, 0.0, 0.0], [0.0, 1.0, 1.0], [0.0, -1.0, 0.0]])
    right = np.array([[-1.0, 0.0, -0.5], [1.0, 0.0, 1.0], [0.0, 1.0, 1.0], [0.0, -1.0, 0.0]])
    corners = np.array([[0.0, 0.0], [0.5, 0.0], [0.0, 1.0], [0.5, 1.0]])
    return [left, right], [corners, corners + np.array([0.5, 0.0])]


def test_query_order_masks_the_facets_each_cell_implies():
    """Two half squares split at x = 0.5: in each leaf the cell is the candidate itself, so
    every facet of it is implied (all four bits); box facets are listed last in each region;
    the candidates are those of the tree, reordered only within their leaf."""
    facets, vertices = _square_halves()
    tree = build_tree(facets, vertices, min_split=2)
    assert tree.n_nodes == 1
    lo, hi = np.zeros(2), np.ones(2)
    order = order_for_queries(tree, facets, lo, hi, samples=2000, mask_samples=2000, seed=3)
    assert sorted(order.leaf_regions.tolist()) == sorted(tree.leaf_regions.tolist())
    assert order.leaf_facet_skip.tolist() == [0b1111, 0b1111]
    for k in order.facet_order:
        assert k[0] == 0  # the cut first: the only facet a box point can violate
    # A third region sharing the left cell: its cut x ≤ 0.25 is not implied by the cell.
    quarter = np.array([[1.0, 0.0, 0.25], [-1.0, 0.0, 0.0], [0.0, 1.0, 1.0], [0.0, -1.0, 0.0]])
    tree.leaf_regions = np.array([0, 2, 1], dtype=np.uint32)
    tree.leaf_offsets = np.array([0, 2, 3], dtype=np.uint32)
    order = order_for_queries(
        tree, [*facets, quarter], lo, hi, samples=2000, mask_samples=2000, seed=3
    )
    masks = dict(zip(order.leaf_regions.tolist(), order.leaf_facet_skip.tolist(), strict=True))
    cut = int(np.flatnonzero(order.facet_order[2] == 0)[0])
    assert masks[0] == 0b1111 and masks[2] == 0b1111 & ~(1 << cut)


def test_each_leaf_lists_first_the_candidate_holding_most_queries():
    """One leaf listing a thin strip (x ≤ 0.1) before the rest of the square: the rest holds
    ~90 % of the samples and comes first; the counts are those of the samples, the same on
    any number of threads; the cut x = 0.1 then rejects the samples that reach the strip."""
    strip = np.array([[1.0, 0.0, 0.1], [-1.0, 0.0, 0.0], [0.0, 1.0, 1.0], [0.0, -1.0, 0.0]])
    rest = np.array([[-1.0, 0.0, -0.1], [1.0, 0.0, 1.0], [0.0, 1.0, 1.0], [0.0, -1.0, 0.0]])
    stacked = np.vstack([strip, rest])
    offsets = np.array([0, 4, 8], dtype=np.uint32)
    lo, hi = np.zeros(2), np.ones(2)
    args = (
        stacked,
        offsets,
        lo,
        hi,
        np.zeros((0, 3)),
        np.zeros((0, 2), dtype=np.int32),
        np.array([0, 2], dtype=np.uint32),
        np.array([0, 1], dtype=np.uint32),
    )
    regions, hits, rejects = _core.order_candidates(*args, samples=20_000, seed=1, threads=1)
    assert regions.tolist() == [1, 0]
    assert hits.sum() == 20_000 and abs(hits[1] / 20_000 - 0.1) < 0.01
    # in the new order `rest` is scanned first: its x ≥ 0.1 rejects what the strip holds
    assert rejects.tolist() == [0, 0, 0, 0, hits[1], 0, 0, 0]
    again = _core.order_candidates(*args, samples=20_000, seed=1, threads=3)
    assert all(np.array_equal(a, b) for a, b in zip(again, (regions, hits, rejects), strict=True))
    with pytest.raises(InputError, match="leaf region 5"):
        _core.order_candidates(
            *args[:7], np.array([0, 5], dtype=np.uint32), samples=10, seed=1, threads=1
        )
    with pytest.raises(InputError, match="samples 4294967296"):
        _core.order_candidates(*args, samples=2**32, seed=1, threads=1)
    with pytest.raises(InputError, match="columns"):
        _core.order_candidates(
            stacked, offsets, lo, hi, np.zeros((1, 2)), *args[5:], samples=10, seed=1, threads=1
        )


def test_the_order_takes_64_samples_per_leaf_within_bounds():
    facets, vertices = _square_halves()
    tree = build_tree(facets, vertices, min_split=2)
    assert order_samples(tree) == 200_000  # 2 leaves: the floor
    tree.n_leaves = 30_523
    assert order_samples(tree) == 64 * 30_523
    tree.n_leaves = 10**6
    assert order_samples(tree) == 4_000_000


def test_the_rust_builder_rejects_malformed_input_by_name():
    facets = np.array([[1.0, 0.0], [-1.0, 1.0]])
    vertices = np.array([[-1.0], [0.0]])
    kw = dict(
        candidates=10,
        seed=0,
        max_depth=8,
        min_split=2,
        dup_limit=1.5,
        big_node=64,
        big_dup_limit=2.5,
    )
    ok = np.array([0, 2], dtype=np.uint32)
    with pytest.raises(InputError, match="facet_offsets must rise from 0 to 2"):
        _core.build_tree(facets, np.array([0, 3], dtype=np.uint32), vertices, ok, **kw)
    with pytest.raises(InputError, match="finite"):
        _core.build_tree(facets * np.nan, ok, vertices, ok, **kw)
    with pytest.raises(InputError, match="columns"):
        _core.build_tree(facets, ok, np.zeros((2, 3)), ok, **kw)
    with pytest.raises(InputError, match="dup_limit"):
        _core.build_tree(facets, ok, vertices, ok, **{**kw, "dup_limit": 0.9})
    with pytest.raises(ValueError, match="no regions"):
        build_tree([], [])


def test_the_tree_is_seeded():
    p = build_problem(config.default(), "yaw")
    sol = solve_mpqp(p, progress=False)
    facets, vertices = [r.facets for r in sol.regions], [r.vertices for r in sol.regions]
    a, b = build_tree(facets, vertices, seed=3), build_tree(facets, vertices, seed=3)
    assert np.array_equal(a.tree_hyperplanes, b.tree_hyperplanes)
    assert np.array_equal(a.leaf_regions, b.leaf_regions)
