"""mp-QP solver: toy problems solved by hand, degenerate cases, and the cueing problems
against fresh Clarabel solves with dense coverage sampling (no holes)."""

from __future__ import annotations

import numpy as np
import pytest

from fidelity_helpers import NO_TREND
from mca_server import config
from mca_server.offline.mpqp import Region, solve_mpqp
from mca_server.offline.mpqp_regions import Scaled
from mca_server.offline.problem import MpQp, build_problem
from mca_server.offline.qp import QpSolver, polish


def _toy(H, F, A, b, S, lo, hi, n_u=1) -> MpQp:
    H, F, A = (np.atleast_2d(np.asarray(m, dtype=float)) for m in (H, F, A))
    return MpQp(
        H=H,
        F=F,
        f=np.zeros(H.shape[0]),
        A=A,
        b=np.asarray(b, float),
        S=np.atleast_2d(np.asarray(S, float)),
        theta_min=np.asarray(lo, float),
        theta_max=np.asarray(hi, float),
        parameter_names=[f"p{i}" for i in range(len(lo))],
        input_names=[f"u{i}" for i in range(n_u)],
        n_u=n_u,
        constraint_labels=[f"c{i}" for i in range(A.shape[0] if A.ndim == 2 else 1)],
        axis="toy",
    )


_STACKS: dict[int, tuple[np.ndarray, np.ndarray]] = {}


def _find(regions: list[Region], theta) -> list[Region]:
    """Every region holding θ (linear scan, vectorised over all facets)."""
    key = id(regions)
    if key not in _STACKS:
        facets = np.vstack([r.facets for r in regions])
        starts = np.cumsum([0] + [r.facets.shape[0] for r in regions[:-1]])
        _STACKS[key] = (facets, starts)
    facets, starts = _STACKS[key]
    th = np.asarray(theta, float)
    worst = np.maximum.reduceat(facets[:, :-1] @ th - facets[:, -1], starts)
    return [regions[i] for i in np.nonzero(worst <= 1e-9)[0]]


def _law(r: Region, theta) -> np.ndarray:
    return r.law[:, :-1] @ np.asarray(theta, float) + r.law[:, -1]


def test_one_parameter_qp_solved_by_hand():
    # min ½z² − θz  s.t. |z| ≤ 1, θ ∈ [−2, 2]  →  z*(θ) = clip(θ, −1, 1): three regions
    p = _toy([[1.0]], [[-1.0]], [[1.0], [-1.0]], [1.0, 1.0], [[0.0], [0.0]], [-2.0], [2.0])
    sol = solve_mpqp(p, progress=False, coverage_points=2000)
    assert sol.stats["regions"] == 3
    by_law = sorted((tuple(np.round(r.law[0], 9)), r) for r in sol.regions)
    laws = [k for k, _ in by_law]
    assert laws == [(0.0, -1.0), (0.0, 1.0), (1.0, 0.0)]  # z=−1, z=+1, z=θ
    for theta, expect in [(-1.5, -1.0), (-0.3, -0.3), (0.99, 0.99), (1.7, 1.0)]:
        (r,) = _find(sol.regions, [theta])
        assert _law(r, [theta])[0] == pytest.approx(expect, abs=1e-12)
    mid = next(r for k, r in by_law if k == (1.0, 0.0))
    assert mid.active == ()
    # facets of the middle region: θ ≤ 1 and −θ ≤ 1 exactly
    assert sorted(np.round(mid.facets, 12).tolist()) == [[-1.0, 1.0], [1.0, 1.0]]


def test_licq_failure_three_constraints_active_in_2d():
    # min ½‖z‖² − θ(z1+z2) s.t. z1 ≤ 1, z2 ≤ 1, z1+z2 ≤ 2; θ ∈ [−1, 3].
    # For θ ≥ 1 all three rows are active at z = (1, 1): LICQ fails on a full-dim region.
    s2 = 1.0 / np.sqrt(2.0)
    p = _toy(
        np.eye(2),
        [[-1.0], [-1.0]],
        [[1.0, 0.0], [0.0, 1.0], [s2, s2]],
        [1.0, 1.0, 2.0 * s2],
        np.zeros((3, 1)),
        [-1.0],
        [3.0],
        n_u=2,
    )
    sol = solve_mpqp(p, progress=False, coverage_points=2000)
    for theta in np.linspace(-1.0, 3.0, 81):
        found = _find(sol.regions, [theta])
        assert found, f"hole at θ={theta}"
        expect = np.full(2, min(theta, 1.0))
        for r in found:
            assert _law(r, [theta]) == pytest.approx(expect, abs=1e-10)
    for r in sol.regions:
        assert len(r.active) <= 2  # every stored active set satisfies LICQ


def test_weakly_active_everywhere():
    # min ½z² − θz s.t. z ≤ θ (weakly active on the whole box: z* = θ, λ = 0), z ≤ 0.5
    p = _toy([[1.0]], [[-1.0]], [[1.0], [1.0]], [0.0, 0.5], [[1.0], [0.0]], [-1.0], [1.0])
    sol = solve_mpqp(p, progress=False, coverage_points=2000)
    for theta in np.linspace(-1.0, 1.0, 41):
        found = _find(sol.regions, [theta])
        assert found, f"hole at θ={theta}"
        assert _law(found[0], [theta])[0] == pytest.approx(min(theta, 0.5), abs=1e-10)


