"""End to end, separate processes on loopback: ``mca sim`` → ``mca serve`` → a collector.

Real Zenoh sessions, the real core, a real MCAP log. Each test has its own rig and port.
"""

from __future__ import annotations

import json
import os
import signal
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
from mca_server.log.recorder import CDR_TOPICS
from mca_server.log.recover import recover
from mca_server.log.replay import replay
from mca_server.wire import protocol
from service_helpers import (
    StatusWatch,
    base_config,
    client,
    control,
    free_port,
    mca,
    service_table,
    start_collector,
    start_server,
    stop,
    write_config,
)

# the core runs the supervisor settings of the table's config (the server refuses a table
# built for other settings), so the tests use the default config's values
SUPERVISOR = {
    k: getattr(base_config().supervisor, k)
    for k in ("engage_time_s", "park_time_s", "stale_timeout_s")
}


@pytest.fixture(scope="module")
def table() -> Path:
    return service_table()


def _within_limits(rows: np.ndarray, cfg: config.Config) -> None:
    """Every command finite and inside every configured limit (independent of replay)."""
    assert np.all(np.isfinite(rows))
    c = {n: i for i, n in enumerate(protocol.COMMAND_COLUMNS)}
    eps = 1e-9
    for axis, cols in {"surge": ("x", "vx", "ax"), "sway": ("y", "vy", "ay"),
                       "heave": ("z", "vz", "az")}.items():  # fmt: skip
        lim = cfg.translation[axis]
        assert np.max(np.abs(rows[:, c[cols[0]]])) <= lim.position_m + eps, axis
        assert np.max(np.abs(rows[:, c[cols[1]]])) <= lim.velocity_m_s + eps, axis
        assert np.max(np.abs(rows[:, c[cols[2]]])) <= lim.acceleration_m_s2 + eps, axis
    for axis in ("roll", "pitch", "yaw"):
        lim = cfg.rotation[axis]
        assert np.max(np.abs(rows[:, c[axis]])) <= lim.angle_rad + eps, axis
        assert np.max(np.abs(rows[:, c[f"{axis}_rate"]])) <= lim.rate_rad_s + eps, axis


def _drive_csv(tmp: Path, t0_s: float, t1_s: float) -> Path:
    d = scenarios.drive("double_lane_change")
    d = d[(d[:, 0] >= t0_s) & (d[:, 0] <= t1_s)].copy()
    d[:, 0] -= d[0, 0]
    path = tmp / "drive.csv"
    scenarios.save_csv(path, d)
    return path


def _read_all_decoded(log: Path) -> dict[str, list[Any]]:
    out: dict[str, list[Any]] = {}
    with open(log, "rb") as f:
        reader = make_reader(f, validate_crcs=True, decoder_factories=[DecoderFactory()])
        for _schema, channel, _message, decoded in reader.iter_decoded_messages():
            out.setdefault(channel.topic, []).append(decoded)
    return out


# Gross bounds for the gate (a loaded machine delays ticks and flushes), tight ones in the
# ``timing`` run: (log lost at kill -9, ms), (stale detection beyond the timeout, ms).
KILL_LOSS_MS = [
    pytest.param(1000.0, id="gross"),
    pytest.param(150.0, id="tight", marks=pytest.mark.timing),
]
STALE_SLACK_MS = [
    pytest.param(500.0, id="gross"),
    pytest.param(5.0, id="tight", marks=pytest.mark.timing),
]


