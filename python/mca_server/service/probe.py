"""``mca probe``: a running ``mca serve`` as a simulator and a platform on this machine see it.

The probe is both ends of the rig at once, with nothing but what docs/protocol.md gives a
client (eclipse-zenoh and the wire encoding): it publishes a drive as ``VehicleMotion`` at a
chosen rate, subscribes to the ``PlatformCommand`` stream, engages, parks, and stamps every
send and every receipt with its own ``CLOCK_MONOTONIC`` — one clock for both ends, so the
latency it reports is the one a simulator and a platform on this machine live with.

This module runs the probe and returns its raw record (:class:`ProbeRecord`); the figures
(latency and its split, parks, tick lateness, sender pauses, server CPU) are computed by
``mca_server.service.probe_report`` from the record and, when given, the server's MCAP log.

Threads: the sender (sleeps to absolute deadlines, stamps, publishes), zenoh's callback
thread (stamps each command on receipt and keeps its bytes; decoding waits until the end)
and the caller's thread (control requests, CPU samples). The garbage collector is off
while the drive runs, so no collection pause lands in a stamp.
"""

from __future__ import annotations

import contextlib
import gc
import json
import os
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import zenoh

from mca_server.errors import McaError
from mca_server.wire import protocol
from mca_server.wire.keys import RigKeys
from mca_server.wire.qos import HOT_QOS

_STATE_OFFSET = 5  # byte of PlatformCommand.state (docs/protocol.md §2.2)
_IDLE, _ENGAGING, _RUNNING = 0, 1, 2


@dataclass
class ProbeOptions:
    """How the probe drives the server."""

    rate_hz: float = 1000.0
    #: seconds with nothing sent before the drive: the server's idle CPU is measured then
    idle_s: float = 2.0
    #: samples at rest before the drive (s); None: the engage ramp + 0.5 s
    lead_s: float | None = None
    #: samples of the last row after the drive, before ``park`` (s)
    tail_s: float = 0.3
    #: the sender stops for ``pause_ms`` once, ``pause_at_s`` after its first sample (None:
    #: in the middle of the drive)
    pause_at_s: float | None = None
    pause_ms: float = 0.0
    #: engage again when the server parked on its own (an operator would), counted
    re_engage: bool = False
    #: first ``seq``; 0: the clock in µs (always above an earlier run's)
    first_seq: int = 0
    #: server process id for its CPU; None: the ``pid`` of the config reply
    pid: int | None = None
    #: SCHED_FIFO priority of the sending thread (0 = off; ignored where not permitted)
    realtime_priority: int = 0
    #: seconds after the first sample before ``engage``
    engage_after_s: float = 0.2


@dataclass
class ProbeRecord:
    """What the probe saw; every ``*_ns`` is this machine's ``CLOCK_MONOTONIC``."""

    rate_hz: float
    first_seq: int
    send_ns: np.ndarray  # int64, one per sample sent, index = seq - first_seq
    recv_ns: np.ndarray  # int64, one per command received, in receipt order
    commands: np.ndarray  # PLATFORM_COMMAND_DTYPE, the same order
    #: CLOCK_REALTIME − CLOCK_MONOTONIC (ns) when the probe started: converts the
    #: commands' ``stamp_ns`` (Unix time at publication) to this clock
    realtime_offset_ns: int
    #: control requests: {"request", "sent_ns", "ok", "tick", "state", "error"?}
    requests: list[dict[str, Any]] = field(default_factory=list)
    #: server CPU windows: {"idle": {...}, "running": {...}} with cpu_s, wall_s
    cpu: dict[str, dict[str, float]] = field(default_factory=dict)
    server_pid: int | None = None
    tick_rate_hz: float = 1000.0
    stale_timeout_s: float | None = None
    status_first: dict[str, Any] = field(default_factory=dict)
    status_last: dict[str, Any] = field(default_factory=dict)
    drive: str = ""

    def meta(self) -> dict[str, Any]:
        return {
            k: getattr(self, k)
            for k in (
                "rate_hz",
                "first_seq",
                "realtime_offset_ns",
                "requests",
                "cpu",
                "server_pid",
                "tick_rate_hz",
                "stale_timeout_s",
                "status_first",
                "status_last",
                "drive",
            )
        }

    def save(self, path: str | Path) -> None:
        """Write the record as one ``.npz`` (arrays and a JSON document)."""
        with open(path, "wb") as f:
            np.savez(
                f,
                send_ns=self.send_ns,
                recv_ns=self.recv_ns,
                commands=self.commands.view(np.uint8).reshape(-1),
                meta=np.frombuffer(json.dumps(self.meta()).encode(), np.uint8),
            )

    @classmethod
    def load(cls, path: str | Path) -> ProbeRecord:
        try:
            z = np.load(path)
            meta = json.loads(z["meta"].tobytes())
            cmds = z["commands"].view(protocol.PLATFORM_COMMAND_DTYPE)
            return cls(send_ns=z["send_ns"], recv_ns=z["recv_ns"], commands=cmds, **meta)
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise McaError(f"probe record '{path}' cannot be read: {exc}") from None