def test_infeasible_part_of_the_box_is_not_covered():
    # z ≥ θ and z ≤ 1: infeasible for θ > 1; θ ∈ [−1, 2]
    p = _toy([[1.0]], [[0.0]], [[-1.0], [1.0]], [0.0, 1.0], [[-1.0], [0.0]], [-1.0], [2.0])
    sol = solve_mpqp(p, progress=False, coverage_points=2000)
    assert not _find(sol.regions, [1.5])
    assert _find(sol.regions, [0.5])
    assert sol.stats["boundary_facets"] >= 1


def _check_against_clarabel(p: MpQp, regions: list[Region], n_points: int, seed: int):
    rng = np.random.default_rng(seed)
    solver = QpSolver(p.H, p.A)
    loose = QpSolver(p.H, p.A, tight=False)  # when tight tolerances stall near degeneracy
    counts = {"feasible": 0, "infeasible": 0}
    for _ in range(n_points):
        theta = rng.uniform(p.theta_min, p.theta_max)
        q, rhs = p.F @ theta + p.f, p.b + p.S @ theta
        res = solver.solve(q, rhs)
        if res.status == "failed":
            res = loose.solve(q, rhs)
        found = _find(regions, theta)
        if res.status == "infeasible":
            counts["infeasible"] += 1
            assert not found, f"region claims infeasible θ={theta}"
            continue
        assert res.status == "optimal"
        counts["feasible"] += 1
        assert found, f"hole at feasible θ={theta}"
        ref = polish(p.H, q, p.A, rhs, res)
        u_ref = (ref or res).x[: p.n_u]
        err = np.max(np.abs(_law(found[0], theta) - u_ref) / np.maximum(1.0, p.input_scale))
        assert err <= 1e-6, f"θ={theta}: error {err}"
    return counts


@pytest.mark.parametrize("axis", ["heave", "yaw"])
def test_one_dof_law_equals_clarabel_and_covers(axis):
    p = build_problem(config.default(), axis)
    sol = solve_mpqp(p, progress=False, seed=1)
    assert sol.stats["regions"] > 10
    counts = _check_against_clarabel(p, sol.regions, 2000, seed=11)
    assert counts["feasible"] > 1500 and counts["infeasible"] > 0


def test_two_dof_law_equals_clarabel_and_covers():
    # a shorter horizon than the seed's keeps this test to a few seconds (the seed's
    # settings are built and verified by tools/bench_build.py and the build tests)
    text = (
        config.default_text()
        .replace("horizon = 10 ", "horizon = 3 ")
        .replace("control_horizon = 2", "control_horizon = 1")
    ) + NO_TREND  # the 5-D law (no trend parameter)
    p = build_problem(config.loads(text), "sway")
    assert p.n_theta == 5 and p.horizon == 3
    sol = solve_mpqp(p, progress=False, seed=2)
    assert sol.stats["regions"] > 50
    _check_against_clarabel(p, sol.regions, 2000, seed=12)
    # coverage by dense sampling: no feasible point outside every region
    rng = np.random.default_rng(13)
    solver = QpSolver(p.H, p.A, tight=False)
    for theta in rng.uniform(p.theta_min, p.theta_max, (3000, 5)):
        if not _find(sol.regions, theta):
            assert solver.solve(p.F @ theta + p.f, p.b + p.S @ theta).status == "infeasible"


def test_vectorised_index_locate_equals_a_linear_scan():
    from mca_server.offline.mpqp import IN_TOL, Explorer

    ex = Explorer(build_problem(config.default(), "heave"), progress=False, seed=3)
    ex.run()
    rng = np.random.default_rng(14)
    pts = rng.uniform(-1.0, 1.0, (3000, ex.s.n))
    got = ex.index.locate(pts)
    assert (got >= 0).sum() > 2000 and (got < 0).sum() > 0
    for t, r in zip(pts[:600], got[:600], strict=True):
        inside = [i for i, reg in enumerate(ex.regions) if np.max(reg.g_t @ t - reg.w_t) <= IN_TOL]
        assert r == (inside[0] if inside else -1)  # the first region holding t, or none
        assert ex.index.locate(t[None, :])[0] == r


def _same_regions(a: list[Region], b: list[Region]) -> bool:
    def key(r: Region) -> tuple:
        v = None if r.vertices is None else r.vertices.tobytes()
        arrays = (r.facets, r.law, r.centre, r.g_t, r.w_t, r.centres_t)
        return (r.active, r.radius_t, r.kinds, r.hkeys, v, *(x.tobytes() for x in arrays))

    return len(a) == len(b) and all(key(x) == key(y) for x, y in zip(a, b, strict=True))