@pytest.mark.parametrize("slack_ms", STALE_SLACK_MS)
def test_drive_input_loss_parks_within_limits(tmp_path: Path, table: Path, slack_ms: float) -> None:
    port, rig = free_port(), f"e2e{os.getpid()}"
    ep = f"tcp/127.0.0.1:{port}"
    cfg_path = write_config(tmp_path, rig)
    cfg = config.load(cfg_path)
    log = tmp_path / "serve.mcap"
    server, doc = start_server(cfg_path, table, log, ep, tmp_path)
    assert doc["rig"] == rig and len(doc["table_hash"]) == 64
    collector = start_collector(ep, rig, tmp_path / "commands.bin")
    sess = client(ep)
    try:
        status = StatusWatch(sess, f"mca/{rig}/status")
        status.wait_for(lambda s: s["state"] == "idle")
        drive = _drive_csv(tmp_path, 1.5, 9.0)
        sim = mca("sim", str(drive), "--connect", ep, "--config", str(cfg_path), "--wait", "0.3",
                  stdout=subprocess.PIPE)  # fmt: skip
        status.wait_for(lambda s: s["inputs_received"] > 100)
        ok, reply = control(sess, f"mca/{rig}/control", "engage")
        assert ok and reply["request"] == "engage", reply
        status.wait_for(lambda s: s["state"] == "running", SUPERVISOR["engage_time_s"] + 1.5)
        time.sleep(2.5)  # cue the lane change for a while, then lose the input
        sim.send_signal(signal.SIGKILL)
        sim.wait()
        status.wait_for(lambda s: s["state"] == "idle", SUPERVISOR["park_time_s"] + 3.0)
        ok, reply = control(sess, f"mca/{rig}/control", "bogus")
        assert not ok and "unknown request" in reply["error"]
        cfg_reply = next(iter(sess.get(f"mca/{rig}/config", timeout=3.0))).ok
        assert json.loads(cfg_reply.payload.to_string())["config_hash"] == cfg.hash
    finally:
        stop(collector)
        sess.close()
        assert stop(server) == 0

    # the subscriber saw every command, gap-free, finite and within limits
    got = protocol.platform_command_array((tmp_path / "commands.bin").read_bytes())
    assert len(got) > 3000
    assert np.all(np.diff(got["seq"].astype(np.int64)) == 1), "command sequence has gaps"
    _within_limits(got["row"], cfg)
    states = got["state"][np.r_[True, np.diff(got["state"]) != 0]].tolist()
    assert states[-4:] == [1, 2, 3, 0], states  # engaging, running, parking, idle

    # every channel of the MCAP decodes with the mcap library
    topics = _read_all_decoded(log)
    per_dof = set(CDR_TOPICS) - {"/platform/actuators"}  # a hexapod's only
    assert per_dof | {"/events", "/status"} <= set(topics)
    assert len(topics["/platform/command"]) >= len(got)
    assert topics["/platform/command"][-1]["seq"] >= got["seq"][-1]

    # the audit: nothing lost, parked on time, reproducible bit for bit
    rep = replay(log)
    assert rep["lost_samples"] == 0 and rep["command_seq_gaps"] == 0
    assert rep["limit_violations"] == 0 and rep["commands_finite"]
    # a latency per sample applied at a published tick (at rest the stream is a heartbeat)
    assert rep["accepted_samples"] >= rep["latency_samples"] > 3000
    from mca_server.log.replay import decode

    d = decode(log)
    acc = d.inputs[d.inputs["verdict"] == 0]
    last_rx = int(acc["receive_ns"].max())
    ticks = d.ticks[np.argsort(d.ticks["tick"])]
    moving = ticks[np.isin(ticks["state"], (1, 2, 3))]  # engaging, running, parking
    assert np.all(moving["publish_ns"] > 0), "a command of a moving platform was not published"
    parking = ticks[(ticks["state"] == 3) & (ticks["start_ns"] > last_rx)]
    idle_after = ticks[(ticks["state"] == 0) & (ticks["start_ns"] > last_rx)]
    stale_ms = (int(parking["start_ns"][0]) - last_rx) / 1e6
    assert stale_ms <= SUPERVISOR["stale_timeout_s"] * 1e3 + slack_ms, stale_ms
    park_s = (int(idle_after["start_ns"][0]) - int(parking["start_ns"][0])) / 1e9
    assert park_s <= SUPERVISOR["park_time_s"] + 0.01, park_s
    assert rep["deterministic"] is True, rep.get("determinism")


def _publish(pub: Any, seq: int, sf: list[float], ar: list[float] | None = None) -> None:
    pub.put(protocol.encode_vehicle_motion(seq, time.monotonic_ns(), sf, ar or [0.0, 0.0, 0.0]))


