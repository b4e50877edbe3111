"""``mca build``: real builds of tests/golden/small.toml, errors, atomic writes, the cache."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import clarabel
import numpy as np
import pytest
from scipy import sparse

from mca_server import Table, cli, config
from mca_server.offline import table_builder as build
from mca_server.table import file_format as table_io
from mca_server.table.axis import AxisTable

ROOT = Path(__file__).resolve().parent.parent
SMALL = ROOT / "tests" / "golden" / "small.toml"
MCA = [sys.executable, "-m", "mca_server"]


def qp_first_move(law: AxisTable, theta: np.ndarray) -> np.ndarray | None:
    """The first move of the table's mp-QP at ``theta`` by a fresh Clarabel solve."""
    p = law.mpqp
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = 1e-10
    solver = clarabel.DefaultSolver(
        sparse.csc_matrix(np.triu(p["H"])),
        p["F"] @ theta + p["f"],
        sparse.csc_matrix(p["A"]),
        p["b"] + p["S"] @ theta,
        [clarabel.NonnegativeConeT(p["A"].shape[0])],
        settings,
    )
    sol = solver.solve()
    if sol.status in (
        clarabel.SolverStatus.PrimalInfeasible,
        clarabel.SolverStatus.AlmostPrimalInfeasible,
    ):
        return None
    assert sol.status == clarabel.SolverStatus.Solved, sol.status
    return np.asarray(sol.x)[: law.n_u]


# ----------------------------------------------------------------------------- errors


def bad_config(tmp_path: Path) -> Path:
    path = tmp_path / "bad.toml"
    path.write_text(SMALL.read_text().replace("horizon = 3", "horizon = 0"))
    return path


