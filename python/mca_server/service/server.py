"""``mca serve``: the cueing server on Zenoh.

The data plane runs in Rust threads of this process and never takes the GIL
(``_core.Link``, crate ``mca_link``): the server's one zenoh session, the vehicle-motion
subscriber (decode, checks, hand-over to the engine in zenoh's callback thread), the 1 kHz
tick (``_core.Engine``), whose thread puts each ``PlatformCommand`` right after the tick
(express, ``CongestionControl.BLOCK``, real-time priority) and queues its log records, and a
publisher thread that logs the engine's events. With a ``[platform.hexapod]`` every
command passes the runtime guard on the tick thread (``mca_core::kinematics::guard``) and
its ``ActuatorCommand`` is put beside it (docs/protocol.md §2.4). Python keeps the control
plane, on the same session:

- **control** thread: takes the ``control`` and ``config`` queries from the link's bounded
  inbox (GIL released while waiting) and answers them; a control request is queued for
  the next tick and answered with the tick's verdict;
- **status** thread: puts the status at ``service.status_rate_hz`` (and logs it).

The MCAP log is written by a Rust thread (``_core.McapLog``, crate ``mca_log``; the file
the Python ``Recorder`` writes, flushed every ``service.flush_interval_s``): the data
plane's publisher thread hands it every record (bounded queues; what does not fit is
counted, status ``log_dropped`` / ``recorder_dropped``), Python only adds its own events
and the status.

A liveliness token ``<prefix>/<rig>/alive`` is held while the server runs. ``SIGINT`` /
``SIGTERM`` stop it cleanly: inputs stop, the engine stops, the last commands are
published and logged and the MCAP file is finished.
"""

from __future__ import annotations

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

import zenoh

from mca_server.config import Config
from mca_server.errors import McaError, StateError
from mca_server.kinematics import hexapod
from mca_server.log.channels import open_mcap_log
from mca_server.native import core_hash, native_core
from mca_server.service.process_memory import lock_memory, tune_malloc
from mca_server.service.table_choice import check_table_matches
from mca_server.service.zenoh_config import config_path, server_config
from mca_server.table.file_format import table_hash
from mca_server.version import __version__
from mca_server.wire.keys import CONTROL_REQUESTS, RigKeys