def test_estop_fault_reset_and_rejected_samples(tmp_path: Path, table: Path) -> None:
    port, rig = free_port(), f"es{os.getpid()}"
    ep = f"tcp/127.0.0.1:{port}"
    cfg_path = write_config(tmp_path, rig)
    cfg = config.load(cfg_path)
    log = tmp_path / "estop.mcap"
    server, _ = start_server(cfg_path, table, log, ep, tmp_path)
    sess = client(ep)
    from mca_server.wire.qos import HOT_QOS

    try:
        status = StatusWatch(sess, f"mca/{rig}/status")
        pub = sess.declare_publisher(f"mca/{rig}/vehicle/motion", **HOT_QOS)
        time.sleep(0.3)
        seq = 1
        stop_feed = [False]

        import threading

        def feed() -> None:
            nonlocal seq
            while not stop_feed[0]:
                _publish(pub, seq, [2.0, -1.5, 9.81], [0.0, 0.0, 0.05])
                seq += 1
                time.sleep(0.001)

        t = threading.Thread(target=feed, daemon=True)
        t.start()
        status.wait_for(lambda s: s["inputs_received"] > 50)
        assert control(sess, f"mca/{rig}/control", "engage")[0]
        status.wait_for(lambda s: s["state"] == "running", SUPERVISOR["engage_time_s"] + 1.5)
        time.sleep(0.5)
        stop_feed[0] = True
        t.join()
        # bad samples, with the feed stopped so their seq numbers are known exactly
        _publish(pub, seq, [float("nan"), 0.0, 9.81])  # non-finite
        _publish(pub, seq + 1, [1.0, 0.0, 9.81])  # good
        _publish(pub, seq + 1, [1.0, 0.0, 9.81])  # duplicate
        _publish(pub, seq - 5, [1.0, 0.0, 9.81])  # older
        _publish(pub, seq + 2, [1e6, 0.0, 9.81])  # out of range
        pub.put(b"\x00\x01\x00\x00\x01short")  # malformed
        ok, reply = control(sess, f"mca/{rig}/control", "estop")
        assert ok, reply
        status.wait_for(lambda s: s["state"] == "fault", 5.0)
        ok, reply = control(sess, f"mca/{rig}/control", "engage")
        assert not ok and reply["state"] == "fault", reply  # latched
        ok, reply = control(sess, f"mca/{rig}/control", "reset")
        assert ok, reply
        status.wait_for(lambda s: s["state"] == "idle", 3.0)
        st = status.wait_for(lambda s: s["rejected_malformed"] == 1, 2.0)
        counters = st["counters"]
        assert counters["rejected_nonfinite"] == 1 and counters["rejected_range"] == 1
        assert counters["rejected_order"] == 2
    finally:
        sess.close()
        assert stop(server) == 0
    rep = replay(log)
    assert rep["rejected_by_reason"] == {
        "non_finite": 1, "out_of_range": 1, "out_of_order": 2, "malformed_or_dropped": 1,
    }, rep["rejected_by_reason"]  # fmt: skip
    assert rep["limit_violations"] == 0 and rep["commands_finite"]
    assert "running->fault" in ",".join(rep["state_changes"]) or any(
        s.endswith("fault") or "->fault" in s for s in rep["state_changes"]
    )
    topics = _read_all_decoded(log)
    reasons = sorted(r["reason"] for r in topics["/input/rejected"])
    assert reasons == ["duplicate", "malformed", "nonfinite", "out_of_order", "out_of_range"]
    cmds = protocol.platform_command_array(
        b"".join(
            protocol.encode_platform_command(
                m["state"], m["seq"], m["tick"], m["stamp_ns"], m["input_seq"],
                [m[c] for c in protocol.COMMAND_COLUMNS],
            ) for m in topics["/platform/command"]
        )
    )  # fmt: skip
    _within_limits(cmds["row"], cfg)
    assert rep["deterministic"] is True, rep.get("determinism")


@pytest.mark.parametrize("loss_ms", KILL_LOSS_MS)
def test_kill_9_log_recovers_and_restart_is_idle(
    tmp_path: Path, table: Path, loss_ms: float
) -> None:
    port, rig = free_port(), f"k9{os.getpid()}"
    ep = f"tcp/127.0.0.1:{port}"
    cfg_path = write_config(tmp_path, rig)
    log = tmp_path / "killed.mcap"
    server, _ = start_server(cfg_path, table, log, ep, tmp_path)
    sess = client(ep)
    try:
        status = StatusWatch(sess, f"mca/{rig}/status")
        sim = mca("sim", "slalom", "--connect", ep, "--config", str(cfg_path), "--wait", "0.3",
                  stdout=subprocess.PIPE)  # fmt: skip
        status.wait_for(lambda s: s["inputs_received"] > 50)
        assert control(sess, f"mca/{rig}/control", "engage")[0]
        status.wait_for(lambda s: s["state"] == "running", SUPERVISOR["engage_time_s"] + 1.5)
        time.sleep(0.5)
        killed_ns = time.time_ns()
        server.send_signal(signal.SIGKILL)
        server.wait()
        sim.kill()
        sim.wait()
        out = tmp_path / "recovered.mcap"
        rep = recover(log, out)
        assert not rep.complete and rep.messages["/platform/command"] > 500
        with open(out, "rb") as f:
            last = max(m.log_time for _s, _c, m in make_reader(f).iter_messages(
                topics=["/platform/command"]))  # fmt: skip
        assert (killed_ns - last) / 1e6 < loss_ms, "more log lost than the bound"
        audit = replay(out, check_determinism=False)
        assert audit["lost_samples"] == 0 and audit["limit_violations"] == 0
        # a restarted server comes up idle, whatever the previous one was doing
        status.latest = {}
        server, _ = start_server(cfg_path, table, tmp_path / "restart.mcap", ep, tmp_path)
        st = status.wait_for(lambda s: s["ticks"] > 10, 5.0)
        assert st["state"] == "idle"
    finally:
        sess.close()
        stop(server)
