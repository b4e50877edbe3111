"""Verification: a correct table passes against Clarabel; a wrong law or a hole is caught."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest

from mca_server import config
from mca_server.errors import BuildError
from mca_server.offline.axis_builder import build_axis
from mca_server.offline.qp import QpSolver, polish, solve_qp
from mca_server.offline.verify import feasibility_margin, locate_all, verify_table


@pytest.fixture(scope="module")
def heave():
    return build_axis(config.default(), "heave", verify_points=1000, seed=0)


def test_build_axis_fills_every_array(heave):
    from mca_server.table.axis import ARRAY_FIELDS

    want = {"f64": np.float64, "u32": np.uint32, "i32": np.int32, "u64": np.uint64}
    for name, dtype in ARRAY_FIELDS:
        arr = getattr(heave, name)
        assert arr.dtype == want[dtype], name
        assert arr.flags["C_CONTIGUOUS"], name
    assert heave.laws.shape == (heave.n_regions, 1, 4)
    assert heave.region_facet_offsets[-1] == heave.facets.shape[0]
    assert heave.region_active_offsets[-1] == heave.active.shape[0]
    for key in (
        "tree_depth",
        "max_tests",
        "n_nodes",
        "n_leaves",
        "build_time_s",
        "verify_points",
        "verify_max_error",
        "verify_band",
    ):
        assert key in heave.extra
    assert heave.extra["verify_points"] == 1000 + heave.n_regions
    assert heave.extra["verify_max_error"] <= 1e-6


def test_correct_table_passes(heave):
    rep = verify_table(heave, n_points=2000, seed=7, input_scale=np.array([4.0]))
    assert rep.points == 2000 and not rep.failures
    assert rep.feasible + rep.infeasible == 2000 and rep.infeasible > 0
    assert rep.max_error <= 1e-6
    assert rep.polished >= rep.feasible - rep.band - 5


def test_wrong_law_is_caught_and_named(heave):
    bad = copy.deepcopy(heave)
    # perturb the law of the largest region (by facet count) a little
    r = int(np.argmax(np.diff(bad.region_facet_offsets.astype(np.int64))))
    bad.laws = bad.laws.copy()
    bad.laws[r, 0, -1] += 1e-3
    with pytest.raises(BuildError, match=r"theta=\[") as exc:
        verify_table(bad, n_points=3000, seed=8, input_scale=np.array([4.0]))
    assert "heave" in str(exc.value)


def test_hole_is_caught(heave):
    bad = copy.deepcopy(heave)
    # shrink one region by moving a facet inwards: its points become uncovered
    r = int(np.argmax(np.diff(bad.region_facet_offsets.astype(np.int64))))
    lo = int(bad.region_facet_offsets[r])
    bad.facets = bad.facets.copy()
    bad.facets[lo, -1] -= 0.05
    rep = verify_table(bad, n_points=3000, seed=9, raise_on_failure=False)
    assert any("table says infeasible" in f for f in rep.failures)


def test_polish_is_exact_on_a_weakly_active_qp():
    # min ½x² + x s.t. |x| ≤ 1: x* = −1 with the multiplier 0 (weakly active)
    H, q = np.eye(1), np.array([1.0])
    A, b = np.array([[1.0], [-1.0]]), np.array([1.0, 1.0])
    raw = solve_qp(H, q, A, b)
    assert raw.optimal and abs(raw.x[0] + 1.0) > 1e-9  # interior point is not exact here
    pol = polish(H, q, A, b, raw)
    assert pol is not None and pol.x[0] == pytest.approx(-1.0, abs=1e-14)


def test_feasibility_margin_sign(heave):
    inside = np.zeros(3)
    assert feasibility_margin(heave, inside) > 0
    far = heave.theta_max.copy()  # at the position and velocity limits, max reference
    solver = QpSolver(heave.H, heave.A)
    res = solver.solve(heave.F @ far + heave.f, heave.b + heave.S @ far)
    m = feasibility_margin(heave, far)
    assert (m < 0) == (res.status == "infeasible")


def test_batched_evaluation_is_bit_identical_to_the_reference(heave):
    from mca_server.offline.verify import evaluate_all

    rng = np.random.default_rng(21)
    pad = 0.05 * (heave.theta_max - heave.theta_min)  # some points outside the box
    pts = rng.uniform(heave.theta_min - pad, heave.theta_max + pad, (1500, heave.n_theta))
    region, inside = locate_all(heave, pts)
    u, defined = evaluate_all(heave, pts)
    assert 0 < defined.sum() < len(pts)
    for i, theta in enumerate(pts):
        assert (int(region[i]), bool(inside[i])) == heave.locate(theta)
        ref = heave.evaluate(theta)
        assert (ref is not None) == defined[i]
        if ref is not None:
            assert np.array_equal(ref, u[i])  # bit for bit, not approximately


def test_batched_kkt_certificate_agrees_with_the_scalar_one(heave):
    from mca_server.offline.qp import kkt_certify, kkt_certify_batch

    rng = np.random.default_rng(22)
    pts = rng.uniform(heave.theta_min, heave.theta_max, (300, heave.n_theta))
    Q = pts @ heave.F.T + heave.f
    R = heave.b + pts @ heave.S.T
    solver = QpSolver(heave.H, heave.A, tight=False)
    masks = np.zeros((len(pts), heave.A.shape[0]), dtype=bool)
    for i in range(len(pts)):
        res = solver.solve(Q[i], R[i])
        masks[i] = res.multipliers > res.slack
    masks[::7] = False  # the unconstrained guess: wrong wherever a row is active
    ok, X = kkt_certify_batch(heave.H, Q, heave.A, R, masks)
    assert 50 < ok.sum() < len(pts)
    for i in range(len(pts)):
        ref = kkt_certify(heave.H, Q[i], heave.A, R[i], np.flatnonzero(masks[i]))
        if ok[i]:  # certified in the batch ⇒ certified alone, with the same optimum
            assert ref is not None and np.allclose(ref.x, X[i], rtol=0, atol=1e-12)


@pytest.mark.parametrize("workers", [1, 2])
def test_batched_verification_flags_a_corrupted_law(heave, workers):
    rep = verify_table(heave, n_points=1500, seed=31, workers=workers)
    assert not rep.failures and rep.workers == workers and rep.points == 1500
    bad = copy.deepcopy(heave)
    # of the regions a dense sample reaches, one of median facet count; a point inside it,
    # passed as an extra point
    rng = np.random.default_rng(32)
    cand = rng.uniform(bad.theta_min, bad.theta_max, (20_000, bad.n_theta))
    where, inside = locate_all(bad, cand)
    reached = np.unique(where[inside])
    sizes = np.diff(bad.region_facet_offsets.astype(np.int64))[reached]
    r = int(reached[np.argsort(sizes, kind="stable")[len(sizes) // 2]])
    bad.laws = bad.laws.copy()
    bad.laws[r, 0, 0] += 1e-2  # the gain on the first parameter
    in_r = cand[(where == r) & inside]
    assert in_r.shape[0] > 0
    pts = in_r[:1]
    with pytest.raises(BuildError, match=r"verification failed at theta=\[") as exc:
        verify_table(bad, n_points=200, seed=33, extra_points=pts, workers=workers)
    named = np.array(json.loads(str(exc.value).split("theta=")[1].split("]")[0] + "]"))
    assert bad.locate(named) == (r, True)  # the θ named lies in the corrupted region
    assert "heave" in str(exc.value)


@pytest.mark.parametrize("workers", [1, 2])
def test_background_references_give_the_same_report(heave, workers):
    from mca_server.offline.reference_solves import start_references

    centres = heave.theta_min + 0.5 * (heave.theta_max - heave.theta_min)
    extra = np.vstack([centres, centres + 0.01])
    now = verify_table(heave, n_points=800, seed=41, extra_points=extra, workers=workers)
    refs = start_references(heave, n_points=800, seed=41, extra_points=extra, workers=workers)
    assert refs.processes == (1 if workers == 2 else 0)
    later = verify_table(heave, n_points=800, seed=41, extra_points=extra, references=refs)
    keep = ("verify_time_s", "verify_solve_time_s", "verify_workers")
    a = {k: v for k, v in now.as_dict().items() if k not in keep}
    b = {k: v for k, v in later.as_dict().items() if k not in keep}
    assert a == b and not later.failures


def test_background_references_of_other_points_are_refused(heave):
    from mca_server.offline.reference_solves import ReferenceSolves, qp_data, random_points

    with ReferenceSolves(qp_data(heave), workers=1) as refs:
        refs.submit(random_points(heave.theta_min, heave.theta_max, 100, 1))
        with pytest.raises(ValueError, match="not of this table"):
            verify_table(heave, n_points=100, seed=2, references=refs)
