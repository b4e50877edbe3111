"""Structural checks of one ``AxisTable`` (docs/table-format.md), shared by writer and reader.

``check_axis`` raises ``TableError`` naming the axis, the array and what is wrong: wrong
dtype or shape, non-finite numbers, offsets that are not monotone or do not end at the array
length, region / constraint / node / leaf indices out of range, a tree that is not a proper
binary tree. ``tree_stats`` gives the tree depth and the exact worst-case number of
hyperplane tests of one query.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from mca_server.config import CUEING_AXES
from mca_server.errors import TableError
from mca_server.table.axis import ARRAY_FIELDS, AxisTable

#: numpy dtype (little-endian) of each dtype name of the format.
DTYPES: dict[str, np.dtype[Any]] = {
    "f64": np.dtype("<f8"),
    "u32": np.dtype("<u4"),
    "i32": np.dtype("<i4"),
    "u64": np.dtype("<u8"),
}
DTYPE_OF: dict[str, str] = dict(ARRAY_FIELDS)
MODELS = ("2dof", "1dof")
TRACKED = ("specific_force", "rate")
TILTS = ("pitch", "roll", None)


def expected_shapes(counts: dict[str, int]) -> dict[str, tuple[int, ...]]:
    """Shape of every array from the axis counts; ``active`` / ``leaf_regions`` are free (-1)."""
    n, m, nz, q = counts["n_theta"], counts["n_u"], counts["n_z"], counts["n_constraints"]
    r, nf, nn, nl = counts["n_regions"], counts["n_facets"], counts["n_nodes"], counts["n_leaves"]
    return {
        "H": (nz, nz),
        "F": (nz, n),
        "f": (nz,),
        "A": (q, nz),
        "b": (q,),
        "S": (q, n),
        "theta_min": (n,),
        "theta_max": (n,),
        "region_facet_offsets": (r + 1,),
        "facets": (nf, n + 1),
        "laws": (r, m, n + 1),
        "region_active_offsets": (r + 1,),
        "active": (-1,),
        "tree_hyperplanes": (nn, n + 1),
        "tree_children": (nn, 2),
        "leaf_offsets": (nl + 1,),
        "leaf_regions": (-1,),
        "leaf_facet_skip": (-1,),
        "neighbour_offsets": (-1,),
        "neighbours": (-1,),
    }


def counts_of(axis: AxisTable) -> dict[str, int]:
    """The counts the metadata declares for an axis, taken from its arrays."""
    return {
        "n_theta": len(axis.parameter_names),
        "n_u": len(axis.input_names),
        "n_z": int(axis.H.shape[0]) if axis.H.ndim else 0,
        "n_constraints": int(axis.A.shape[0]) if axis.A.ndim else 0,
        "n_regions": int(axis.region_facet_offsets.shape[0]) - 1,
        "n_facets": int(axis.facets.shape[0]) if axis.facets.ndim else 0,
        "n_nodes": int(axis.tree_hyperplanes.shape[0]) if axis.tree_hyperplanes.ndim else 0,
        "n_leaves": int(axis.leaf_offsets.shape[0]) - 1,
    }


def shape_str(shape: tuple[int, ...] | list[int]) -> str:
    return "[" + ", ".join(str(int(s)) for s in shape) + "]"


def check_axis(axis: AxisTable) -> None:
    """Raise ``TableError`` unless ``axis`` is a well-formed table axis."""
    where = f"axis '{axis.name}'"
    _check_fields(axis, where)
    counts = counts_of(axis)
    if counts["n_regions"] < 1:
        raise TableError(f"{where}: the table has no region (n_regions = 0)")
    if counts["n_leaves"] != counts["n_nodes"] + 1:
        raise TableError(
            f"{where}: n_leaves = {counts['n_leaves']} but a binary tree of "
            f"{counts['n_nodes']} nodes has {counts['n_nodes'] + 1} leaves"
        )
    shapes = expected_shapes(counts)
    for name, dtype in ARRAY_FIELDS:
        arr = getattr(axis, name)
        if not isinstance(arr, np.ndarray) or arr.dtype != DTYPES[dtype]:
            got = arr.dtype if isinstance(arr, np.ndarray) else type(arr).__name__
            raise TableError(f"{where}: array '{name}' has dtype {got}, expected {dtype}")
        want = shapes[name]
        if arr.shape != want and not (len(want) == 1 and want[0] == -1 and arr.ndim == 1):
            raise TableError(
                f"{where}: array '{name}' has shape {shape_str(arr.shape)}, expected "
                f"{shape_str(want).replace('-1', 'any')}"
            )
        if dtype == "f64" and not np.all(np.isfinite(arr)):
            bad = np.argwhere(~np.isfinite(arr))[0]
            raise TableError(
                f"{where}: array '{name}' holds a non-finite number "
                f"{float(arr[tuple(bad)])!r} at index {shape_str(list(bad))}"
            )
    if np.any(axis.theta_min > axis.theta_max):
        i = int(np.argmax(axis.theta_min > axis.theta_max))
        raise TableError(
            f"{where}: theta_min[{i}] = {float(axis.theta_min[i])!r} > theta_max[{i}] = "
            f"{float(axis.theta_max[i])!r}"
        )
    if counts["n_z"] < counts["n_u"]:
        raise TableError(f"{where}: n_z = {counts['n_z']} < n_u = {counts['n_u']}")
    _check_offsets(
        where,
        "region_facet_offsets",
        axis.region_facet_offsets,
        "facets",
        counts["n_facets"],
        nonempty=False,
    )
    _check_offsets(
        where,
        "region_active_offsets",
        axis.region_active_offsets,
        "active",
        int(axis.active.shape[0]),
        nonempty=False,
    )
    _check_offsets(
        where,
        "leaf_offsets",
        axis.leaf_offsets,
        "leaf_regions",
        int(axis.leaf_regions.shape[0]),
        nonempty=True,
    )
    _check_index(where, "active", axis.active, counts["n_constraints"], "constraint")
    _check_index(where, "leaf_regions", axis.leaf_regions, counts["n_regions"], "region")
    _check_tree(where, axis.tree_children, counts["n_nodes"], counts["n_leaves"])
    _check_skip(where, axis)
    _check_neighbours(where, axis)


def _check_fields(axis: AxisTable, where: str) -> None:
    if axis.name not in CUEING_AXES:
        raise TableError(f"{where}: name {axis.name!r} is not one of {', '.join(CUEING_AXES)}")
    if axis.model not in MODELS:
        raise TableError(f"{where}: model {axis.model!r} is not one of {', '.join(MODELS)}")
    if axis.tracked not in TRACKED:
        raise TableError(f"{where}: tracked {axis.tracked!r} is not one of {', '.join(TRACKED)}")
    if axis.tilt not in TILTS or (axis.model == "2dof") != (axis.tilt is not None):
        raise TableError(f"{where}: tilt {axis.tilt!r} does not fit model {axis.model!r}")
    allowed = (-1.0, 1.0) if axis.model == "2dof" else (-1.0, 0.0, 1.0)
    if axis.tilt_sign not in allowed:
        raise TableError(f"{where}: tilt_sign {axis.tilt_sign!r} is not one of {allowed}")
    if not (np.isfinite(axis.sample_time_s) and axis.sample_time_s > 0):
        raise TableError(f"{where}: sample_time_s {axis.sample_time_s!r} is not > 0")
    if not 1 <= axis.control_horizon <= axis.horizon:
        raise TableError(
            f"{where}: control_horizon {axis.control_horizon} not in [1, horizon = {axis.horizon}]"
        )
    for what, names in (
        ("parameter_names", axis.parameter_names),
        ("input_names", axis.input_names),
    ):
        if (
            not names
            or len(set(names)) != len(names)
            or not all(isinstance(s, str) and s for s in names)
        ):
            raise TableError(f"{where}: {what} {names!r} must be distinct non-empty strings")


def _check_offsets(
    where: str, name: str, offsets: Any, target: str, length: int, *, nonempty: bool
) -> None:
    if offsets[0] != 0:
        raise TableError(f"{where}: '{name}' starts at {int(offsets[0])}, expected 0")
    steps = np.diff(offsets.astype(np.int64))
    if np.any(steps < (1 if nonempty else 0)):
        i = int(np.argmax(steps < (1 if nonempty else 0)))
        kind = "strictly increasing (every leaf non-empty)" if nonempty else "monotone"
        raise TableError(
            f"{where}: '{name}' is not {kind}: [{i}] = {int(offsets[i])}, "
            f"[{i + 1}] = {int(offsets[i + 1])}"
        )
    if int(offsets[-1]) != length:
        raise TableError(
            f"{where}: '{name}' ends at {int(offsets[-1])} but '{target}' has {length} rows"
        )


def _check_index(where: str, name: str, values: Any, bound: int, what: str) -> None:
    if values.size and int(values.max()) >= bound:
        i = int(np.argmax(values >= bound))
        raise TableError(
            f"{where}: '{name}'[{i}] = {int(values[i])} is out of range: {what} index must "
            f"be < {bound}"
        )


def _check_tree(where: str, children: Any, n_nodes: int, n_leaves: int) -> None:
    """A proper binary tree rooted at node 0: every node and leaf has exactly one parent."""
    if children.size and (int(children.max()) >= n_nodes or int(children.min()) < -n_leaves):
        bad = (children >= n_nodes) | (children < -n_leaves)
        k, side = (int(v) for v in np.argwhere(bad)[0])
        raise TableError(
            f"{where}: 'tree_children'[{k}, {side}] = {int(children[k, side])} is out of range "
            f"(node index < {n_nodes}, leaf code >= {-n_leaves})"
        )
    parents = np.zeros(n_nodes, dtype=np.int64)
    leaf_refs = np.zeros(n_leaves, dtype=np.int64)
    flat = children.reshape(-1).astype(np.int64)
    np.add.at(parents, flat[flat >= 0], 1)
    np.add.at(leaf_refs, -flat[flat < 0] - 1, 1)
    if n_nodes and parents[0] != 0:
        raise TableError(f"{where}: 'tree_children' points back to the root node 0")
    if n_nodes > 1 and np.any(parents[1:] != 1):
        k = 1 + int(np.argmax(parents[1:] != 1))
        raise TableError(
            f"{where}: tree node {k} has {int(parents[k])} parents, expected exactly 1"
        )
    if n_nodes and np.any(leaf_refs != 1):
        j = int(np.argmax(leaf_refs != 1))
        raise TableError(
            f"{where}: tree leaf {j} is referenced {int(leaf_refs[j])} times, expected 1"
        )
    if n_nodes:
        leaf_depths(children, where)  # raises on a cycle not reachable from the root


def leaf_depths(children: Any, where: str = "tree") -> NDArray[np.int64]:
    """Depth (hyperplane tests from the root) of every leaf, level by level; raises if some
    node is not reachable from the root or is reached twice."""
    n_nodes = int(children.shape[0])
    n_leaves = n_nodes + 1
    depths = np.full(n_leaves, -1, dtype=np.int64)
    if n_nodes == 0:
        depths[0] = 0
        return depths
    frontier = np.array([0], dtype=np.int64)
    visited, depth = 0, 0
    while frontier.size:
        depth += 1
        visited += int(frontier.size)
        if visited > n_nodes:
            raise TableError(f"{where}: a tree node is reached twice (cycle)")
        kids = children[frontier].reshape(-1).astype(np.int64)
        depths[-kids[kids < 0] - 1] = depth
        frontier = kids[kids >= 0]
    if visited < n_nodes or np.any(depths < 0):
        raise TableError(f"{where}: {n_nodes - visited} tree nodes are not reachable from the root")
    return depths


def tree_stats(axis: AxisTable) -> tuple[int, int]:
    """(tree depth, max tests): deepest root-to-leaf path in hyperplane tests, and the exact
    worst case over leaves of that leaf's depth plus every facet of its candidate regions."""
    depths = leaf_depths(axis.tree_children, f"axis '{axis.name}'")
    facet_counts = np.diff(axis.region_facet_offsets.astype(np.int64))
    cum = np.concatenate(([0], np.cumsum(facet_counts[axis.leaf_regions.astype(np.int64)])))
    offsets = axis.leaf_offsets.astype(np.int64)
    leaf_facets = cum[offsets[1:]] - cum[offsets[:-1]]
    return int(depths.max()), int((depths + leaf_facets).max())


