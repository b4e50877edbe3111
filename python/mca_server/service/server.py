"""``mca serve``: the cueing server on Zenoh.

Threads (the 1 kHz tick itself runs in the core's Rust thread, without the GIL):

- **input**: takes vehicle samples from a zenoh ring channel (no Python callback per sample
  in zenoh's thread), decodes them and pushes them into the ``Engine`` (never blocks);
- **drain**: ``engine.wait()`` (GIL released), ``engine.drain()``, publishes one
  ``PlatformCommand`` per tick (express, ``CongestionControl.BLOCK``, real-time priority),
  publishes the status at ``service.status_rate_hz`` and hands everything to the recorder;
- **recorder** (``mca_server.log.recorder``): writes the MCAP file, flushing every 50 ms;
- zenoh's own threads answer the ``control`` and ``config`` queryables (callbacks, rare).

A liveliness token ``<prefix>/<rig>/alive`` is held while the server runs. ``SIGINT`` /
``SIGTERM`` stop it cleanly: inputs stop, the engine stops, the last commands are
published and logged and the MCAP file is finished.
"""

from __future__ import annotations

import collections
import contextlib
import json
import os
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import zenoh

from mca_server.config import Config
from mca_server.errors import McaError, ProtocolError
from mca_server.kinematics.guard import ActuatorGuard
from mca_server.log.recorder import Recorder
from mca_server.log.tick_rows import TICK_INDEX, encode_tick
from mca_server.native import core_hash, native_core
from mca_server.service.actuator_out import ActuatorOut
from mca_server.service.process_memory import lock_memory, realtime_threads, tune_malloc
from mca_server.service.table_choice import check_table_matches
from mca_server.service.zenoh_config import server_config
from mca_server.table.file_format import table_hash
from mca_server.version import __version__
from mca_server.wire import protocol
from mca_server.wire.keys import CONTROL_REQUESTS, RigKeys
from mca_server.wire.qos import HOT_QOS

_INPUT_RING = 8192  # samples buffered between zenoh and the input thread (8 s at 1 kHz)
#: core reject reason → ReceivedMotion.verdict code (docs/protocol.md)
_VERDICT_CODES = {None: 0, "nonfinite": 1, "out_of_range": 2, "duplicate": 3, "out_of_order": 3}


@dataclass
class ServerOptions:
    """What ``mca serve`` needs besides the config."""

    table_path: Path
    log_path: Path | None = None  # None: <service.log_dir>/mca-<rig>-<utc>.mcap
    zenoh_config: zenoh.Config | None = None  # None: from service.zenoh_config / defaults
    attach_table_max_bytes: int = 16 * 1024 * 1024


