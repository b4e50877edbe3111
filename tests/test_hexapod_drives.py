"""Every built-in drive cued on both hexapod examples keeps every actuator in its stroke and
speed, and `mca cue` writes the actuator columns (full-table builds: slow)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mca_server import cli, config
from mca_server.drives import scenarios
from mca_server.kinematics import hexapod
from mca_server.online.cue import COMMAND_COLUMNS, cue

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

pytestmark = pytest.mark.slow


@pytest.mark.parametrize("name", ["hexapod.toml", "hexapod-rails.toml"])
def test_every_built_in_drive_keeps_every_actuator_in_its_limits(name: str) -> None:
    cfg = config.load(EXAMPLES / name)
    h = cfg.hexapod
    assert h is not None
    for drive in scenarios.NAMES:
        commands = cue(cfg, scenarios.drive(drive))
        lengths, rates = hexapod.actuators(cfg, commands)
        assert lengths.min() >= h.length_min_m, (drive, lengths.min())
        assert lengths.max() <= h.length_max_m, (drive, lengths.max())
        assert np.abs(rates).max() <= h.velocity_m_s, (drive, np.abs(rates).max())
        assert np.ptp(lengths) > 0.0  # the drive moves the actuators


def test_mca_cue_adds_the_actuator_columns(tmp_path: Path) -> None:
    drive = scenarios.drive("double_lane_change", rate_hz=100.0)
    src = tmp_path / "in.csv"
    np.savetxt(src, drive, delimiter=",", header="t,ax,ay,az,p,q,r", comments="")
    out = tmp_path / "out.csv"
    args = ["cue", "--config", str(EXAMPLES / "hexapod.toml"), str(src), "-o", str(out)]
    assert cli.main([*args, "--quiet"]) == 0
    header = out.read_text().splitlines()[0].split(",")
    assert header == [*COMMAND_COLUMNS, *hexapod.ACTUATOR_COLUMNS]
    rows = np.loadtxt(out, delimiter=",", skiprows=1)
    cfg = config.load(EXAMPLES / "hexapod.toml")
    lengths, rates = hexapod.actuators(cfg, rows[:, : len(COMMAND_COLUMNS)])
    np.testing.assert_array_equal(rows[:, 19:25], lengths)
    np.testing.assert_array_equal(rows[:, 25:31], rates)
