"""The Rust data plane (``_core.Link``, crate ``mca_link``): its codecs agree with the Python
reference byte for byte, and a server whose interpreter is held (a Python busy loop with
the GIL, 200 ms) keeps taking inputs and publishing commands at the tick rate. Real
processes, real Zenoh on loopback, a real MCAP log."""

from __future__ import annotations

import os
import signal
import struct
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mca_server import _core
from mca_server.errors import ProtocolError
from mca_server.log import replay
from mca_server.service.server import DEBUG_HOLD_GIL_ENV
from mca_server.wire import protocol
from mca_server.wire.qos import HOT_QOS
from service_helpers import (
    client,
    control,
    free_port,
    service_table,
    start_collector,
    start_server,
    stop,
    write_config,
)

finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
any_float = st.floats(width=64)


@settings(derandomize=True, max_examples=300)
@given(
    state=st.integers(0, 4),
    seq=st.integers(0, 2**64 - 1),
    tick=st.integers(0, 2**64 - 1),
    stamp_ns=st.integers(-(2**63), 2**63 - 1),
    input_seq=st.integers(0, 2**64 - 1),
    row=st.lists(any_float, min_size=19, max_size=19),
)
def test_rust_command_encoder_is_the_python_one(
    state: int, seq: int, tick: int, stamp_ns: int, input_seq: int, row: list[float]
) -> None:
    ours = _core.encode_platform_command(state, seq, tick, stamp_ns, input_seq, row)
    ref = protocol.encode_platform_command(state, seq, tick, stamp_ns, input_seq, row)
    assert ours == ref


@settings(derandomize=True, max_examples=200)
@given(
    seq=st.integers(0, 2**64 - 1),
    stamp_ns=st.integers(-(2**63), 2**63 - 1),
    sf=st.lists(finite, min_size=3, max_size=3),
    ar=st.lists(finite, min_size=3, max_size=3),
)
def test_rust_motion_decoder_reads_what_python_writes(
    seq: int, stamp_ns: int, sf: list[float], ar: list[float]
) -> None:
    payload = protocol.encode_vehicle_motion(seq, stamp_ns, sf, ar)
    assert _core.decode_vehicle_motion(payload) == (seq, stamp_ns, sf, ar)


@pytest.mark.parametrize(
    "payload",
    [
        b"\x00\x01\x00\x00\x01short",
        protocol.encode_vehicle_motion(1, 2, [0, 0, 9.81], [0, 0, 0]) + b"\x00",
        b"\x00\x00\x00\x00" + protocol.encode_vehicle_motion(1, 2, [0] * 3, [0] * 3)[4:],
        protocol.encode_vehicle_motion(1, 2, [0] * 3, [0] * 3)[:4] + b"\x02" + bytes(71),
    ],
    ids=["short", "long", "big-endian-header", "version-2"],
)
def test_rust_and_python_reject_the_same_payloads_with_the_same_reason(payload: bytes) -> None:
    with pytest.raises(ProtocolError) as ours:
        _core.decode_vehicle_motion(payload)
    with pytest.raises(ProtocolError) as ref:
        protocol.decode_vehicle_motion(payload)
    assert str(ours.value) == str(ref.value)


def _feed(
    pub: object, stop_feed: threading.Event, t0_seq: int, sent: list[tuple[int, int]]
) -> None:
    """Send at 1 kHz; ``sent`` gets ``(seq, CLOCK_MONOTONIC ns)`` of each put."""
    seq = t0_seq
    next_ns = time.monotonic_ns()
    while not stop_feed.is_set():
        fx = 0.5 * np.sin(seq * 1e-3)
        sent.append((seq, time.monotonic_ns()))
        pub.put(protocol.encode_vehicle_motion(seq, time.monotonic_ns(), [fx, 0.0, 9.81],  # type: ignore[attr-defined]
                                               [0.0, 0.0, 0.0]))  # fmt: skip
        seq += 1
        next_ns += 1_000_000
        time.sleep(max(0.0, (next_ns - time.monotonic_ns()) / 1e9))


