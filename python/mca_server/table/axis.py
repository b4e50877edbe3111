"""The explicit law of one axis in memory: its mp-QP, regions, laws and point-location tree.

The arrays are exactly those of ``docs/table-format.md``; ``table_io`` writes and reads them
bit-exactly. ``locate`` and ``evaluate`` are the Python reference of the Rust hot path
(``mca_core::locate``): the same descent, the same tolerance, the same fallback.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

F64 = NDArray[np.float64]
U32 = NDArray[np.uint32]
U64 = NDArray[np.uint64]
I32 = NDArray[np.int32]

#: Tolerance of the region membership test ``a·θ ≤ c + INSIDE_TOL`` (same in Rust).
INSIDE_TOL = 1e-9

#: (name, dtype) of every array of an axis, in file order.
ARRAY_FIELDS: tuple[tuple[str, str], ...] = (
    ("H", "f64"),
    ("F", "f64"),
    ("f", "f64"),
    ("A", "f64"),
    ("b", "f64"),
    ("S", "f64"),
    ("theta_min", "f64"),
    ("theta_max", "f64"),
    ("region_facet_offsets", "u32"),
    ("facets", "f64"),
    ("laws", "f64"),
    ("region_active_offsets", "u32"),
    ("active", "u32"),
    ("tree_hyperplanes", "f64"),
    ("tree_children", "i32"),
    ("leaf_offsets", "u32"),
    ("leaf_regions", "u32"),
    ("leaf_facet_skip", "u64"),
    ("neighbour_offsets", "u32"),
    ("neighbours", "u32"),
)

#: Arrays a reader accepts as absent (empty when absent): ``leaf_facet_skip`` (format 1.1),
#: the neighbour lists of the walk (1.2; written only when not empty).
OPTIONAL_ARRAYS: frozenset[str] = frozenset({"leaf_facet_skip", "neighbour_offsets", "neighbours"})
#: Optional arrays the writer leaves out when empty (the file then reads as format 1.1).
WALK_ARRAYS: tuple[str, ...] = ("neighbour_offsets", "neighbours")


def dot_rows(rows: F64, theta: F64) -> F64:
    """``rows[:, :n] @ theta`` summed left to right without FMA, exactly as the Rust core.

    numpy's ``@`` goes through BLAS kernels whose summation order and FMA use depend on the
    CPU, so it is not bit-reproducible; this sequential form is, and it matches
    ``mca_core::locate`` bit for bit.
    """
    s = rows[:, 0] * theta[0]
    for i in range(1, theta.shape[0]):
        s = s + rows[:, i] * theta[i]
    return np.asarray(s, dtype=np.float64)


@dataclass
class MpQpArrays:
    """The parametric QP ``min ½zᵀHz + (Fθ+f)ᵀz s.t. Az ≤ b + Sθ`` over the box
    ``theta_min ≤ θ ≤ theta_max``: the problem the offline build solves (``MpQp``) and that
    every table axis stores with its solution (``AxisTable``)."""

    H: F64
    F: F64
    f: F64
    A: F64
    b: F64
    S: F64
    theta_min: F64
    theta_max: F64

    @property
    def n_theta(self) -> int:
        return int(self.theta_min.shape[0])

    @property
    def n_z(self) -> int:
        return int(self.H.shape[0])

    @property
    def n_constraints(self) -> int:
        return int(self.A.shape[0])


@dataclass
class AxisTable(MpQpArrays):
    """One axis of a region table. See docs/table-format.md for every field."""

    name: str
    model: str  # "2dof" | "1dof"
    tracked: str  # "specific_force" | "rate"
    tilt: str | None
    tilt_sign: float
    sample_time_s: float
    horizon: int
    control_horizon: int
    parameter_names: list[str]
    input_names: list[str]
    region_facet_offsets: U32
    facets: F64
    laws: F64
    region_active_offsets: U32
    active: U32
    tree_hyperplanes: F64
    tree_children: I32
    leaf_offsets: U32
    leaf_regions: U32
    # per leaf_regions entry: bit j = facet j of that candidate holds on the leaf's cell, so
    # the online scan may skip it for θ in the box (an optimisation; answers are the same)
    leaf_facet_skip: U64 = field(default_factory=lambda: np.zeros(0, dtype=np.uint64))
    # per facet row, the regions across it (the core's walk, crates/mca_core/src/walk.rs);
    # empty: the core locates with the tree alone
    neighbour_offsets: U32 = field(default_factory=lambda: np.zeros(0, dtype=np.uint32))
    neighbours: U32 = field(default_factory=lambda: np.zeros(0, dtype=np.uint32))
    extra: dict[str, Any] = field(default_factory=dict)  # tree_depth, max_tests, stats

    @property
    def n_u(self) -> int:
        return len(self.input_names)

    @property
    def n_regions(self) -> int:
        return int(self.region_facet_offsets.shape[0] - 1)

    @property
    def mpqp(self) -> dict[str, F64]:
        """The parametric QP ``min ½zᵀHz + (Fθ+f)ᵀz s.t. Az ≤ b + Sθ`` over the box."""
        return {
            "H": self.H,
            "F": self.F,
            "f": self.f,
            "A": self.A,
            "b": self.b,
            "S": self.S,
            "theta_min": self.theta_min,
            "theta_max": self.theta_max,
        }

    def region_facets(self, region: int) -> F64:
        lo, hi = self.region_facet_offsets[region], self.region_facet_offsets[region + 1]
        return self.facets[lo:hi]

    def region_active_set(self, region: int) -> list[int]:
        lo, hi = self.region_active_offsets[region], self.region_active_offsets[region + 1]
        return [int(i) for i in self.active[lo:hi]]

    def leaf_of(self, theta: F64) -> int:
        """Descend the tree to the leaf whose cell holds ``theta``."""
        if self.tree_hyperplanes.shape[0] == 0:
            return 0
        node = 0
        n = self.n_theta
        while True:
            row = self.tree_hyperplanes[node]
            go_left = float(dot_rows(row[None, :n], theta)[0]) <= row[n]
            child = int(self.tree_children[node, 0 if go_left else 1])
            if child < 0:
                return -child - 1
            node = child

    def locate(self, theta: F64) -> tuple[int, bool]:
        """(region, inside): the region holding ``theta``, or the fallback region (see docs)."""
        theta = np.asarray(theta, dtype=np.float64)
        leaf = self.leaf_of(theta)
        n = self.n_theta
        best, best_violation = -1, np.inf
        for r in self.leaf_regions[self.leaf_offsets[leaf] : self.leaf_offsets[leaf + 1]]:
            rows = self.region_facets(int(r))
            violation = float(np.max(dot_rows(rows, theta) - rows[:, n])) if len(rows) else -np.inf
            if violation <= INSIDE_TOL:
                return int(r), True
            if violation < best_violation:
                best, best_violation = int(r), violation
        return best, False

    def law_at(self, region: int, theta: F64) -> F64:
        law = self.laws[region]
        n = self.n_theta
        return np.asarray(dot_rows(law, theta) + law[:, n], dtype=np.float64)

    def evaluate(self, theta: F64) -> F64 | None:
        """First move ``u*(θ)``, or ``None`` where the mp-QP is infeasible (outside all regions)."""
        theta = np.asarray(theta, dtype=np.float64)
        if theta.shape != (self.n_theta,):
            raise ValueError(f"theta must have shape ({self.n_theta},), got {theta.shape}")
        if np.any(theta < self.theta_min) or np.any(theta > self.theta_max):
            return None
        region, inside = self.locate(theta)
        return self.law_at(region, theta) if inside else None
