"""A hand-solved 1-parameter mp-QP as an ``AxisTable`` (golden file ``toy.mcat`` and tests).

The axis is called ``yaw`` (axis names are the cueing axes; a 1-DOF ``rate`` axis fits best),
but it is not a yaw law: it has one parameter ``theta`` and one input ``u``.

    min_z ½z² − θz   s.t.   z ≤ 1,   −z ≤ 1,   −z ≤ 1.5 − θ     over   θ ∈ [−3, 3]

Unconstrained ``z* = θ``. Solved by hand:

- region 0, θ ∈ [−1, 1]:   u = θ,  no active constraint;
- region 1, θ ∈ [1, 2.5]:  u = 1,  constraint 0 active (``z ≤ 1``);
- region 2, θ ∈ [−3, −1]:  u = −1, constraint 1 active (``z ≥ −1``);
- θ ∈ (2.5, 3]: infeasible (``z ≤ 1`` and ``z ≥ θ − 1.5`` conflict), ``evaluate`` → None.

The tree has two nodes: node 0 tests ``θ ≤ 1`` (right: leaf 2 = [region 1]); node 1 tests
``θ ≤ −1`` (left: leaf 0 = [region 2], right: leaf 1 = [region 0]).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from mca_server.table.axis import AxisTable


def _f(rows: object) -> NDArray[np.float64]:
    return np.array(rows, dtype=np.float64)


def _u(values: list[int]) -> NDArray[np.uint32]:
    return np.array(values, dtype=np.uint32)


def toy_table() -> AxisTable:
    """The toy table above, exactly (every number is a small binary fraction)."""
    return AxisTable(
        name="yaw",
        model="1dof",
        tracked="rate",
        tilt=None,
        tilt_sign=0.0,
        sample_time_s=0.1,
        horizon=1,
        control_horizon=1,
        parameter_names=["theta"],
        input_names=["u"],
        H=_f([[1.0]]),
        F=_f([[-1.0]]),
        f=_f([0.0]),
        A=_f([[1.0], [-1.0], [-1.0]]),
        b=_f([1.0, 1.0, 1.5]),
        S=_f([[0.0], [0.0], [-1.0]]),
        theta_min=_f([-3.0]),
        theta_max=_f([3.0]),
        region_facet_offsets=_u([0, 2, 4, 6]),
        facets=_f(
            [
                [1.0, 1.0],
                [-1.0, 1.0],  # region 0: −1 ≤ θ ≤ 1
                [-1.0, -1.0],
                [1.0, 2.5],  # region 1: 1 ≤ θ ≤ 2.5
                [1.0, -1.0],
                [-1.0, 3.0],
            ]
        ),  # region 2: −3 ≤ θ ≤ −1 (box facet)
        laws=_f([[[1.0, 0.0]], [[0.0, 1.0]], [[0.0, -1.0]]]),
        region_active_offsets=_u([0, 0, 1, 2]),
        active=_u([0, 1]),
        tree_hyperplanes=_f([[1.0, 1.0], [1.0, -1.0]]),
        tree_children=np.array([[1, -3], [-1, -2]], dtype=np.int32),
        leaf_offsets=_u([0, 1, 2, 3]),
        leaf_regions=_u([2, 0, 1]),
        extra={"note": "hand-solved toy mp-QP, see mca_server.table.toy"},
    )


def toy_solution(theta: float) -> float | None:
    """The exact first move of the toy mp-QP, or None where it is infeasible."""
    if theta < -3.0 or theta > 3.0 or theta > 2.5:
        return None
    return min(1.0, max(-1.0, theta))