def cpu_seconds(pid: int | None) -> float | None:
    """utime + stime of process ``pid`` (s) from /proc/<pid>/stat; None if not readable."""
    if pid is None:
        return None
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = text[text.rindex(")") + 2 :].split()  # after "pid (comm) "
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def realtime_offset_ns() -> int:
    """CLOCK_REALTIME − CLOCK_MONOTONIC, from the tightest of a few paired reads."""
    best: tuple[int, int] | None = None
    for _ in range(20):
        a = time.monotonic_ns()
        r = time.time_ns()
        b = time.monotonic_ns()
        if best is None or b - a < best[0]:
            best = (b - a, r - (a + b) // 2)
    assert best is not None
    return best[1]


def _reply(
    session: zenoh.Session, key: str, payload: str | None, timeout_s: float
) -> dict[str, Any] | None:
    replies = list(session.get(key, payload=payload, timeout=timeout_s))
    if not replies:
        return None
    r = replies[0]
    body = r.ok.payload if r.ok is not None else r.err.payload  # type: ignore[union-attr]
    return dict(json.loads(body.to_string()), ok=r.ok is not None)


def server_document(session: zenoh.Session, keys: RigKeys, timeout_s: float) -> dict[str, Any]:
    """The server's config reply, retried until ``timeout_s`` (the server may be starting)."""
    deadline = time.monotonic() + timeout_s
    while True:
        doc = _reply(session, keys.config, None, 1.0)
        if doc is not None:
            return doc
        if time.monotonic() > deadline:
            raise McaError(
                f"probe: no reply on '{keys.config}' in {timeout_s:.0f} s: is "
                "`mca serve` running, and does --connect/--zenoh-config reach it?"
            )
        time.sleep(0.2)


class _Sender(threading.Thread):
    """Publishes ``rows`` at ``rate_hz`` on absolute deadlines, stamping each send."""

    def __init__(
        self,
        session: zenoh.Session,
        keys: RigKeys,
        rows: np.ndarray,
        opts: ProbeOptions,
        first_seq: int,
        pause_i: int,
    ) -> None:
        super().__init__(name="mca-probe-send", daemon=True)
        self.pub = session.declare_publisher(
            keys.vehicle_motion, encoding="application/cdr", **HOT_QOS
        )
        self.rows = rows[:, 1:7].tolist()
        self.send_ns = np.zeros(len(self.rows), dtype=np.int64)
        self.period_ns = round(1e9 / opts.rate_hz)
        self.first_seq = first_seq
        self.pause_i = pause_i
        self.pause_ns = round(opts.pause_ms * 1e6)
        self.realtime_priority = opts.realtime_priority
        self.stop = threading.Event()
        self.sent = 0
        self.t0_ns = 0

    def run(self) -> None:
        if self.realtime_priority > 0:
            with contextlib.suppress(PermissionError, OSError):
                param = os.sched_param(self.realtime_priority)
                os.sched_setscheduler(0, os.SCHED_FIFO, param)
        enc = protocol.encode_vehicle_motion
        put, stamps, period = self.pub.put, self.send_ns, self.period_ns
        self.t0_ns = t0 = time.monotonic_ns() + 5 * period
        shift = 0
        for i, row in enumerate(self.rows):
            if self.stop.is_set():
                break
            if i == self.pause_i:
                shift = self.pause_ns
            deadline = t0 + i * period + shift
            wait_ns = deadline - time.monotonic_ns()
            if wait_ns > 0:
                time.sleep(wait_ns * 1e-9)
            now = time.monotonic_ns()
            put(enc(self.first_seq + i, now, row[:3], row[3:]))
            stamps[i] = now
            self.sent = i + 1
        self.pub.undeclare()  # type: ignore[no-untyped-call]


def received_arrays(received: list[tuple[int, bytes]]) -> tuple[np.ndarray, np.ndarray]:
    """``(recv_ns, commands)`` of one snapshot of ``received``. A command can still arrive
    while the record is made (the subscriber's callback runs on zenoh's thread until its
    undeclaration has taken effect): reading the list twice once gave two arrays of
    different lengths."""
    got = list(received)  # one copy under the GIL: the callback appends under it too
    return (
        np.array([t for t, _ in got], dtype=np.int64),
        protocol.platform_command_array([p for _, p in got]),
    )


def _last_state(received: list[tuple[int, bytes]]) -> int:
    return received[-1][1][_STATE_OFFSET] if received else -1


def run_probe(
    session: zenoh.Session,
    keys: RigKeys,
    drive: np.ndarray,
    opts: ProbeOptions,
    *,
    say: Any = None,
    label: str = "",
) -> ProbeRecord:
    """Drive the server of ``keys`` with the ``(n, 7)`` drive (rows at ``opts.rate_hz``)."""
    say = say or (lambda *_a, **_k: None)
    doc = server_document(session, keys, 20.0)
    cfg = doc.get("config", {})
    sup = cfg.get("supervisor", {})
    engage_s = float(sup.get("engage_time_s", 2.0))
    park_s = float(sup.get("park_time_s", 4.0))
    pid = opts.pid if opts.pid is not None else doc.get("pid")
    first_seq = opts.first_seq or time.time_ns() // 1000
    lead_s = engage_s + 0.5 if opts.lead_s is None else opts.lead_s
    rest = np.repeat(drive[:1], round(lead_s * opts.rate_hz), axis=0)
    tail = np.repeat(drive[-1:], round(opts.tail_s * opts.rate_hz), axis=0)
    rows = np.vstack([rest, drive, tail])
    pause_i = -1
    if opts.pause_ms > 0:
        at_s = opts.pause_at_s
        pause_i = len(rest) + len(drive) // 2 if at_s is None else round(at_s * opts.rate_hz)

    received: list[tuple[int, bytes]] = []
    statuses: list[dict[str, Any]] = []

    def on_command(sample: zenoh.Sample) -> None:
        received.append((time.monotonic_ns(), sample.payload.to_bytes()))

    def on_status(sample: zenoh.Sample) -> None:
        statuses.append(json.loads(sample.payload.to_string()))

    sub_cmd = session.declare_subscriber(keys.platform_command, on_command)
    sub_st = session.declare_subscriber(keys.status, on_status)
    record = ProbeRecord(
        rate_hz=opts.rate_hz,
        first_seq=first_seq,
        send_ns=np.zeros(0, np.int64),
        recv_ns=np.zeros(0, np.int64),
        commands=np.zeros(0, protocol.PLATFORM_COMMAND_DTYPE),
        realtime_offset_ns=realtime_offset_ns(),
        server_pid=pid,
        tick_rate_hz=float(doc.get("tick_rate_hz", 1000.0)),
        stale_timeout_s=sup.get("stale_timeout_s"),
        drive=label,
    )
    try:
        _wait(lambda: len(received) > 0, 10.0, "probe: no platform command from the server")
        time.sleep(0.3)  # a new subscription's route settles (service_helpers.py)
        _wait(
            lambda: _last_state(received) == _IDLE,
            park_s + 2.0,
            "probe: the server is not idle (another client engaged it?)",
        )
        c0, w0 = cpu_seconds(pid), time.monotonic()
        time.sleep(opts.idle_s)
        _cpu_window(record, "idle", c0, w0)
        del received[:]
        sender = _Sender(session, keys, rows, opts, first_seq, pause_i)
        say(
            f"mca probe: {len(rows)} samples at {opts.rate_hz:g} Hz ({len(rows) / opts.rate_hz:.1f}"
            f" s) on {keys.vehicle_motion}, server pid {pid}",
            flush=True,
        )
        gc_was = gc.isenabled()
        gc.disable()
        try:
            sender.start()
            _wait(lambda: sender.sent > 0, 5.0, "probe: the sender did not start")
            time.sleep(opts.engage_after_s)
            _request(session, keys, "engage", record)
            _wait(
                lambda: _last_state(received) == _RUNNING or not sender.is_alive(),
                engage_s + 2.0,
                "probe: the server did not reach 'running'",
            )
            c0, w0 = cpu_seconds(pid), time.monotonic()
            last_engage = time.monotonic()
            while sender.is_alive():
                sender.join(timeout=0.1)
                if (
                    opts.re_engage
                    and _last_state(received) == _IDLE
                    and time.monotonic() - last_engage > 0.5
                ):
                    last_engage = time.monotonic()
                    _request(session, keys, "engage", record)
            _cpu_window(record, "running", c0, w0)
            _request(session, keys, "park", record)
            with contextlib.suppress(McaError):  # parking past the timeout: reported
                _wait(lambda: _last_state(received) == _IDLE, park_s + 2.0, "")
            time.sleep(0.05)
        finally:
            sender.stop.set()
            sender.join(timeout=5.0)
            if gc_was:
                gc.enable()
    finally:
        sub_cmd.undeclare()  # type: ignore[no-untyped-call]
        sub_st.undeclare()  # type: ignore[no-untyped-call]
    record.send_ns = sender.send_ns[: sender.sent].copy()
    record.recv_ns, record.commands = received_arrays(received)
    if statuses:
        record.status_first, record.status_last = statuses[0], statuses[-1]
    return record


def _cpu_window(record: ProbeRecord, name: str, c0: float | None, w0: float) -> None:
    c1, w1 = cpu_seconds(record.server_pid), time.monotonic()
    if c0 is not None and c1 is not None:
        record.cpu[name] = {"cpu_s": round(c1 - c0, 3), "wall_s": round(w1 - w0, 3)}


def _request(session: zenoh.Session, keys: RigKeys, req: str, record: ProbeRecord) -> None:
    sent = time.monotonic_ns()
    reply = _reply(session, keys.control, req, 3.0) or {"ok": False, "error": "no reply"}
    record.requests.append({"request": req, "sent_ns": sent, **reply})


def _wait(cond: Any, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not cond():
        if time.monotonic() > deadline:
            raise McaError(what or "timeout")
        time.sleep(0.005)
