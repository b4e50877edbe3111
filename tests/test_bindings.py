"""The Rust core through its bindings: same answers as the Python reference, errors mapped.

Rust (`_core.Table.evaluate_many`) and Python (`AxisTable.locate` / `law_at`) evaluate the same
table file at 10 000 seeded random points per axis: same region, same inside flag, bit-identical
law value. Tables: every golden file the Rust reader accepts, hand-made grid tables
(tree descent + candidate scan + fallback through a hole), and the default config's 2-DOF
table from the build cache.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from mca_server import _core, config, errors
from mca_server.table import file_format as table_io
from synthetic_table import write_grid_table

N_POINTS = 10_000
GOLDEN = Path(__file__).parent / "golden"


def _compare(path: Path, seed: int) -> int:
    """Compare Rust and Python on every axis of ``path``; returns the points outside regions."""
    rust = _core.Table(str(path))
    _, _, axes = table_io.read(path)
    assert rust.axes == [a.name for a in axes]
    outside = 0
    rng = np.random.default_rng(seed)
    for axis in axes:
        lo, hi = rust.theta_box(axis.name)
        np.testing.assert_array_equal(lo, axis.theta_min)
        np.testing.assert_array_equal(hi, axis.theta_max)
        assert rust.n_regions(axis.name) == axis.n_regions
        thetas = rng.uniform(lo, hi, size=(N_POINTS, axis.n_theta))
        u, region, inside, tests = rust.evaluate_many(axis.name, thetas)
        assert u.shape == (N_POINTS, axis.n_u)
        assert int(tests.max()) <= rust.max_tests(axis.name)
        for k in range(N_POINTS):
            py_region, py_inside = axis.locate(thetas[k])
            assert (int(region[k]), bool(inside[k])) == (py_region, py_inside), (axis.name, k)
            # Both sides sum left to right without FMA (axis_table.dot_rows): bit-identical.
            np.testing.assert_array_equal(u[k], axis.law_at(py_region, thetas[k]))
        # The single-point entry points agree with the batch one.
        for k in range(0, N_POINTS, 997):
            assert rust.locate(axis.name, thetas[k])[:2] == (int(region[k]), bool(inside[k]))
            np.testing.assert_array_equal(rust.evaluate(axis.name, thetas[k]), u[k])
        outside += int((~inside).sum())
    return outside


def _rust_readable_goldens() -> list[Path]:
    good = []
    for p in sorted(GOLDEN.glob("*.mcat")):
        try:
            _core.Table(str(p))
        except errors.TableError:
            continue  # e.g. toy.mcat: a format fixture whose axis is not a cueing axis
        good.append(p)
    return good


@pytest.mark.parametrize("hole", [False, True])
def test_rust_matches_python_on_grid_tables(tmp_path: Path, hole: bool) -> None:
    path = write_grid_table(tmp_path / "grid.mcat", k=6, hole=hole, seed=3)
    outside = _compare(path, seed=11)
    # With a hole, about 1/36 of the points take the fallback; without one, none.
    assert (outside > 100) if hole else (outside == 0)


def test_rust_matches_python_on_golden_tables() -> None:
    paths = _rust_readable_goldens()
    assert paths, "no golden table the Rust reader accepts (expected heave_small.mcat)"
    for i, path in enumerate(paths):
        _compare(path, seed=100 + i)


SMALL_2DOF = (
    (GOLDEN / "small.toml").read_text().split("[mpc]")[0]
    + """
[mpc]
sample_time_s = 0.1
horizon = 3
control_horizon = 1

[cueing.surge]
model = "2dof"
reference_trend_s = 0.0  # the 5-D law, located by the tree

[cueing.sway]
model = "washout"

[cueing.heave]
model = "washout"

