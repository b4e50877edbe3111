"""How long ``mca build`` will take, estimated before it starts, so that a long build is
announced (with the estimate) instead of looking hung.

The build time grows about linearly with the prediction horizon, about
``S_PER_HORIZON_STEP`` seconds per horizon step and distinct axis law (mp-QP exploration
plus its verification) on a 2-core machine, little with the sample time (measurements in
docs/offline-cueing.md, "Build time"). The estimate is rough (a loaded machine takes
longer), but it tells 20 s from 4 minutes.
"""

from __future__ import annotations

from mca_server.config import Config

#: Seconds of build per horizon step and distinct axis law (reference machine).
S_PER_HORIZON_STEP = 1.3
#: Builds estimated to take longer than this (seconds) are announced.
LONG_BUILD_S = 60.0


def estimate_build_s(cfg: Config) -> tuple[float, int]:
    """(estimated build seconds, distinct axis laws) of ``cfg``'s table."""
    from mca_server.offline.problem import MpQp, build_problem
    from mca_server.offline.table_builder import same_mp_qp, table_axes

    distinct: list[MpQp] = []
    for axis in table_axes(cfg):
        p = build_problem(cfg, axis)
        if not any(same_mp_qp(p, q) for q in distinct):
            distinct.append(p)
    return S_PER_HORIZON_STEP * cfg.mpc.horizon * len(distinct), len(distinct)


def long_build_warning(cfg: Config) -> str | None:
    """One line announcing a build estimated to take more than ``LONG_BUILD_S``, or None."""
    seconds, laws = estimate_build_s(cfg)
    if seconds <= LONG_BUILD_S:
        return None
    return (
        f"warning: mpc.horizon = {cfg.mpc.horizon}: this build will take about "
        f"{seconds / 60:.0f} min ({laws} axis law(s), ~{S_PER_HORIZON_STEP:g} s per horizon "
        "step and law on a 2-core machine, and up to ~1 GB of memory at horizon 60); a "
        "shorter mpc.horizon builds faster"
    )