def _gil_hold_run(
    tmp_path: Path,
) -> tuple[np.ndarray, dict[str, int], list[int], list[tuple[int, int]]]:
    """Commands seen by another process, the logged hold, the /status log times, the sends."""
    port, rig = free_port(), f"gil{os.getpid()}"
    ep = f"tcp/127.0.0.1:{port}"
    cfg = write_config(tmp_path, rig)
    log = tmp_path / "gil.mcap"
    os.environ[DEBUG_HOLD_GIL_ENV] = "200"
    try:
        server, _ = start_server(cfg, service_table(), log, ep, tmp_path)
    finally:
        del os.environ[DEBUG_HOLD_GIL_ENV]
    collector = start_collector(ep, rig, tmp_path / "commands.bin")
    sess = client(ep)
    stop_feed = threading.Event()
    sent: list[tuple[int, int]] = []
    try:
        pub = sess.declare_publisher(f"mca/{rig}/vehicle/motion", **HOT_QOS)
        feeder = threading.Thread(target=_feed, args=(pub, stop_feed, 1, sent), daemon=True)
        feeder.start()
        time.sleep(0.5)
        assert control(sess, f"mca/{rig}/control", "engage")[0]
        time.sleep(0.5)
        server.send_signal(signal.SIGUSR1)
        time.sleep(1.0)
        stop_feed.set()
        feeder.join()
    finally:
        stop(collector)
        sess.close()  # type: ignore[no-untyped-call]
        assert stop(server) == 0
    cmds = protocol.platform_command_array((tmp_path / "commands.bin").read_bytes())
    d = replay.decode(log)
    holds = [e for e in d.events if e.get("kind") == "gil_held"]
    assert len(holds) == 1, d.events
    status_t = sorted(int(t) for t in d.log.topic("/status").log_time_ns)
    return cmds, holds[0], status_t, sent


def test_commands_and_inputs_keep_flowing_while_the_gil_is_held(tmp_path: Path) -> None:
    cmds, hold, status_t, sent = _gil_hold_run(tmp_path)
    held_s = (hold["end_unix_ns"] - hold["start_unix_ns"]) / 1e9
    assert held_s >= 0.19
    # the interpreter really stood still: no status was put for most of the hold
    offset = hold["start_unix_ns"] - hold["start_ns"]
    inside = [t for t in status_t if hold["start_ns"] + 60e6 < t - offset < hold["end_ns"] - 10e6]
    assert inside == [], "the Python status thread ran during the hold"
    during = cmds[
        (cmds["stamp_ns"] >= hold["start_unix_ns"]) & (cmds["stamp_ns"] <= hold["end_unix_ns"])
    ]
    # gross bounds (a loaded 2-core machine): most ticks published, most inputs applied
    assert len(during) >= 0.5 * held_s * 1000, len(during)
    assert np.all(np.diff(during["seq"].astype(np.int64)) == 1)
    # the inputs sent during the hold were applied during it (the sender is a Python thread
    # of this process: on a loaded machine it may send fewer, or in bunches)
    in_hold = [q for q, t in sent if hold["start_ns"] <= t <= hold["end_ns"] - 20_000_000]
    assert len(in_hold) >= 20, f"the test's sender sent {len(in_hold)} samples in the hold"
    assert int(during["input_seq"].max()) >= max(in_hold)
    assert len(np.unique(during["input_seq"])) >= 10


@pytest.mark.timing
def test_commands_stay_on_the_1khz_grid_while_the_gil_is_held(tmp_path: Path) -> None:
    cmds, hold, _, _ = _gil_hold_run(tmp_path)
    held_s = (hold["end_unix_ns"] - hold["start_unix_ns"]) / 1e9
    during = cmds[
        (cmds["stamp_ns"] >= hold["start_unix_ns"]) & (cmds["stamp_ns"] <= hold["end_unix_ns"])
    ]
    assert len(during) >= 0.95 * held_s * 1000
    assert np.max(np.diff(during["stamp_ns"].astype(np.int64))) < 5e6
    # inputs keep being applied: the command's input_seq never stands still for 20 ticks (the
    # sender, a Python thread of this test, delivers some samples in bunches)
    seq = during["input_seq"].astype(np.int64)
    changes = np.flatnonzero(np.diff(seq) > 0)
    assert len(changes) and np.max(np.diff(np.r_[0, changes, len(seq) - 1])) < 20


def test_struct_sizes_are_the_documented_ones() -> None:
    assert struct.calcsize("<4sBB6xQQqQ19d") == len(
        _core.encode_platform_command(0, 0, 0, 0, 0, [0.0] * 19)
    )
