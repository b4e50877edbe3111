"""Offline cueing (contract): `mca cue` and `mca_server.online.cue` on real drives, every
limit kept."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import mca_server
from mca_server import _core, config, errors
from mca_server.cli import main
from mca_server.drives import scenarios
from mca_server.online.cue import COMMAND_COLUMNS, read_vehicle_csv, write_command_csv
from synthetic_table import CONFIG, write_grid_table

HEADER = "t,x,y,z,roll,pitch,yaw,vx,vy,vz,ax,ay,az,roll_rate,pitch_rate,yaw_rate,fx,fy,fz"
C = {name: i for i, name in enumerate(COMMAND_COLUMNS)}
TOL = 1e-9


@pytest.fixture
def cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A build cache holding the small config's table (a hand-made 1-DOF heave law)."""
    cache_dir = tmp_path / "cache"
    cache_dir.mkdir()
    write_grid_table(cache_dir / f"{config.load(CONFIG).hash}.mcat", k=3, stable_law=True)
    monkeypatch.setenv("MCA_CACHE_DIR", str(cache_dir))
    return cache_dir


def _write_csv(path: Path, header: str, rows: np.ndarray) -> Path:
    np.savetxt(path, rows, delimiter=",", fmt="%.17g", header=header, comments="")
    return path


def _check_limits(cmd: np.ndarray, limits: dict[str, dict[str, float]]) -> None:
    assert np.isfinite(cmd).all()
    dt = np.diff(cmd[:, C["t"]])
    for axis, pos, vel, acc in (
        ("surge", "x", "vx", "ax"),
        ("sway", "y", "vy", "ay"),
        ("heave", "z", "vz", "az"),
    ):
        lim = limits[axis]
        assert np.abs(cmd[:, C[pos]]).max() <= lim["position_m"] + TOL, axis
        assert np.abs(cmd[:, C[vel]]).max() <= lim["velocity_m_s"] + TOL, axis
        assert np.abs(cmd[:, C[acc]]).max() <= lim["acceleration_m_s2"] + TOL, axis
    for axis in ("roll", "pitch", "yaw"):
        lim = limits[axis]
        rate = cmd[:, C[f"{axis}_rate"]]
        assert np.abs(cmd[:, C[axis]]).max() <= lim["angle_rad"] + TOL, axis
        assert np.abs(rate).max() <= lim["rate_rad_s"] + TOL, axis
        assert (np.abs(np.diff(rate)) / dt).max() <= lim["acceleration_rad_s2"] * (1 + 1e-6) + TOL