[cueing.yaw]
model = "off"
"""
)


def test_rust_matches_python_on_a_built_2dof_table(tmp_path: Path) -> None:
    """A real 2-DOF table from the builder (N = 3, Nc = 1: a few hundred regions, seconds)."""
    from mca_server.offline.table_builder import build_to_file

    cfg = config.loads(SMALL_2DOF)
    path = tmp_path / "surge.mcat"
    build_to_file(cfg, path, verify_points=50)  # verification is the builder's own test
    rust = _core.Table(str(path))
    assert rust.axes == ["surge"] and rust.n_theta("surge") == 5 and rust.n_u("surge") == 2
    assert rust.n_regions("surge") > 50
    _compare(path, seed=7)
    _masks_only_save_work(path, tmp_path / "no_masks.mcat")


def _masks_only_save_work(path: Path, stripped: Path) -> None:
    """The builder's cell masks (``leaf_facet_skip``) are used (some bits set) and change no
    answer: the same table without them gives the same regions, flags and laws with at
    least as many hyperplane tests."""
    header, cfg_dict, axes = table_io.read(path)
    assert any(int(a.leaf_facet_skip.max(initial=0)) for a in axes)
    bare = [replace(a, leaf_facet_skip=np.zeros(0, dtype=np.uint64)) for a in axes]
    stripped.write_bytes(table_io.encode(bare, cfg_dict, header.config_hash))
    with_masks, without = _core.Table(str(path)), _core.Table(str(stripped))
    rng = np.random.default_rng(21)
    for axis in axes:
        thetas = rng.uniform(axis.theta_min, axis.theta_max, size=(N_POINTS, axis.n_theta))
        u, region, inside, tests = with_masks.evaluate_many(axis.name, thetas)
        u0, region0, inside0, tests0 = without.evaluate_many(axis.name, thetas)
        np.testing.assert_array_equal(region, region0)
        np.testing.assert_array_equal(inside, inside0)
        np.testing.assert_array_equal(u, u0)
        assert np.all(tests <= tests0) and tests.sum() < tests0.sum()


@pytest.mark.slow
def test_rust_matches_python_on_default_2dof_table() -> None:
    """The default config's table (all four axes) from the build cache; built if missing
    (minutes on a loaded 2-core machine, hence slow)."""
    from mca_server.offline.table_builder import cached_table_path

    path = cached_table_path(config.default())
    rust = _core.Table(str(path))
    assert rust.axes == ["surge", "sway", "heave", "yaw"]
    assert rust.n_theta("surge") == 6 and rust.n_theta("heave") == 3  # the trend on surge
    _compare(path, seed=7)


def test_sequential_search_agrees_with_the_tree(tmp_path: Path) -> None:
    path = write_grid_table(tmp_path / "grid.mcat", k=5, hole=True, seed=1)
    rust = _core.Table(str(path))
    rng = np.random.default_rng(5)
    lo, hi = rust.theta_box("heave")
    for theta in rng.uniform(lo, hi, size=(500, 3)):
        tree = rust.locate("heave", theta)
        seq = rust.locate("heave", theta, sequential=True)
        assert seq[1] == tree[1]
        if tree[1]:
            assert seq[0] == tree[0]


# --- errors -----------------------------------------------------------------------------


def test_error_classes_are_one_tree() -> None:
    for cls in (errors.TableError, errors.ConfigError, errors.InputError, errors.StateError):
        assert issubclass(cls, errors.McaError)


def test_missing_table_path_is_table_error(tmp_path: Path) -> None:
    missing = tmp_path / "nope.mcat"
    with pytest.raises(errors.TableError, match=r"nope\.mcat"):
        _core.Table(str(missing))
    with pytest.raises(errors.TableError, match=r"nope\.mcat"):
        _core.Cueing(str(missing))
    with pytest.raises(errors.TableError, match=r"nope\.mcat"):
        _core.Engine(str(missing))


@pytest.mark.parametrize(
    ("damage", "message"),
    [
        (lambda b: b[: len(b) // 2], "truncated"),
        (lambda b: b + b"\0" * 8, "trailing"),
        (lambda b: b"\x00" + b[1:], "magic"),
        (lambda b: b[:-100] + bytes([b[-100] ^ 0x01]) + b[-99:], "CRC"),
    ],
)
def test_corrupt_table_is_table_error(tmp_path: Path, damage: object, message: str) -> None:
    good = write_grid_table(tmp_path / "good.mcat", k=2)
    bad = tmp_path / "bad.mcat"
    bad.write_bytes(damage(good.read_bytes()))  # type: ignore[operator]
    with pytest.raises(errors.TableError, match=message) as info:
        _core.Table(str(bad))
    assert "bad.mcat" in str(info.value)


def test_argument_and_state_errors(tmp_path: Path) -> None:
    path = str(write_grid_table(tmp_path / "grid.mcat", k=2, stable_law=True))
    with pytest.raises(errors.InputError, match="algorithm"):
        _core.Cueing(path, "lqr")
    cueing = _core.Cueing(path, supervised=True)
    assert cueing.state == "idle"
    with pytest.raises(errors.StateError, match="not allowed"):
        cueing.request("park")
    with pytest.raises(errors.InputError, match="request must be"):
        cueing.request("fly")
    with pytest.raises(errors.InputError, match="8 values"):
        cueing.step([1.0, 0.0])
    with pytest.raises(errors.InputError, match="shape"):
        cueing.run(np.zeros((3, 6)))
    with pytest.raises(errors.InputError, match="increase"):
        cueing.run(np.zeros((3, 7)))
    with pytest.raises(errors.TableError, match="no axis 'surge'"):
        _core.Table(path).evaluate("surge", np.zeros(5))
    with pytest.raises(errors.InputError, match="3 values"):
        _core.Table(path).evaluate("heave", np.zeros(5))
    with pytest.raises(errors.ConfigError, match="spin_us"):
        _core.Engine(path, spin_us=5000.0)


# --- Cueing ------------------------------------------------------------------------------


def _drive_1khz(seconds: float) -> np.ndarray:
    n = round(seconds * 1000) + 1
    t = np.arange(n) / 1000.0
    rng = np.random.default_rng(2)
    v = np.zeros((n, 7))
    v[:, 0] = t
    v[:, 3] = 9.80665 + np.where(t > 0.2, 1.5, 0.0) + rng.normal(0, 0.05, n)
    v[:, 1] = np.where(t > 0.4, -2.0, 0.0)
    return v


def test_step_and_run_give_the_same_commands(tmp_path: Path) -> None:
    path = str(write_grid_table(tmp_path / "grid.mcat", k=2, stable_law=True))
    vehicle = _drive_1khz(1.5)
    ran = _core.Cueing(path).run(vehicle)
    assert ran.shape == (vehicle.shape[0], 19)
    np.testing.assert_allclose(ran[:, 0], vehicle[:, 0], rtol=0, atol=1e-12)
    stepper = _core.Cueing(path)
    stepped = np.array([stepper.step([k + 1.0, *row]) for k, row in enumerate(vehicle)])
    assert stepper.last_verdict == "accepted"
    np.testing.assert_array_equal(stepped[:, 1:], ran[:, 1:])  # bit-identical
    again = _core.Cueing(path).run(vehicle)
    np.testing.assert_array_equal(again, ran)  # deterministic
    assert stepper.counters["accepted"] == vehicle.shape[0]
    assert stepper.counters["ticks"] == vehicle.shape[0]
    row = stepper.last_tick
    assert row.shape == (len(_core.TICK_COLUMNS),)
    assert row[_core.TICK_COLUMNS.index("region_heave")] >= 0


def test_rejected_sample_is_counted_and_held(tmp_path: Path) -> None:
    path = str(write_grid_table(tmp_path / "grid.mcat", k=2, stable_law=True))
    c = _core.Cueing(path)
    c.step([1, 0.0, 0.0, 0.0, 10.8, 0.0, 0.0, 0.0])
    c.step([2, 0.001, 0.0, 0.0, float("nan"), 0.0, 0.0, 0.0])
    assert c.last_verdict == "nonfinite"
    c.step([1, 0.002, 0.0, 0.0, 10.8, 0.0, 0.0, 0.0])
    assert c.last_verdict == "duplicate"
    assert c.counters["rejected_nonfinite"] == 1
    assert c.counters["rejected_order"] == 1
    assert np.isfinite(c.step(None)).all()


def test_constants_and_clock() -> None:
    header = "t,x,y,z,roll,pitch,yaw,vx,vy,vz,ax,ay,az,roll_rate,pitch_rate,yaw_rate,fx,fy,fz"
    assert tuple(header.split(",")) == _core.COMMAND_COLUMNS
    first = "tick t_s deadline_ns start_ns end_ns lateness_us compute_us"
    assert _core.TICK_COLUMNS[:7] == tuple(first.split())
    import time

    a = time.monotonic_ns()
    b = _core.monotonic_ns()
    c = time.monotonic_ns()
    assert a <= b <= c


def test_push_then_step_equals_several_samples_in_one_tick(tmp_path: Path) -> None:
    path = str(write_grid_table(tmp_path / "grid.mcat", k=2, stable_law=True))
    a, b = _core.Cueing(path), _core.Cueing(path)
    s1 = [1.0, 0.0, 0.0, 0.0, G_PLUS, 0.0, 0.0, 0.0]
    s2 = [2.0, 0.0005, 0.0, 0.0, G_PLUS + 1.0, 0.0, 0.0, 0.0]
    assert a.push(s1) == "accepted"
    out_a = a.step(s2)
    b.step(s2)  # only the latest sample matters for the reference
    np.testing.assert_array_equal(out_a, _core.Cueing(path).step(s2))
    assert a.counters["accepted"] == 2 and b.counters["accepted"] == 1
    assert a.push(s1) == "out_of_order"


G_PLUS = 9.80665 + 0.5