class Server:
    """One rig's cueing server. ``start()`` → running; ``stop()`` → clean shutdown."""

    def __init__(self, cfg: Config, options: ServerOptions) -> None:
        self.cfg = cfg
        self.options = options
        self.keys = RigKeys(cfg.service.prefix, cfg.service.rig)
        self.table_path = Path(options.table_path)
        self.table_hash = table_hash(self.table_path)
        check_table_matches(cfg, self.table_path)
        self._core = native_core()
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._cmd_seq = 0
        self._guard = ActuatorGuard.of(cfg)  # a hexapod: IK + limit check of every command
        self._act: ActuatorOut | None = None
        self._rejected_malformed = 0
        self._dropped_full = 0
        # (seq, stamp_ns, values) of every sample pushed, in push order: the core reports
        # verdicts in the same order, so the drain thread pairs them to log the values.
        self._pushed: collections.deque[tuple[int, int, list[float]]] = collections.deque()
        # control requests waiting for the core's verdict (applied at the next tick)
        self._verdicts: collections.deque[_PendingRequest] = collections.deque()
        self._last_status = 0.0
        self.log_path = options.log_path or self._default_log_path()
        self.engine: Any = None
        self.session: zenoh.Session | None = None
        self.recorder: Recorder | None = None
        self.realtime = ""  # outcome of the SCHED_FIFO request for the I/O threads
        self.memory = ""  # outcome of the malloc tuning

    def _default_log_path(self) -> Path:
        stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
        return Path(self.cfg.service.log_dir) / f"mca-{self.cfg.service.rig}-{stamp}.mcap"

    @property
    def commands_published(self) -> int:
        return self._cmd_seq

    # ---- lifecycle ---------------------------------------------------------------------

    def config_document(self) -> dict[str, Any]:
        """What the ``config`` queryable answers (and the log's metadata holds)."""
        return {
            "version": __version__,
            "prefix": self.cfg.service.prefix,
            "rig": self.cfg.service.rig,
            "config_hash": self.cfg.hash,
            "table_path": str(self.table_path),
            "table_hash": self.table_hash,
            "tick_rate_hz": self.cfg.engine.tick_rate_hz,
            "pid": os.getpid(),  # the server's CPU, for `mca probe` on the same machine
            "config": self.cfg.to_dict(),
        }

    def start(self) -> None:
        # Python only moves bytes here; a short switch interval keeps the drain thread from
        # waiting 5 ms (the default) for the GIL behind the recorder or the input thread.
        sys.setswitchinterval(2e-4)
        self.memory = tune_malloc()  # before any thread of the server starts
        doc = self.config_document()
        table_bytes = self.table_path.read_bytes()
        attachments = [("config.json", "application/json", json.dumps(doc["config"]).encode())]
        if len(table_bytes) <= self.options.attach_table_max_bytes:
            attachments.append((self.table_path.name, "application/octet-stream", table_bytes))
        self.recorder = Recorder(
            self.log_path,
            metadata={
                "config": {
                    "config_hash": self.cfg.hash,
                    "table_hash": self.table_hash,
                    "table_path": str(self.table_path),
                    "table_attachment": self.table_path.name if len(attachments) > 1 else "",
                    "json": json.dumps(doc["config"]),
                    "rig": self.cfg.service.rig,
                    "prefix": self.cfg.service.prefix,
                    "tick_rate_hz": repr(self.cfg.engine.tick_rate_hz),
                    "core_sha256": core_hash(),
                }
            },
            attachments=attachments,
            flush_interval_s=self.cfg.service.flush_interval_s,
        )
        e = self.cfg.engine
        self.engine = self._core.Engine(
            str(self.table_path),
            tick_rate_hz=e.tick_rate_hz,
            spin_us=e.spin_us,
            realtime_priority=e.realtime_priority,
            phase_lock=bool(e.phase_lock),
            phase_target_us=e.phase_target_us,
            input_wait_us=e.input_wait_us,
        )
        zconf = self.options.zenoh_config
        if zconf is None:
            zconf = server_config(self._zenoh_config_path())
        try:
            self.session = zenoh.open(zconf)
        except Exception as exc:  # zenoh.ZError: endpoint busy, bad TLS files...
            self.recorder.close()
            raise McaError(f"cannot open the zenoh session: {exc}") from None
        s = self.session
        self._pub_cmd = s.declare_publisher(
            self.keys.platform_command, encoding="application/cdr", **HOT_QOS
        )
        if self._guard is not None:
            pub = s.declare_publisher(
                self.keys.platform_actuators, encoding="application/cdr", **HOT_QOS
            )
            self._act = ActuatorOut(self._guard, pub)
        self._pub_status = s.declare_publisher(
            self.keys.status, encoding=zenoh.Encoding.APPLICATION_JSON
        )
        self._sub = s.declare_subscriber(
            self.keys.vehicle_motion, zenoh.handlers.RingChannel(_INPUT_RING)
        )
        self._q_control = s.declare_queryable(self.keys.control, self._on_control)
        self._q_config = s.declare_queryable(self.keys.config, self._on_config)
        if e.realtime_priority > 0:
            # before the engine and the I/O threads start: they inherit the policy (the core
            # then raises its tick thread to engine.realtime_priority)
            self.realtime = realtime_threads(
                max(1, e.realtime_priority - 1), exclude={self.recorder.native_id}
            )
        self.engine.start()
        if e.realtime_priority > 0:
            self.realtime += "; " + lock_memory()
        self._event("info", what="started", table_hash=self.table_hash, memory=self.memory)
        for name, target in (("mca-input", self._input_loop), ("mca-drain", self._drain_loop)):
            t = threading.Thread(target=target, name=name, daemon=True)
            t.start()
            self._threads.append(t)
        self._token = s.liveliness().declare_token(self.keys.alive)

    def _zenoh_config_path(self) -> Path | None:
        name = self.cfg.service.zenoh_config
        if not name:
            return None
        p = Path(name)
        return p if p.is_absolute() else Path(self.cfg.base_dir) / p

    def stop(self) -> None:
        """Stop inputs, stop the engine, publish and log the rest, finish the log."""
        if self._stop.is_set():
            return
        self._stop.set()
        with contextlib.suppress(Exception):
            self._token.undeclare()  # type: ignore[no-untyped-call]
        with contextlib.suppress(Exception):
            self._sub.undeclare()  # type: ignore[no-untyped-call]  # wakes the input thread
        # no control/config callback may run once the session and the interpreter go down
        for name in ("_q_control", "_q_config"):
            with contextlib.suppress(Exception):
                getattr(self, name).undeclare()
        if self.engine is not None:
            self.engine.stop()
        for t in self._threads:
            t.join(timeout=5.0)
        self._drain_once()  # the last ticks
        self._event("info", what="stopped")
        if self.session is not None:
            self.session.close()  # type: ignore[no-untyped-call]
        if self.recorder is not None:
            self.recorder.close()

    def wait(self, stop: threading.Event | None = None) -> None:
        """Block until ``stop`` is set (or a thread died)."""
        while not self._stop.is_set() and (stop is None or not stop.is_set()):
            time.sleep(0.05)
            if not all(t.is_alive() for t in self._threads):
                break

    # ---- threads -----------------------------------------------------------------------

    def _input_loop(self) -> None:
        engine, rec = self.engine, self.recorder
        assert rec is not None
        push = engine.push_input
        decode = protocol.decode_vehicle_motion
        sub = self._sub
        pushed = self._pushed
        while not self._stop.is_set():
            try:
                sample = sub.recv()
            except Exception:
                break  # undeclared: shutting down
            payload = sample.payload.to_bytes()
            try:
                m = decode(payload)
            except ProtocolError as exc:
                self._rejected_malformed += 1
                rec.put_json(
                    "/input/rejected",
                    time.monotonic_ns(),
                    {"reason": "malformed", "detail": str(exc), "bytes": len(payload)},
                )
                continue
            values = [*m.specific_force, *m.angular_rate]
            # recorded before the push: the tick and the event drain may run before push
            # returns; an entry of a dropped sample is skipped by _take_pushed (FIFO)
            pushed.append((m.seq, m.stamp_ns, values))
            if not push(m.seq, m.stamp_ns * 1e-9, values):
                self._dropped_full += 1
                rec.put_json(
                    "/input/rejected",
                    time.monotonic_ns(),
                    {"seq": m.seq, "reason": "queue_full", "bytes": len(payload)},
                )

    def _drain_loop(self) -> None:
        period = 1.0 / self.cfg.service.status_rate_hz
        while not self._stop.is_set():
            if self.engine.wait(0.05):
                self._drain_once()
            now = time.monotonic()
            if now - self._last_status >= period:
                self._last_status = now
                self._publish_status()

    def _drain_once(self) -> None:
        commands, ticks, events = self.engine.drain()
        if len(commands):
            self._publish_commands(commands, ticks)
        if events:
            self._log_events(events)

    def _publish_commands(self, commands: np.ndarray, ticks: np.ndarray) -> None:
        rec = self.recorder
        assert rec is not None
        put = self._pub_cmd.put
        enc = protocol.encode_platform_command
        col = TICK_INDEX
        payloads: list[bytes] = []
        pub_ns: list[int] = []
        t_state, t_tick, t_seq = col["state"], col["tick"], col["input_seq"]
        act, act_payloads = self._act, []
        if act is not None:
            commands, held = act.prepare(commands)
            if held:
                self._actuator_fault(held)
        for k, (row, tick) in enumerate(zip(commands.tolist(), ticks.tolist(), strict=True)):
            self._cmd_seq += 1
            stamp_ns = time.time_ns()
            data = enc(
                int(tick[t_state]), self._cmd_seq, int(tick[t_tick]), stamp_ns,
                int(tick[t_seq]), row,
            )  # fmt: skip
            put(data)
            if act is not None:
                act_payloads.append(act.put(k, self._cmd_seq, int(tick[t_tick]), stamp_ns))
            pub_ns.append(time.monotonic_ns())
            payloads.append(data)
        # logging happens after every command of this batch is out
        rec.put_many("/platform/command", pub_ns, payloads)
        if act_payloads:
            rec.put_many("/platform/actuators", pub_ns, act_payloads)
        rows = ticks.tolist()
        rec.put_many(
            "/tick",
            [int(t[col["start_ns"]]) for t in rows],
            [encode_tick(t, p) for t, p in zip(rows, pub_ns, strict=True)],
        )

    def _actuator_fault(self, held: list[str]) -> None:
        """Commands were held safe: log why, and latch fault (an e-stop request)."""
        self._event("fault", what="actuator_limit", held=len(held), first=held[:3])
        with contextlib.suppress(McaError):
            self.engine.request("estop")

    def _log_events(self, events: list[dict[str, Any]]) -> None:
        rec = self.recorder
        assert rec is not None
        times: list[int] = []
        motions: list[bytes] = []
        for ev in events:
            kind = ev.get("kind", "")
            if kind == "input":
                seq = int(ev["seq"])
                receive_ns = int(ev["receive_ns"])
                stamp_ns, values = self._take_pushed(seq, float(ev["t_sender_s"]))
                reason = ev.get("reason")
                motions.append(
                    protocol.encode_received_motion(
                        _VERDICT_CODES.get(reason, 3), seq, stamp_ns, receive_ns,
                        int(ev["tick"]), values[:3], values[3:6],
                    )
                )  # fmt: skip
                times.append(receive_ns)
                if reason is not None:
                    rec.put_json(
                        "/input/rejected",
                        receive_ns,
                        {"seq": seq, "reason": str(reason), "receive_ns": receive_ns,
                         "tick": int(ev["tick"]), "values": [repr(v) for v in values]},
                    )  # fmt: skip
            else:
                if kind == "request":
                    self._settle(ev)
                rec.put_json("/events", time.monotonic_ns(), ev)
        if motions:
            rec.put_many("/vehicle/motion", times, motions)

    def _take_pushed(self, seq: int, t_sender_s: float) -> tuple[int, list[float]]:
        """The stamp and values of the pushed sample the core reports on (FIFO order)."""
        while self._pushed:
            p_seq, stamp_ns, values = self._pushed.popleft()
            if p_seq == seq:
                return stamp_ns, values
        return round(t_sender_s * 1e9), [float("nan")] * 6  # not expected

    def _status(self) -> dict[str, Any]:
        st = dict(self.engine.status())
        st["rejected_malformed"] = self._rejected_malformed
        st["dropped_queue_full"] = self._dropped_full
        st["commands_published"] = self._cmd_seq
        if self._guard is not None:
            st["actuator_commands_held"] = self._guard.held
        st["rig"] = self.cfg.service.rig
        st["io_realtime"] = self.realtime
        st["memory"] = self.memory
        return st

    def _publish_status(self) -> None:
        st = self._status()
        data = json.dumps(st, separators=(",", ":"), default=str)
        self._pub_status.put(data)
        assert self.recorder is not None
        self.recorder.put("/status", time.monotonic_ns(), data.encode())

    # ---- queryables (zenoh threads) ------------------------------------------------------

    def _event(self, kind: str, **fields: Any) -> None:
        if self.recorder is not None:
            self.recorder.put_json(
                "/events", time.monotonic_ns(), {"kind": kind, "time_ns": time.monotonic_ns(),
                                                 **fields}
            )  # fmt: skip

    def _settle(self, ev: dict[str, Any]) -> None:
        for pending in list(self._verdicts):
            if pending.request == ev.get("request"):
                self._verdicts.remove(pending)
                pending.accepted = bool(ev.get("accepted"))
                pending.tick = int(ev.get("tick", -1))
                pending.done.set()
                return

    def _on_control(self, query: zenoh.Query) -> None:
        req = _request_of(query)
        if req not in CONTROL_REQUESTS:
            query.reply_err(
                json.dumps({"ok": False, "error": f"unknown request {req!r}; use one of "
                            + ", ".join(CONTROL_REQUESTS)})
            )  # fmt: skip
            return
        pending = _PendingRequest(req)
        self._verdicts.append(pending)
        try:
            self.engine.request(req)
        except Exception as exc:  # queue full / engine stopped and transition invalid
            self._verdicts.remove(pending)
            self._event("control", request=req, ok=False, error=str(exc))
            query.reply_err(json.dumps({"ok": False, "request": req, "error": str(exc)}))
            return
        # the core applies it at the next tick; its verdict arrives through drain()
        if not pending.done.wait(1.0):
            query.reply_err(json.dumps({"ok": False, "request": req, "error": "no verdict in 1 s"}))
            return
        state = self.engine.state
        self._event("control", request=req, ok=pending.accepted, tick=pending.tick)
        if pending.accepted:
            query.reply(
                self.keys.control,
                json.dumps({"ok": True, "request": req, "tick": pending.tick, "state": state}),
            )
        else:
            query.reply_err(
                json.dumps({"ok": False, "request": req, "tick": pending.tick, "state": state,
                            "error": f"'{req}' is not allowed in state '{state}'"})
            )  # fmt: skip

    def _on_config(self, query: zenoh.Query) -> None:
        query.reply(self.keys.config, json.dumps(self.config_document()))


class _PendingRequest:
    def __init__(self, request: str) -> None:
        self.request = request
        self.done = threading.Event()
        self.accepted = False
        self.tick = -1


def _request_of(query: zenoh.Query) -> str:
    payload = query.payload
    if payload is not None and len(payload):
        return payload.to_string().strip().lower()
    params = query.parameters
    value = params.get("request") or params.get("cmd") or ""
    return value.strip().lower()


def serve(cfg: Config, options: ServerOptions, *, ready: Callable[[Server], None] | None = None,
          stop: threading.Event | None = None) -> Server:  # fmt: skip
    """Run a server until SIGINT/SIGTERM (or ``stop``); returns it stopped."""
    import signal

    server = Server(cfg, options)
    stop = stop or threading.Event()

    def _on_signal(_sig: int, _frame: object) -> None:
        stop.set()

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, _on_signal)
        signal.signal(signal.SIGTERM, _on_signal)
    server.start()
    try:
        if ready is not None:
            ready(server)
        server.wait(stop)
    finally:
        server.stop()
    return server