def _check_neighbours(where: str, axis: AxisTable) -> None:
    """The neighbour lists are absent, or one list per facet row (offsets from 0, monotone,
    ending at the list's length) naming regions in range (the core's check)."""
    offsets, regions = axis.neighbour_offsets, axis.neighbours
    if offsets.shape[0] == 0 and regions.shape[0] == 0:
        return
    rows = int(axis.facets.shape[0])
    o = offsets.astype(np.int64)
    if o.shape[0] != rows + 1 or o[0] != 0 or np.any(np.diff(o) < 0) or o[-1] != regions.shape[0]:
        raise TableError(
            f"{where}: array 'neighbour_offsets' must rise from 0 to {regions.shape[0]} in "
            f"{rows + 1} entries (one list per facet row)"
        )
    n_regions = int(axis.region_facet_offsets.shape[0]) - 1
    if regions.size and int(regions.max()) >= n_regions:
        raise TableError(f"{where}: array 'neighbours' names a region >= {n_regions}")


def _check_skip(where: str, axis: AxisTable) -> None:
    """``leaf_facet_skip`` is empty or one mask per ``leaf_regions`` entry, each naming only
    facets its region has (bit j < the region's facet count)."""
    skip = axis.leaf_facet_skip
    if skip.shape[0] == 0:
        return
    if skip.shape[0] != axis.leaf_regions.shape[0]:
        raise TableError(
            f"{where}: array 'leaf_facet_skip' has {skip.shape[0]} masks, expected 0 or one "
            f"per leaf_regions entry ({axis.leaf_regions.shape[0]})"
        )
    counts = np.diff(axis.region_facet_offsets.astype(np.int64))[axis.leaf_regions]
    room = np.where(
        counts >= 64, np.uint64(0), ~np.uint64(0) << np.minimum(counts, 63).astype(np.uint64)
    )
    bad = np.nonzero(skip & room)[0]
    if bad.size:
        k = int(bad[0])
        raise TableError(
            f"{where}: leaf_facet_skip[{k}] = {int(skip[k]):#x} names a facet its region "
            f"{int(axis.leaf_regions[k])} does not have ({int(counts[k])} facets)"
        )
