"""Built-in drives: geometry, speed and physical limits are sane; CSV/MCAP loading."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pytest

from mca_server.drives import scenarios
from mca_server.errors import LogError, McaError
from mca_server.wire import protocol

G = 9.80665
WIDTH = scenarios.VEHICLE_WIDTH_M


def _max_dev(tr: np.ndarray, x0: float, x1: float, y_ref: float) -> float:
    m = (tr[:, 7] >= x0) & (tr[:, 7] <= x1)
    assert m.sum() > 100
    return float(np.abs(tr[m, 8] - y_ref).max())


def test_double_lane_change_stays_in_the_iso_3888_1_lanes_at_80_kmh() -> None:
    tr = scenarios.trajectory("double_lane_change")
    lead = 50.0
    # Lane widths of ISO 3888-1 (b = vehicle width): 1.1b+0.25, 1.2b+0.25, 1.3b+0.25.
    tol1 = (1.1 * WIDTH + 0.25 - WIDTH) / 2
    tol3 = (1.2 * WIDTH + 0.25 - WIDTH) / 2
    tol5 = (1.3 * WIDTH + 0.25 - WIDTH) / 2
    assert _max_dev(tr, lead, lead + 15, 0.0) <= tol1
    assert _max_dev(tr, lead + 45, lead + 70, 3.5) <= tol3
    assert _max_dev(tr, lead + 95, lead + 110, 0.0) <= tol5
    v = tr[:, 9]
    assert np.all(np.abs(v - 80 / 3.6) < 0.5)  # speed held at 80 km/h
    ay = tr[:, 2]
    assert 3.0 < np.abs(ay).max() < G  # a severe but feasible manoeuvre (mu = 1)


@pytest.mark.parametrize("name", scenarios.NAMES)
def test_every_drive_is_finite_physical_and_starts_at_rest(name: str) -> None:
    d = scenarios.drive(name)
    assert d.shape[1] == 7 and d.shape[0] > 5000
    assert np.all(np.isfinite(d))
    assert np.allclose(np.diff(d[:, 0]), 1e-3)
    assert np.allclose(d[0, 1:], [0, 0, G, 0, 0, 0], atol=1e-9)  # settled at t = 0
    assert np.abs(d[:, 1:3]).max() < 1.05 * G  # friction-limited
    assert np.all(np.abs(d[:, 3] - G) < 0.05)  # flat road
    assert np.abs(d[:, 4:7]).max() < 1.0  # rad/s


def test_longitudinal_drives_have_the_demanded_levels() -> None:
    brake = scenarios.trajectory("braking_step")
    assert brake[-1, 9] == 0.0  # standstill
    assert -6.5 < brake[:, 1].min() < -5.8
    assert np.abs(brake[-500:, 1]).max() < 0.05  # at rest: no specific force left
    launch = scenarios.trajectory("launch")
    assert launch[0, 9] == 0.0 and abs(launch[-1, 9] - 50 / 3.6) < 0.3
    step = scenarios.drive("step_accel")
    t = step[:, 0]
    plateau = step[(t > 3.0) & (t < 5.9), 1]
    assert np.all(np.abs(plateau - 2.5) < 0.2)
    for name in ("double_lane_change", "slalom", "sustained_curve", "sine_sweep"):
        assert np.abs(scenarios.drive(name)[:, 1]).max() < 1.0  # speed held


def test_sustained_curve_reaches_the_steady_lateral_acceleration() -> None:
    d = scenarios.drive("sustained_curve")
    v, radius = 70 / 3.6, 100.0
    late = d[d[:, 0] > 15.0]
    ay_ss = v * v / radius
    # Body roll adds g*sin(roll) (4 deg/g) and pure pursuit cuts slightly inside.
    assert ay_ss < late[:, 2].mean() < 1.15 * ay_ss
    assert np.ptp(late[:, 2]) < 0.05
    assert abs(late[:, 6].mean() - v / radius) < 0.01


def test_resampling_keeps_the_signal() -> None:
    full = scenarios.drive("slalom")
    low = scenarios.drive("slalom", rate_hz=100.0)
    assert np.allclose(np.diff(low[:, 0]), 0.01)
    assert np.allclose(low[:, 2], np.interp(low[:, 0], full[:, 0], full[:, 2]))


def test_csv_round_trip_and_errors(tmp_path: Path) -> None:
    d = scenarios.drive("launch", rate_hz=50.0)
    p = tmp_path / "drive.csv"
    scenarios.save_csv(p, d)
    assert np.array_equal(scenarios.load_csv(p), d)
    bad = tmp_path / "bad.csv"
    bad.write_text("t,ax,ay\n0,1,2\n")
    with pytest.raises(McaError, match="missing column"):
        scenarios.load_csv(bad)
    assert scenarios.load(str(p))[0] == "drive"
    with pytest.raises(McaError, match="neither"):
        scenarios.load("no_such_drive")


def test_mcap_vehicle_motion_channel_is_read(tmp_path: Path) -> None:
    from mcap.writer import Writer

    d = scenarios.drive("slalom", rate_hz=100.0)[:300]
    p = tmp_path / "log.mcap"
    with p.open("wb") as fh:
        w = Writer(fh)
        w.start()
        name = "mca_msgs/msg/VehicleMotion"
        sid = w.register_schema(name, "ros2msg", protocol.VEHICLE_MOTION_MSG.encode())
        cid = w.register_channel("mca/rig1/vehicle/motion", "cdr", sid)
        for i, row in enumerate(d):
            stamp = 5_000_000_000 + round(row[0] * 1e9)
            data = protocol.encode_vehicle_motion(i + 1, stamp, row[1:4], row[4:7])
            w.add_message(cid, log_time=stamp, data=data, publish_time=stamp, sequence=i)
        w.finish()
    got = scenarios.load_mcap(p)
    assert got.shape == d.shape
    assert np.allclose(got, d, atol=1e-9)
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(io.BytesIO(b"not an mcap file at all").read())
    with pytest.raises(LogError):
        scenarios.load_mcap(junk)


def test_mcap_server_log_keeps_only_accepted_received_samples(tmp_path: Path) -> None:
    from mcap.writer import Writer

    d = scenarios.drive("launch", rate_hz=100.0)[:200]
    p = tmp_path / "server.mcap"
    with p.open("wb") as fh:
        w = Writer(fh)
        w.start()
        name = "mca_msgs/msg/ReceivedMotion"
        sid = w.register_schema(name, "ros2msg", protocol.RECEIVED_MOTION_MSG.encode())
        cid = w.register_channel("/vehicle/motion", "cdr", sid)
        for i, row in enumerate(d):
            stamp = round(row[0] * 1e9)
            verdict = 2 if i == 50 else 0  # one out-of-range sample, rejected by the server
            data = protocol.encode_received_motion(
                verdict, i + 1, stamp, stamp + 1000, i, row[1:4], row[4:7]
            )
            w.add_message(cid, log_time=stamp + 1000, data=data, publish_time=stamp, sequence=i)
        w.finish()
    got = scenarios.load_mcap(p)
    keep = np.arange(len(d)) != 50
    assert got.shape == (len(d) - 1, 7)
    assert np.allclose(got, d[keep], atol=1e-9)
