"""``mca probe`` against a real ``mca serve`` in another process (real Zenoh, real MCAP).

Only gross bounds (counts, no park, latency finite and under a second): the figures
themselves are the benchmark's business (docs/service.md), not the test gate's.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from mca_server.drives import scenarios
from mca_server.service.probe import ProbeRecord, cpu_seconds
from mca_server.service.probe_report import summarise
from service_helpers import free_port, service_table, start_server, stop, write_config


def _short_drive(tmp: Path) -> Path:
    d = scenarios.drive("double_lane_change")
    d = d[(d[:, 0] >= 2.0) & (d[:, 0] <= 3.5)].copy()
    d[:, 0] -= d[0, 0]
    path = tmp / "short.csv"
    scenarios.save_csv(path, d)
    return path


def _probe(tmp: Path, ep: str, cfg: Path, log: Path, *extra: str) -> tuple[int, dict[str, Any]]:
    record = tmp / "probe.npz"
    out = subprocess.run(
        [sys.executable, "-m", "mca_server", "probe", str(_short_drive(tmp)), "--connect", ep,
         "--config", str(cfg), "--log", str(log), "--idle-s", "0.5", "--record", str(record),
         "--json", *extra],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert out.stdout, out.stderr
    return out.returncode, json.loads(out.stdout)


@pytest.fixture()
def server(tmp_path: Path) -> Any:
    rig = f"probe{os.getpid()}"
    ep = f"tcp/127.0.0.1:{free_port()}"
    cfg = write_config(tmp_path, rig)
    log = tmp_path / "serve.mcap"
    proc, doc = start_server(cfg, service_table(), log, ep, tmp_path)
    yield ep, cfg, log, doc
    assert stop(proc) == 0


def test_probe_against_a_real_server(tmp_path: Path, server: Any) -> None:
    ep, cfg, log, doc = server
    assert doc["pid"] != os.getpid() and cpu_seconds(doc["pid"]) is not None
    code, s = _probe(tmp_path, ep, cfg, log)
    assert code == 0, s
    sent = s["sender"]["samples"]
    lead_tail_s = 2.0 + 0.5 + 0.3  # engage ramp of the test config + 0.5 s, tail
    assert sent == round(lead_tail_s * 1000) + 1501
    # every sample reached a command; the commands flowed the whole time, none lost
    assert s["latency_samples"] == sent and s["samples_without_command"] == 0
    assert s["commands"]["lost_commands"] == 0
    assert s["commands"]["commands"] >= 0.9 * sent
    assert s["unrequested_parks"] == 0, s["unrequested"]
    changes = [c.split("@")[0] for c in s["state_changes"]]
    assert changes[:4] == ["idle->engaging", "engaging->running", "running->parking",
                           "parking->idle"], changes  # fmt: skip
    # every state change in the server's /events says why
    reasons = [r.split(": ", 1)[1] for r in s["state_reasons"]]
    assert reasons[:3] == ["engage requested", "engage ramp done", "park requested"], reasons
    assert reasons[3] in ("at neutral", "park time elapsed"), reasons
    lat = s["latency_us"]
    assert all(math.isfinite(lat[k]) and 0 < lat[k] < 1e6 for k in ("p50", "p99", "max")), lat
    assert lat["p50"] <= lat["p99"] <= lat["max"]
    # the split from the log adds up to the latency sample by sample, so its medians are
    # each below the total's maximum, and it covers every sample
    sp = s["split"]
    assert sp["source"].startswith("server log") and sp["samples"] == sent
    for part in ("send_to_server_receive_us", "receive_to_publish_us", "publish_to_receive_us"):
        assert sp[part]["p50"] is not None and sp[part]["p50"] <= lat["max"], (part, sp)
    assert s["tick_lateness_log"]["ticks"] >= s["commands"]["commands"] * 0.99
    cpu = s["server_cpu"]
    assert cpu["pid"] == doc["pid"] and 0 < cpu["running_pct_of_one_core"] < 200
    assert s["sender"]["gaps_over_40ms"] >= 0


def test_probe_record_round_trip_and_split_without_log(tmp_path: Path, server: Any) -> None:
    ep, cfg, log, _doc = server
    code, with_log = _probe(tmp_path, ep, cfg, log)
    assert code == 0, with_log
    rec = ProbeRecord.load(tmp_path / "probe.npz")
    assert len(rec.send_ns) == with_log["sender"]["samples"]
    assert np.all(np.diff(rec.send_ns) > 0) and np.all(np.diff(rec.recv_ns) >= 0)
    again = summarise(rec, log)
    assert again["latency_us"] == with_log["latency_us"]
    alone = summarise(rec)  # publish stamps from the commands themselves
    assert alone["split"]["source"].startswith("command stamp_ns")
    assert alone["split"]["samples"] == with_log["latency_samples"]
    assert "tick_lateness_log" not in alone


def test_a_40_ms_sender_pause_does_not_park(tmp_path: Path, server: Any) -> None:
    """Hold, then act: a gap shorter than the stale timeout holds the last reference."""
    ep, cfg, log, doc = server
    assert doc["config"]["supervisor"]["stale_timeout_s"] > 0.08  # well above the pause
    code, s = _probe(tmp_path, ep, cfg, log, "--pause-ms", "40")
    # the pause happened (a late send just before it shortens the gap a little)
    assert s["sender"]["gap_ms"]["max"] >= 30.0, s["sender"]
    assert s["unrequested_parks"] == 0, s["unrequested"]
    assert code == 0


def test_the_record_reads_the_received_commands_once() -> None:
    from mca_server.service.probe import received_arrays
    from mca_server.wire import protocol

    def command(tick: int) -> tuple[int, bytes]:
        row = [0.0] * len(protocol.COMMAND_COLUMNS)
        return 1000 + tick, protocol.encode_platform_command(2, tick, tick, 0, tick, row)

    class Growing(list):  # type: ignore[type-arg]
        """A command arrives each time the list is read, as from zenoh's thread."""

        def __iter__(self) -> Any:
            seen = self.copy()
            self.append(command(len(seen)))
            return iter(seen)

    received = Growing([command(k) for k in range(5)])
    recv_ns, commands = received_arrays(received)
    assert len(recv_ns) == len(commands) == 5
    assert commands["tick"].tolist() == [0, 1, 2, 3, 4] and recv_ns.tolist()[-1] == 1004
