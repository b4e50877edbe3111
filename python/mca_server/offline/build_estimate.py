"""How long ``mca build`` will take, estimated before it starts, so that a long build is
announced (with the estimate) instead of looking hung.

Per distinct axis law (mp-QP exploration plus its verification, 2 cores; measured in one
run, docs/formulation.md §5): a 2-DOF law grows about linearly with the prediction horizon,
``S_PER_HORIZON_STEP`` seconds per step (the 5-D laws: 14-18 s at horizon 10); a 1-DOF law
``S_PER_HORIZON_STEP_1DOF`` (1.6-2.2 s); little with the sample time (docs/offline-cueing.md,
"Build time"). A law with a trend parameter (``cueing.<axis>.reference_trend_s`` > 0: θ one
dimension more, ~2.5 times the regions) grows faster than linearly: ``S_PER_TREND_STEP2``
seconds per squared horizon step (the default's 6-D laws: 27-28 s at horizon 10). The
estimate is rough (a loaded machine takes longer), but it tells 1 minute from 4.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from mca_server.config import Config

if TYPE_CHECKING:
    from mca_server.offline.problem import MpQp

#: Seconds of build per horizon step of a distinct 2-DOF axis law (reference machine).
S_PER_HORIZON_STEP = 1.6
#: Seconds of build per horizon step of a distinct 1-DOF axis law.
S_PER_HORIZON_STEP_1DOF = 0.2
#: Seconds of build per squared horizon step of a law with a trend parameter.
S_PER_TREND_STEP2 = 0.3
#: Builds estimated to take longer than this (seconds) are announced (the default's: ~1 min).
LONG_BUILD_S = 90.0


def _has_trend(parameter_names: list[str]) -> bool:
    return parameter_names[-1].startswith("ref_rate")


def _distinct_laws(cfg: Config) -> list[MpQp]:
    from mca_server.offline.problem import build_problem
    from mca_server.offline.table_builder import same_mp_qp, table_axes

    distinct: list[MpQp] = []
    for axis in table_axes(cfg):
        p = build_problem(cfg, axis)
        if not any(same_mp_qp(p, q) for q in distinct):
            distinct.append(p)
    return distinct


def _law_s(p: MpQp) -> float:
    if _has_trend(p.parameter_names):
        return S_PER_TREND_STEP2 * p.horizon * p.horizon
    return (S_PER_HORIZON_STEP if p.n_u > 1 else S_PER_HORIZON_STEP_1DOF) * p.horizon


def _estimate(cfg: Config) -> tuple[float, list[MpQp]]:
    laws = _distinct_laws(cfg)
    return sum(_law_s(p) for p in laws), laws


def estimate_build_s(cfg: Config) -> tuple[float, int]:
    """(estimated build seconds, distinct axis laws) of ``cfg``'s table."""
    seconds, laws = _estimate(cfg)
    return seconds, len(laws)


def long_build_warning(cfg: Config) -> str | None:
    """One line announcing a build estimated to take more than ``LONG_BUILD_S``, or None."""
    seconds, laws = _estimate(cfg)
    if seconds <= LONG_BUILD_S:
        return None
    trend = [p.axis for p in laws if _has_trend(p.parameter_names)]
    horizon = max(p.horizon for p in laws)  # mpc.horizon, or an axis's own
    if trend:
        return (
            f"warning: cueing.<{'|'.join(trend)}>.reference_trend_s > 0 at horizon "
            f"{horizon}: this build will take about {seconds / 60:.0f} min (a trend "
            "adds the reference's rate to θ; measured: ~30 s per trend law at horizon 10 on 2 "
            "cores, docs/fidelity.md); a shorter horizon builds faster"
        )
    return (
        f"warning: horizon {horizon}: this build will take about "
        f"{seconds / 60:.0f} min ({len(laws)} axis law(s), ~{S_PER_HORIZON_STEP:g} s per horizon "
        "step and 2-DOF law on a 2-core machine, and up to ~1 GB of memory at horizon 60); a "
        "shorter horizon builds faster"
    )