def test_cli_cues_a_csv_at_1khz(
    tmp_path: Path, cache: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    t = np.arange(0.0, 2.0 + 1e-9, 0.01)  # 100 Hz input
    rows = np.zeros((t.size, 8))
    rows[:, 0] = t
    rows[:, 1] = np.where(t >= 0.5, 2.0, 0.0)  # ax step
    rows[:, 3] = 9.80665
    rows[:, 7] = 42.0  # an extra column, ignored
    # Columns by name, any order: put r first and the extra one last.
    order = [6, 0, 1, 2, 3, 4, 5, 7]
    names = ["t", "ax", "ay", "az", "p", "q", "r", "speed"]
    csv_in = _write_csv(tmp_path / "in.csv", ",".join(names[i] for i in order), rows[:, order])
    out = tmp_path / "out.csv"
    code = main(["cue", "--config", str(CONFIG), str(csv_in), "-o", str(out)])
    assert code == 0
    assert "2001 commands" in capsys.readouterr().out
    lines = out.read_text().splitlines()
    assert lines[0] == HEADER
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    assert data.shape == (2001, 19)
    np.testing.assert_allclose(np.diff(data[:, 0]), 1e-3, atol=1e-12)
    assert data[0, 0] == 0.0 and abs(data[-1, 0] - 2.0) < 1e-12
    # Same numbers as the Python API on the same drive (CSV floats round-trip exactly).
    again = mca_server.cue(CONFIG, read_vehicle_csv(csv_in))
    np.testing.assert_array_equal(data, again)
    # The surge washout felt the step: specific force rose after t = 0.5 s.
    assert data[data[:, 0] > 0.55, C["fx"]].max() > 0.5


@pytest.mark.parametrize("drive", ["step_accel", "double_lane_change", "braking_step"])
@pytest.mark.parametrize("algorithm", ["mpc", "washout"])
def test_drives_keep_every_limit(cache: Path, drive: str, algorithm: str) -> None:
    vehicle = scenarios.drive(drive, rate_hz=100.0)
    cmd = mca_server.cue(CONFIG, vehicle, algorithm=algorithm)
    n = round((vehicle[-1, 0] - vehicle[0, 0]) * 1000) + 1
    assert cmd.shape == (n, 19)
    limits = _core.Cueing(str(next(cache.glob("*.mcat")))).limits
    _check_limits(cmd, limits)


def test_explicit_table_must_match_the_config(tmp_path: Path) -> None:
    table = write_grid_table(tmp_path / "t.mcat", k=2, stable_law=True)
    vehicle = scenarios.drive("step_accel", rate_hz=50.0)
    assert mca_server.cue(CONFIG, vehicle, table=table).shape[1] == 19
    assert mca_server.cue(None, vehicle, table=table).shape[1] == 19  # the table's own config
    with pytest.raises(errors.TableError, match="was built from config"):
        mca_server.cue(config.default(), vehicle, table=table)


def test_bad_vehicle_arrays_are_input_errors(cache: Path) -> None:
    good = scenarios.drive("step_accel", rate_hz=50.0)
    with pytest.raises(errors.InputError, match=r"shape \(n, 7\)"):
        mca_server.cue(CONFIG, good[:, :6])
    bad = good.copy()
    bad[5, 2] = np.nan
    with pytest.raises(errors.InputError, match="row 5, column 'ay'"):
        mca_server.cue(CONFIG, bad)
    back = good.copy()
    back[7, 0] = back[6, 0]
    with pytest.raises(errors.InputError, match="strictly increasing: row 7"):
        mca_server.cue(CONFIG, back)
    with pytest.raises(errors.InputError, match="algorithm"):
        mca_server.cue(CONFIG, good, algorithm="lqr")


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("t,ax,ay,az,p,q\n0,0,0,9.8,0,0\n", "lacks column(s) r"),
        ("0,0,0,9.8,0,0,0\n", "header"),
        ("t,ax,ay,az,p,q,r\n0,0,0,9.8,0,0,0\n0.1,0,x,9.8,0,0,0\n", "x"),
        ("t,ax,ay,az,p,q,r\n0,0,0,9.8,0,0,0\n0,0,0,9.8,0,0,0\n", "strictly increasing"),
        ("t,ax,ay,az,p,q,r\n", "no data rows"),
        ("", "empty file"),
        ("t,ax,ay,az,p,q,r,t\n0,0,0,9.8,0,0,0,0\n", "more than once"),
    ],
)
def test_bad_csv_exits_2_with_one_line(
    tmp_path: Path,
    cache: Path,
    content: str,
    message: str,
    capsys: pytest.CaptureFixture[str],
) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text(content)
    code = main(["cue", "--config", str(CONFIG), str(bad), "-o", str(tmp_path / "o.csv")])
    assert code == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1, lines
    assert lines[0].startswith("mca cue: error:") and "bad.csv" in lines[0]
    assert message in lines[0]
    assert not (tmp_path / "o.csv").exists()


def test_the_mca_program_exits_2_with_one_line(tmp_path: Path, cache: Path) -> None:
    """The same through a real process: exit status and stderr as a user sees them."""
    bad = tmp_path / "bad.csv"
    bad.write_text("t,ax,ay,az,p,q\n0,0,0,9.8,0,0\n")
    mca = shutil.which("mca")
    cmd = [mca] if mca else [sys.executable, "-m", "mca_server"]
    proc = subprocess.run(
        [*cmd, "cue", "--config", str(CONFIG), str(bad), "-o", str(tmp_path / "o.csv")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("mca cue: error:") and "lacks column(s) r" in lines[0]


def test_missing_input_file_exits_2(
    tmp_path: Path, cache: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = main(["cue", str(tmp_path / "nope.csv"), "-o", str(tmp_path / "o.csv")])
    assert code == 2
    assert "nope.csv" in capsys.readouterr().err


def test_write_command_csv_round_trips(tmp_path: Path) -> None:
    rng = np.random.default_rng(4)
    rows = rng.normal(size=(5, 19)) * 1e-3
    write_command_csv(tmp_path / "c.csv", rows)
    back = np.loadtxt(tmp_path / "c.csv", delimiter=",", skiprows=1)
    np.testing.assert_array_equal(back, rows)
    with pytest.raises(errors.InputError, match="shape"):
        write_command_csv(tmp_path / "c.csv", rows[:, :5])