def test_bad_config_exits_2_with_one_line_naming_the_key(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "t.mcat"
    assert cli.main(["build", str(bad_config(tmp_path)), "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err.startswith("mca build: error: ")
    assert "'mpc.horizon' = 0 is out of range [1, 60]" in err
    assert not out.exists()


def test_bad_config_via_subprocess(tmp_path: Path) -> None:
    out = tmp_path / "t.mcat"
    run = subprocess.run(
        [*MCA, "build", str(bad_config(tmp_path)), "-o", str(out)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert run.returncode == 2
    assert "'mpc.horizon' = 0 is out of range" in run.stderr.strip()
    assert run.stderr.strip().count("\n") == 0 and not out.exists()


def test_missing_config_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["build", str(tmp_path / "none.toml"), "-o", str(tmp_path / "t.mcat")]) == 2
    assert "cannot read config" in capsys.readouterr().err


def test_verify_points_must_be_positive(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        cli.main(["build", str(SMALL), "--verify-points", "0"])
    assert info.value.code == 2 and "must be >= 1" in capsys.readouterr().err


def test_write_atomic_leaves_no_temporary_file(tmp_path: Path) -> None:
    target = tmp_path / "sub" / "t.mcat"
    build.write_atomic(target, b"abc")
    assert target.read_bytes() == b"abc" and os.listdir(target.parent) == ["t.mcat"]
    (tmp_path / "dir.mcat").mkdir()
    with pytest.raises(OSError):
        build.write_atomic(tmp_path / "dir.mcat", b"abc")  # cannot replace a directory
    assert sorted(os.listdir(tmp_path)) == ["dir.mcat", "sub"]


def test_table_axes_skip_washout_and_off() -> None:
    assert build.table_axes(config.load(SMALL)) == ["heave"]
    assert build.table_axes(config.default()) == ["surge", "sway", "heave", "yaw"]


# ----------------------------------------------------------------------------- real builds


def test_build_small_in_process_and_check_against_clarabel(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "small.mcat"
    assert cli.main(["build", str(SMALL), "-o", str(out), "--verify-points", "2000"]) == 0
    stdout = capsys.readouterr().out
    assert "heave" in stdout and "regions" in stdout and "tree depth" in stdout
    assert f"wrote {out}" in stdout
    table = Table.load(out, expect_config=config.load(SMALL))
    assert table.axes == ["heave"]
    law = table.axis("heave")
    assert law.parameter_names[0].startswith("pos") and law.n_regions >= 1
    rng = np.random.default_rng(3)
    n_feasible = 0
    for theta in rng.uniform(law.theta_min, law.theta_max, size=(300, law.n_theta)):
        u, want = law.evaluate(theta), qp_first_move(law, theta)
        assert (u is None) == (want is None), theta
        if u is not None and want is not None:
            n_feasible += 1
            assert np.allclose(u, want, rtol=1e-6, atol=1e-6), (theta, u, want)
    assert n_feasible > 0


def test_axes_with_the_same_mp_qp_share_one_build(tmp_path: Path) -> None:
    from dataclasses import fields

    from mca_server.offline.axis_builder import build_axis
    from mca_server.offline.problem import build_problem

    text = SMALL.read_text()
    for axis, was, now in (("surge", "washout", "1dof"), ("sway", "washout", "1dof")):
        text = text.replace(
            f'[cueing.{axis}]\nmodel = "{was}"', f'[cueing.{axis}]\nmodel = "{now}"'
        )
    text = text.replace('[cueing.heave]\nmodel = "1dof"', '[cueing.heave]\nmodel = "off"')
    # sway's own defaults (braking time, reference decay, trend) set to surge's: a symmetric
    # platform
    text = text.replace(
        '[cueing.sway]\nmodel = "1dof"',
        '[cueing.sway]\nmodel = "1dof"\nbraking_time_s = 1.5\nreference_decay = 1.0\n'
        "reference_trend_s = 0.3",
    )
    path = tmp_path / "twins.toml"
    path.write_text(text)
    cfg = config.load(path)
    assert build.table_axes(cfg) == ["surge", "sway"]
    assert build.same_mp_qp(build_problem(cfg, "surge"), build_problem(cfg, "sway"))
    surge, sway = build.build_table(cfg, verify_points=300)
    assert sway.extra["reused_from_axis"] == "surge" and "reused_from_axis" not in surge.extra
    fresh = build_axis(cfg, "sway", verify_points=300, seed=0)
    for f in fields(fresh):
        got, want = getattr(sway, f.name), getattr(fresh, f.name)
        if f.name == "extra":
            drop = ("reused_from_axis",)
            timed = {k: v for k, v in got.items() if not k.endswith("_time_s") and k not in drop}
            assert timed == {k: v for k, v in want.items() if not k.endswith("_time_s")}
        elif isinstance(want, np.ndarray):
            assert got.dtype == want.dtype and np.array_equal(got, want), f.name
        else:
            assert got == want, f.name
    # a different limit on one axis is a different mp-QP: built on its own
    other = build_problem(cfg, "sway")
    other.b = other.b * 1.01
    assert not build.same_mp_qp(build_problem(cfg, "surge"), other)


def test_loaded_table_is_bit_identical_to_the_in_memory_build(tmp_path: Path) -> None:
    cfg = config.load(SMALL)
    out = tmp_path / "t.mcat"
    (built,) = build.build_to_file(cfg, out, verify_points=1000)
    loaded = Table.load(out).axis("heave")
    rng = np.random.default_rng(5)
    for theta in rng.uniform(
        built.theta_min * 1.1, built.theta_max * 1.1, size=(2000, built.n_theta)
    ):
        u, v = built.evaluate(theta), loaded.evaluate(theta)
        assert (u is None) == (v is None)
        if u is not None and v is not None:
            assert u.tobytes() == v.tobytes()


def test_build_via_subprocess_quiet(tmp_path: Path) -> None:
    out = tmp_path / "q.mcat"
    run = subprocess.run(
        [*MCA, "build", str(SMALL), "-o", str(out), "--quiet", "--verify-points", "1000"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 0, run.stderr
    assert run.stdout == ""
    assert Table.load(out).axes == ["heave"]


def test_cache_builds_once_and_rebuilds_a_corrupt_entry(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("MCA_CACHE_DIR", str(tmp_path / "cache"))
    cfg = config.load(SMALL)
    path = build.cached_table_path(cfg, verify_points=500)
    assert path == tmp_path / "cache" / f"{cfg.hash}.mcat"
    stamp = path.stat().st_mtime_ns
    assert build.cached_table_path(cfg, verify_points=500) == path
    assert path.stat().st_mtime_ns == stamp  # not rebuilt
    data = bytearray(path.read_bytes())
    data[100] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(table_io.TableError, match="CRC mismatch"):
        Table.load(path)
    assert build.cached_table_path(cfg, verify_points=500) == path
    Table.load(path, expect_config=cfg)  # rebuilt, valid again
    assert os.listdir(path.parent) == [path.name]
