"""A hexapod server over real Zenoh: one ActuatorCommand per PlatformCommand on
``<prefix>/<rig>/platform/actuators``, logged to MCAP and decoded by the ROS 2 decoder; with
strokes too short for the config's box, the runtime guard holds the commands safe, counts
them and latches fault, and no published set-point leaves the strokes."""

from __future__ import annotations

import os
import subprocess
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader

from mca_server import config
from mca_server.drives import scenarios
from mca_server.log.decode import DecoderFactory
from mca_server.online.cue import table_for
from mca_server.wire import protocol
from mca_server.wire.actuators import actuator_command_array
from service_helpers import (
    StatusWatch,
    client,
    control,
    free_port,
    mca,
    start_server,
    stop,
    write_config,
)

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "hexapod-rails.toml"
#: Strokes +-15 mm around the neutral 1.315 m: the washout's tilt leaves them at once.
SHORT_STROKE = (
    ("length_min_m = 1.0 ", "length_min_m = 1.30 "),
    (
        "length_max_m = 1.65",
        "length_max_m = 1.33",
    ),
)

pytestmark = pytest.mark.slow


def _hexapod_config(tmp: Path, rig: str) -> Path:
    path = write_config(tmp, rig)
    section = EXAMPLE.read_text().split("[platform.hexapod]", 1)[1]
    for old, new in SHORT_STROKE:
        section = section.replace(old, new, 1)
    path.write_text(path.read_text() + "\n[platform.hexapod]" + section)
    return path


def _decoded(log: Path, topic: str) -> list[dict[str, Any]]:
    with open(log, "rb") as f:
        reader = make_reader(f, validate_crcs=True, decoder_factories=[DecoderFactory()])
        return [d for _s, _c, _m, d in reader.iter_decoded_messages(topics=[topic])]


def test_actuators_are_published_logged_and_guarded(tmp_path: Path) -> None:
    port, rig = free_port(), f"hex{os.getpid()}"
    ep = f"tcp/127.0.0.1:{port}"
    cfg_path = _hexapod_config(tmp_path, rig)
    cfg = config.load(cfg_path)
    assert cfg.hexapod is not None and cfg.hexapod.rails_x
    table = table_for(cfg)
    log = tmp_path / "serve.mcap"
    server, _doc = start_server(cfg_path, table, log, ep, tmp_path)
    sess = client(ep)
    received: list[bytes] = []
    sub = sess.declare_subscriber(
        f"mca/{rig}/platform/actuators", lambda s: received.append(s.payload.to_bytes())
    )
    drive = scenarios.drive("double_lane_change")
    drive = drive[(drive[:, 0] >= 1.5) & (drive[:, 0] <= 8.0)].copy()
    drive[:, 0] -= drive[0, 0]
    csv = tmp_path / "drive.csv"
    scenarios.save_csv(csv, drive)
    try:
        status = StatusWatch(sess, f"mca/{rig}/status")
        status.wait_for(lambda s: s["state"] == "idle")
        sim = mca("sim", str(csv), "--connect", ep, "--config", str(cfg_path), "--wait", "0.3",
                  stdout=subprocess.PIPE)  # fmt: skip
        status.wait_for(lambda s: s["inputs_received"] > 100)
        ok, reply = control(sess, f"mca/{rig}/control", "engage")
        assert ok, reply
        final = status.wait_for(lambda s: s["state"] == "fault", 30.0)
        assert final["actuator_commands_held"] > 0, final
        time.sleep(0.3)
        sim.wait(timeout=30.0)
    finally:
        sub.undeclare()
        sess.close()
        assert stop(server) == 0

    h = cfg.hexapod
    # the subscriber's set-points: every one inside the strokes and the speed limit
    got = actuator_command_array(received)
    assert len(got) > 1000
    assert got["length"].min() >= h.length_min_m and got["length"].max() <= h.length_max_m
    assert np.abs(got["length_rate"]).max() <= h.velocity_m_s
    assert set(got["rails"].tolist()) == {3}

    # the MCAP: one actuator record per command, same seq and tick, decoded from the schema
    commands = _decoded(log, "/platform/command")
    actuators = _decoded(log, "/platform/actuators")
    assert [a["seq"] for a in actuators] == [c["seq"] for c in commands]
    assert [a["tick"] for a in actuators] == [c["tick"] for c in commands]
    rows = np.array([[c[n] for n in protocol.COMMAND_COLUMNS] for c in commands])
    rail = np.array([[a["rail_x"], a["rail_y"]] for a in actuators])
    np.testing.assert_array_equal(rail, rows[:, 1:3])  # the rails carry x and y
    assert max(max(a["length"]) for a in actuators) <= h.length_max_m
    faults = [e for e in _decoded(log, "/events") if e.get("what") == "actuator_limit"]
    assert faults and "actuator" in faults[0]["first"][0], faults
    assert commands[-1]["state"] == protocol.STATES.index("fault")
