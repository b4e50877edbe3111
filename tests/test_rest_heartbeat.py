"""At rest (idle or fault, the command unchanged) the server publishes a heartbeat of
``service.rest_command_rate_hz`` instead of every tick; an engage is published at the tick
it is applied, and from then on every tick's command. Real ``mca serve`` in another process,
real Zenoh on loopback, the real MCAP log."""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np

import service_helpers as svc
from mca_server.log import replay
from mca_server.wire import protocol

IDLE, ENGAGING = 0, 1


def test_idle_is_a_heartbeat_and_an_engage_goes_out_at_once(tmp_path: Path) -> None:
    port, rig = svc.free_port(), f"rest{os.getpid()}"
    ep = f"tcp/127.0.0.1:{port}"
    cfg = svc.write_config(tmp_path, rig, service={"rest_command_rate_hz": 50.0})
    log = tmp_path / "rest.mcap"
    server, _ = svc.start_server(cfg, svc.service_table(), log, ep, tmp_path)
    collector = svc.start_collector(ep, rig, tmp_path / "commands.bin")
    sess = svc.client(ep)
    try:
        time.sleep(0.6)
        ok, reply = svc.control(sess, f"mca/{rig}/control", "engage")
        assert ok, reply
        time.sleep(0.6)  # engaging, then (no input comes) the stale-input park, then idle
    finally:
        svc.stop(collector)
        sess.close()  # type: ignore[no-untyped-call]
        assert svc.stop(server) == 0
    cmds = protocol.platform_command_array((tmp_path / "commands.bin").read_bytes())
    tick = cmds["tick"].astype(np.int64)
    engaging = tick[cmds["state"] == ENGAGING]
    # before the engage (after it, no input comes: the stale input parks, back to idle)
    idle = tick[(cmds["state"] == IDLE) & (tick < engaging[0])]
    assert len(idle) >= 3, idle
    assert np.all(np.diff(idle) == 20), idle  # 1 kHz / 50 Hz, counted in ticks, not time
    moved = tick[cmds["state"] != IDLE]
    after = tick[(cmds["state"] == IDLE) & (tick > moved[-1])]
    assert len(after) >= 3 and np.all(np.diff(after) == 20), after  # at rest again
    assert len(engaging) >= 50 and np.all(np.diff(engaging) == 1)  # every tick once moving
    assert np.all(np.diff(cmds["seq"].astype(np.int64)) == 1)  # seq counts what was put

    d = replay.decode(log)
    engage = [e for e in d.events if e.get("kind") == "request" and e.get("accepted")]
    assert engaging[0] == engage[0]["tick"], "the engage waited for a heartbeat"
    ticks = d.ticks[np.argsort(d.ticks["tick"])]
    assert np.all(np.diff(ticks["tick"].astype(np.int64)) == 1), "every tick is logged"
    skipped = int(np.sum(ticks["publish_ns"] == 0))
    assert skipped == len(ticks) - len(d.commands) and skipped > 0
    status = [json.loads(p)["commands_skipped_at_rest"] for p in d.log.topics["/status"].parts]
    assert status and 0 < status[-1] <= skipped
    # the audits read such a log: the re-run matches every published command, and the
    # re-cue compares every tick with the command the platform held at it
    assert replay.determinism(d, svc.service_table(), 1000.0)["deterministic"] is True
    assert replay.recue(d, svc.service_table(), 1000.0)["ticks"] == len(ticks)