#: Longest wait of the control and log threads, so that a stop is seen promptly (s).
_POLL_S = 0.02
#: Environment variable of the test hook: hold the GIL this many ms on SIGUSR1.
DEBUG_HOLD_GIL_ENV = "MCA_DEBUG_HOLD_GIL_MS"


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
        self._log_dropped_seen = 0
        self.log_path = options.log_path or self._default_log_path()
        self.engine: Any = None
        self.link: Any = None
        self.recorder: Any = None  # the Rust MCAP writer (_core.McapLog)
        self.realtime = ""  # outcome of the SCHED_FIFO requests and the memory lock
        self.memory = ""  # outcome of the malloc tuning
        self._commands_published = 0

    def _default_log_path(self) -> Path:
        stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
        return Path(self.cfg.service.log_dir) / f"mca-{self.cfg.service.rig}-{stamp}.mcap"

    @property
    def commands_published(self) -> int:
        if self.link is not None:
            self._commands_published = int(self.link.status()["commands_published"])
        return self._commands_published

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
        self.memory = tune_malloc()  # before any thread of the server starts
        doc = self.config_document()
        table_bytes = self.table_path.read_bytes()
        attachments = [("config.json", "application/json", json.dumps(doc["config"]).encode())]
        if len(table_bytes) <= self.options.attach_table_max_bytes:
            attachments.append((self.table_path.name, "application/octet-stream", table_bytes))
        self.recorder = open_mcap_log(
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
            early_start_us=e.early_start_us,
        )
        zconf = self.options.zenoh_config
        if zconf is None:
            zconf = server_config(config_path(self.cfg.service.zenoh_config, self.cfg.base_dir))
        prio = e.realtime_priority
        try:
            self.link = self._core.Link(
                self.engine, str(zconf), self.cfg.service.prefix, self.cfg.service.rig,
                io_priority=max(1, prio - 1) if prio > 0 else 0,
                keep_tids=[threading.get_native_id(), self.recorder.native_id or 0],
                hexapod=hexapod.build(self.cfg),  # its runtime guard and actuator stream
                rest_command_rate_hz=self.cfg.service.rest_command_rate_hz,
            )  # fmt: skip
        except McaError as exc:  # endpoint busy, bad TLS files...
            self.recorder.close()
            raise McaError(str(exc)) from None
        self.link.record_to(self.recorder)  # the log records go Rust to Rust
        self.engine.start()
        self.link.start()
        self.realtime = self._realtime_outcome(prio)
        self._event("info", what="started", table_hash=self.table_hash, memory=self.memory,
                    realtime=self.realtime)  # fmt: skip
        for name, target in (
            ("mca-control", self._control_loop),
            ("mca-status", self._status_loop),
        ):
            t = threading.Thread(target=target, name=name, daemon=True)
            t.start()
            self._threads.append(t)

    def _realtime_outcome(self, priority: int) -> str:
        """One line on the SCHED_FIFO requests (printed once when refused)."""
        if priority <= 0:
            return "normal scheduling (engine.realtime_priority = 0)"
        io = self.link.status()
        for _ in range(100):  # the tick thread sets its policy as it starts
            tick = self.engine.status()
            if tick["realtime"] != "pending":
                break
            time.sleep(0.001)
        if tick["realtime"] == "applied" and io["io_threads_refused"] == 0:
            return (f"SCHED_FIFO {priority} (tick), {io['io_priority']} "
                    f"({io['io_threads_raised']} I/O threads); {lock_memory()}")  # fmt: skip
        errno = tick["realtime_errno"] or io["io_refused_errno"]
        line = (f"real-time scheduling not permitted ({os.strerror(errno)}): the data plane runs "
                "at normal priority (run as root or with CAP_SYS_NICE, or set "
                "engine.realtime_priority = 0)")  # fmt: skip
        print(f"mca serve: {line}", file=sys.stderr, flush=True)
        return line

    def stop(self) -> None:
        """Stop inputs, stop the engine, publish and log the rest, finish the log."""
        if self._stop.is_set():
            return
        self._stop.set()
        if self.link is not None:
            self._commands_published = self.commands_published
            self.link.stop()  # the last ticks are published; the session closes
        for t in self._threads:
            t.join(timeout=1.0)
        if self.link is not None:
            self._commands_published = int(self.link.status()["commands_published"])
        self._event("info", what="stopped")
        if self.recorder is not None:
            self.recorder.close()

    def wait(self, stop: threading.Event | None = None) -> None:
        """Block until ``stop`` is set (or a thread died)."""
        while not self._stop.is_set() and (stop is None or not stop.is_set()):
            time.sleep(0.05)
            if not all(t.is_alive() for t in self._threads):
                break

    # ---- threads -----------------------------------------------------------------------

    def _status_loop(self) -> None:
        # wakes once per status (not a poll every 20 ms) and at once on stop
        period = 1.0 / self.cfg.service.status_rate_hz
        due = time.monotonic()
        while not self._stop.wait(max(0.0, due - time.monotonic())):
            self._publish_status()
            due += period
            if due < time.monotonic():  # fell behind (a stall): keep the rate, not a burst
                due = time.monotonic() + period

    def _status(self) -> dict[str, Any]:
        st = dict(self.engine.status())
        link = dict(self.link.status())
        dropped = link.pop("log_dropped")
        st.update(link)
        st["log_dropped"] = sum(dropped.values())
        st["recorder_dropped"] = self.recorder.dropped if self.recorder else 0
        st["rig"] = self.cfg.service.rig
        st["io_realtime"] = self.realtime
        st["memory"] = self.memory
        if st["log_dropped"] > self._log_dropped_seen:
            self._event("log_dropped", records=st["log_dropped"], by_topic=dropped)
            self._log_dropped_seen = st["log_dropped"]
        return st

    def _publish_status(self) -> None:
        data = json.dumps(self._status(), separators=(",", ":"), default=str)
        with contextlib.suppress(McaError):  # the session is closing
            self.link.put_status(data)
        assert self.recorder is not None
        self.recorder.put("/status", time.monotonic_ns(), data.encode())

    def _event(self, kind: str, **fields: Any) -> None:
        if self.recorder is not None:
            self.recorder.put_json(
                "/events", time.monotonic_ns(), {"kind": kind, "time_ns": time.monotonic_ns(),
                                                 **fields}
            )  # fmt: skip

    # ---- control plane -----------------------------------------------------------------

    def _control_loop(self) -> None:
        while not self._stop.is_set():
            query = self.link.next_query(_POLL_S * 5)
            if query is None:
                continue
            with contextlib.suppress(McaError):  # the querier went away
                if query.kind == "config":
                    query.reply(json.dumps(self.config_document()))
                else:
                    self._on_control(query)

    def _on_control(self, query: Any) -> None:
        req = query.request
        if req not in CONTROL_REQUESTS:
            query.reply_err(
                json.dumps({"ok": False, "error": f"unknown request {req!r}; use one of "
                            + ", ".join(CONTROL_REQUESTS)})
            )  # fmt: skip
            return
        try:
            accepted, tick = self.link.request(req, 1.0)  # applied at the next tick
        except StateError as exc:  # queue full / no verdict in time
            self._event("control", request=req, ok=False, error=str(exc))
            query.reply_err(json.dumps({"ok": False, "request": req, "error": str(exc)}))
            return
        state = self.engine.state
        self._event("control", request=req, ok=accepted, tick=tick)
        if accepted:
            query.reply(json.dumps({"ok": True, "request": req, "tick": tick, "state": state}))
        else:
            query.reply_err(
                json.dumps({"ok": False, "request": req, "tick": tick, "state": state,
                            "error": f"'{req}' is not allowed in state '{state}'"})
            )  # fmt: skip

    def hold_gil(self, ms: float) -> None:
        """Test hook: a Python busy loop that keeps the GIL for ``ms`` (logged as an event)."""
        old = sys.getswitchinterval()
        sys.setswitchinterval(max(1.0, ms / 1e3 * 2))  # no other Python thread runs meanwhile
        t0_ns, wall0_ns = time.monotonic_ns(), time.time_ns()
        end_ns = t0_ns + int(ms * 1e6)
        while time.monotonic_ns() < end_ns:
            pass
        t1_ns, wall1_ns = time.monotonic_ns(), time.time_ns()
        sys.setswitchinterval(old)
        self._event("gil_held", start_ns=t0_ns, end_ns=t1_ns, start_unix_ns=wall0_ns,
                    end_unix_ns=wall1_ns)  # fmt: skip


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
        hold_ms = os.environ.get(DEBUG_HOLD_GIL_ENV)
        if hold_ms:
            signal.signal(signal.SIGUSR1, lambda *_: server.hold_gil(float(hold_ms)))
    server.start()
    try:
        if ready is not None:
            ready(server)
        server.wait(stop)
    finally:
        server.stop()
    return server
