"""Hand-made region tables with a known partition, for binding and engine tests.

``grid_heave_table``: a 1-DOF ``heave`` axis over θ = [pos_m, vel_m_s, ref_m_s2] whose
regions are the cells of a k×k grid in (pos, vel) (ref spans its whole range). The tree cuts
only on pos, so each leaf lists the k cells of its column: a query does a tree descent and
then a candidate scan. With ``hole=True`` one cell is left out, so queries there take the
documented fallback (``inside = false``). Laws are seeded random affine maps, or the
stabilising ``u = −4·pos − 4·vel + ref`` everywhere with ``stable_law=True``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mca_server import config
from mca_server.table import file_format as table_io
from mca_server.table.axis import AxisTable

LO = np.array([-0.25, -0.5, -10.0])
HI = -LO
CONFIG = Path(__file__).parent / "golden" / "small.toml"  # heave 1dof, surge/sway washout


def grid_heave_table(
    k: int = 4, *, hole: bool = False, stable_law: bool = False, seed: int = 0
) -> AxisTable:
    rng = np.random.default_rng(seed)
    pos_cuts = np.linspace(LO[0], HI[0], k + 1)
    vel_cuts = np.linspace(LO[1], HI[1], k + 1)
    facets: list[list[float]] = []
    offsets = [0]
    laws = []
    leaf_regions: list[int] = []
    leaf_offsets = [0]
    region = 0
    for i in range(k):
        for j in range(k):
            if hole and (i, j) == (k // 2, k // 2):
                continue
            facets += [
                [1.0, 0.0, 0.0, pos_cuts[i + 1]],
                [-1.0, 0.0, 0.0, -pos_cuts[i]],
                [0.0, 1.0, 0.0, vel_cuts[j + 1]],
                [0.0, -1.0, 0.0, -vel_cuts[j]],
                [0.0, 0.0, 1.0, HI[2]],
                [0.0, 0.0, -1.0, -LO[2]],
            ]
            offsets.append(len(facets))
            if stable_law:
                laws.append([[-4.0, -4.0, 1.0, 0.0]])
            else:
                laws.append([list(rng.uniform(-5.0, 5.0, 4))])
            leaf_regions.append(region)
            region += 1
        leaf_offsets.append(len(leaf_regions))
    # Balanced tree over the k columns: node tests pos <= cut; leaves are columns.
    hyperplanes: list[list[float]] = []
    children: list[list[int]] = []

    def build(lo: int, hi: int) -> int:  # columns lo..hi-1 → child reference
        if hi - lo == 1:
            return -lo - 1
        mid = (lo + hi) // 2
        node = len(hyperplanes)
        hyperplanes.append([1.0, 0.0, 0.0, pos_cuts[mid]])
        children.append([0, 0])
        children[node] = [build(lo, mid), build(mid, hi)]
        return node

    build(0, k)
    return AxisTable(
        name="heave",
        model="1dof",
        tracked="specific_force",
        tilt=None,
        tilt_sign=0.0,
        sample_time_s=0.1,
        horizon=3,
        control_horizon=1,
        parameter_names=["pos_m", "vel_m_s", "ref_m_s2"],
        input_names=["acc_m_s2"],
        H=np.eye(1),
        F=np.zeros((1, 3)),
        f=np.zeros(1),
        A=np.array([[1.0], [-1.0]]),
        b=np.array([100.0, 100.0]),
        S=np.zeros((2, 3)),
        theta_min=LO.copy(),
        theta_max=HI.copy(),
        region_facet_offsets=np.array(offsets, dtype=np.uint32),
        facets=np.array(facets, dtype=np.float64),
        laws=np.array(laws, dtype=np.float64),
        region_active_offsets=np.zeros(region + 1, dtype=np.uint32),
        active=np.zeros(0, dtype=np.uint32),
        tree_hyperplanes=np.array(hyperplanes, dtype=np.float64).reshape(-1, 4),
        tree_children=np.array(children, dtype=np.int32).reshape(-1, 2),
        leaf_offsets=np.array(leaf_offsets, dtype=np.uint32),
        leaf_regions=np.array(leaf_regions, dtype=np.uint32),
    )


def write_grid_table(path: Path, **kwargs: object) -> Path:
    """Write ``grid_heave_table(**kwargs)`` with the small config; returns ``path``."""
    table_io.write(path, [grid_heave_table(**kwargs)], config.load(CONFIG))  # type: ignore[arg-type]
    return path
