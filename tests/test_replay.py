"""``mca replay``: the audit's figures on a log with known timing, and the determinism check
against the real core (a log made by running ``_core.Cueing`` itself, then one bit flipped)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from mca_server import _core
from mca_server.cli import main as cli_main
from mca_server.drives import scenarios
from mca_server.log.channels import open_mcap_log
from mca_server.log.recorder import Recorder
from mca_server.table.file_format import table_hash
from mca_server.wire import protocol
from service_helpers import base_config, service_table

PERIOD_NS = 1_000_000
T0_NS = 10_000_000_000


@pytest.fixture(scope="module")
def table() -> Path:
    return service_table()


def _write_log(
    path: Path,
    table: Path,
    n: int,
    *,
    flip_tick: int | None = None,
    late: dict[int, int] | None = None,
    writer: Any = Recorder,
) -> dict[str, int]:
    """Cue a drive with the real core (one input per tick, engage at tick 5) and log it the
    way the server does; known latencies (rx 300 µs before the tick, publish 50 µs after),
    a lost sample (seq 40 never sent) and late ticks (``late``: tick → lateness µs)."""
    cfg = base_config()
    drive = scenarios.drive("double_lane_change")
    cue = _core.Cueing(str(table), "mpc", 1000.0, True)
    rec = writer(
        path,
        metadata={"config": {"json": json.dumps(cfg.to_dict()), "tick_rate_hz": "1000.0",
                             "table_hash": table_hash(table), "table_path": str(table),
                             "table_attachment": ""}},
    )  # fmt: skip
    late = late or {}
    seq = 0
    for k in range(n):
        start = T0_NS + k * PERIOD_NS + late.get(k, 0) * 1000
        if k == 5:
            cue.request("engage")
            rec.put_json("/events", start, {"kind": "request", "tick": k, "request": "engage",
                                            "accepted": True})  # fmt: skip
        sample = None
        if k >= 2:
            seq += 1
            if seq == 40:
                seq += 1  # lost on the way
            row = drive[k % len(drive)]
            stamp = T0_NS + k * PERIOD_NS - 400_000
            rx = start - 300_000
            sample = [float(seq), stamp * 1e-9, *row[1:7]]
            rec.put("/vehicle/motion", rx, protocol.encode_received_motion(
                0, seq, stamp, rx, k, row[1:4], row[4:7]))  # fmt: skip
        cmd = cue.step(sample)
        state = protocol.STATES.index(cue.state)
        pub = start + 50_000
        data = protocol.encode_platform_command(state, k + 1, k, pub, seq, cmd.tolist())
        if k == flip_tick:
            b = bytearray(data)
            b[44 + 8 * 17] ^= 1  # lowest mantissa bit of fy
            data = bytes(b)
        rec.put("/platform/command", pub, data)
        rec.put("/tick", start, protocol.encode_tick_timing(
            state, 15, k, seq, T0_NS + k * PERIOD_NS, start, start + 5000, start - 300_000,
            pub, late.get(k, 0) + 0.5, 4.0, [0, 0, 0, 0], [0] * 4, [0, 0]))  # fmt: skip
    rec.close()
    return {"inputs": seq - 1}


# the Python recorder and the Rust writer (``_core.McapLog``) write the same log
WRITERS = [pytest.param(Recorder, id="python"), pytest.param(open_mcap_log, id="rust")]


@pytest.mark.parametrize("writer", WRITERS)
def test_replay_numbers(
    tmp_path: Path, table: Path, capsys: pytest.CaptureFixture[str], writer: Any
) -> None:
    log = tmp_path / "b.mcap"
    _write_log(log, table, 3000, late={1000: 2500, 2000: 1500}, writer=writer)
    assert cli_main(["replay", str(log), "--json", "--log-table", str(table)]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["ticks"] == 3000 and rep["commands"] == 3000
    assert rep["late_ticks"] == 1  # 2.5 ms late; 1.5 ms is not "late" (> 2 ms)
    assert rep["max_lateness_us"] == pytest.approx(2500.5)
    # every input received 300 µs before its tick starts and published 50 µs after it starts
    lat = rep["latency_us"]
    assert lat["p50"] == pytest.approx(350.0) and lat["p99"] == pytest.approx(350.0)
    assert lat["max"] == pytest.approx(350.0)
    # jitter: the two late ticks shift their start (both sides of each)
    jit = rep["period_jitter_us"]
    assert jit["p50"] == pytest.approx(0.0) and jit["max"] == pytest.approx(2500.0)
    assert rep["lost_samples"] == 1 and rep["rejected_samples"] == 0
    assert rep["command_seq_gaps"] == 0 and rep["limit_violations"] == 0
    assert rep["deterministic"] is True, rep["determinism"]
    assert rep["determinism"]["compared_ticks"] == 3000


def test_one_flipped_bit_is_not_deterministic(
    tmp_path: Path, table: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log = tmp_path / "c.mcap"
    _write_log(log, table, 1500, flip_tick=1234)
    assert cli_main(["replay", str(log), "--json", "--log-table", str(table)]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["deterministic"] is False
    assert rep["determinism"]["mismatched_ticks"] == 1
    assert rep["determinism"]["first_mismatch_tick"] == 1234


def test_recue_with_another_table_and_text_output(
    tmp_path: Path, table: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log = tmp_path / "d.mcap"
    _write_log(log, table, 1500)
    assert cli_main(["replay", str(log), "--log-table", str(table), "--table", str(table)]) == 0
    out = capsys.readouterr().out
    assert "input->command latency us: p50 350.0" in out
    assert "deterministic: True" in out and "re-cue with" in out
    from mca_server.log.replay import replay

    rep = replay(log, table=table, recue_table=table)
    # the same table re-cues to exactly the logged commands
    assert all(v == 0.0 for v in rep["recue"]["max_abs_diff"].values())
    assert (
        rep["recue"]["tracking_rms_m_s2"]["logged"] == rep["recue"]["tracking_rms_m_s2"]["recued"]
    )