def test_facet_helper_process_gives_the_same_regions_in_the_same_order():
    p = build_problem(config.default(), "heave")
    here = solve_mpqp(p, progress=False, seed=4)
    helped = solve_mpqp(p, progress=False, seed=4, helper=True)
    assert _same_regions(here.regions, helped.regions)
    assert here.stats["lps"] == helped.stats["lps"]
    assert here.stats["qhull_fallbacks"] == helped.stats["qhull_fallbacks"]


def test_a_dead_facet_helper_is_replaced_by_local_work(monkeypatch):
    import os

    from mca_server.offline import facets

    def die(conn) -> None:
        conn.recv()
        os._exit(3)  # the helper dies on its first batch

    broken = []
    original = facets.FacetJobs._broken

    def note(self, extra) -> None:
        broken.append(len(extra))
        original(self, extra)

    monkeypatch.setattr(facets, "_facet_worker", die)
    monkeypatch.setattr(facets.FacetJobs, "_broken", note)
    p = build_problem(config.default(), "heave")
    here = solve_mpqp(p, progress=False, seed=5)
    helped = solve_mpqp(p, progress=False, seed=5, helper=True)
    assert broken  # the helper did die
    assert _same_regions(here.regions, helped.regions)


def test_a_failed_deferred_lp_repeats_the_exploration_without_deferring(monkeypatch):
    from mca_server.offline import facets, mpqp

    runs = []
    original = mpqp.Explorer.run

    def run(self, **kw):
        runs.append(kw.get("defer_lps", True))
        return original(self, **kw)

    # every Chebyshev LP left to the helper "fails" there (those solved on the spot do not)
    monkeypatch.setattr(facets, "chebyshev_ball", lambda g, w, r_max=1.0: None)
    monkeypatch.setattr(mpqp.Explorer, "run", run)
    p = build_problem(config.default(), "heave")
    here = solve_mpqp(p, progress=False, seed=6)
    runs.clear()
    helped = solve_mpqp(p, progress=False, seed=6, helper=True)
    assert runs == [True, False]  # deferred once, failed, repeated without deferring
    assert _same_regions(here.regions, helped.regions)


def _short_two_dof(axis: str) -> MpQp:
    text = (
        config.default_text()
        .replace("horizon = 10 ", "horizon = 3 ")
        .replace("control_horizon = 2", "control_horizon = 1")
    )
    return build_problem(config.loads(text), axis)


def _partition(regions: list[Region]) -> dict[tuple[int, ...], Region]:
    return {r.active: r for r in regions}


def _vertices(r: Region) -> np.ndarray:
    """The vertices (the Chebyshev centre where qhull failed and the LP fallback ran)."""
    return r.centre[None, :] if r.vertices is None else r.vertices


@pytest.mark.parametrize("axis", ["surge", "heave"])
def test_mirror_images_are_the_regions_the_exploration_would_find(axis, monkeypatch):
    """The cueing problems are symmetric (θ ↦ −θ, z ↦ −z): half the regions are mirror
    images, and the solution is the one found by exploring every region."""
    from mca_server.offline import mirror

    p = _short_two_dof(axis) if axis == "surge" else build_problem(config.default(), axis)
    assert mirror.mirror_permutation(Scaled(p)) is not None
    with_mirror = solve_mpqp(p, progress=False, seed=6)
    monkeypatch.setattr(mirror, "mirror_permutation", lambda s: None)
    explored = solve_mpqp(p, progress=False, seed=6)
    assert explored.stats["mirrored"] == 0
    n = with_mirror.stats["regions"]
    assert with_mirror.stats["mirrored"] >= 0.45 * n
    assert with_mirror.stats["lps"] < 0.7 * explored.stats["lps"]
    a, b = _partition(with_mirror.regions), _partition(explored.regions)
    assert a.keys() == b.keys()
    for act, ra in a.items():
        rb = b[act]
        np.testing.assert_allclose(ra.law, rb.law, rtol=1e-7, atol=1e-9)
        # the same polytope: each one's vertices lie in the other (qhull may keep a
        # degenerate row or a near-duplicate vertex on one side and not on the other)
        for f, v in ((ra.facets, _vertices(rb)), (rb.facets, _vertices(ra))):
            assert (v @ f[:, :-1].T - f[:, -1]).max() <= 1e-8, act
    _check_against_clarabel(p, with_mirror.regions, 1500, seed=16)


def test_an_asymmetric_problem_has_no_mirror():
    from mca_server.offline.mirror import mirror_permutation

    # box [−1, 2]: not centred on 0, so θ ↦ −θ leaves it
    p = _toy([[1.0]], [[-1.0]], [[1.0], [-1.0]], [1.0, 1.0], [[0.0], [0.0]], [-1.0], [2.0])
    assert mirror_permutation(Scaled(p)) is None
    # |z| ≤ 1 but z ≥ −0.5 too: the rows have no mirror
    q = _toy([[1.0]], [[-1.0]], [[1.0], [-1.0], [-1.0]], [1.0, 1.0, 0.5], [[0.0]] * 3,
             [-2.0], [2.0])  # fmt: skip
    assert mirror_permutation(Scaled(q)) is None
    sol = solve_mpqp(q, progress=False, coverage_points=2000)
    assert sol.stats["mirrored"] == 0 and sol.stats["regions"] == 3
