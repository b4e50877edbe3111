"""Helpers of the service tests: real processes, real Zenoh on loopback, real MCAP.

Every test gets its own rig name and TCP port; multicast scouting is off, so tests never
see each other. Run as a script, this module is the *command collector* process:

    python tests/service_helpers.py collect ENDPOINT RIG OUT_FILE

subscribes to ``mca/RIG/platform/command`` and writes every payload (196 bytes each,
concatenated) to OUT_FILE when it gets SIGTERM.
"""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
GOLDEN = HERE / "golden"
#: The service tests run the committed golden table (a real build: heave explicit MPC,
#: surge/sway classical washout) and its config: no table build in the test run.
BASE_CONFIG = GOLDEN / "small.toml"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def service_table() -> Path:
    """The table the service tests run (built from ``BASE_CONFIG``)."""
    return GOLDEN / "heave_small.mcat"


def base_config() -> Any:
    from mca_server import config

    return config.load(BASE_CONFIG)


def write_config(tmp: Path, rig: str, **sections: dict[str, Any]) -> Path:
    """``BASE_CONFIG`` with ``[service] rig = RIG`` and extra sections (TOML values)."""
    text = BASE_CONFIG.read_text()
    service = {"rig": rig, "log_dir": str(tmp / "logs"), **sections.pop("service", {})}
    sections = {"service": service, **sections}
    for name, values in sections.items():
        text += f"\n[{name}]\n" + "".join(f"{k} = {json.dumps(v)}\n" for k, v in values.items())
    path = tmp / f"{rig}.toml"
    path.write_text(text)
    return path


def mca(*args: str, **kw: Any) -> subprocess.Popen[bytes]:
    """Start ``mca ARGS`` as a separate process."""
    return subprocess.Popen([sys.executable, "-m", "mca_server", *args], **kw)


def start_server(
    cfg: Path, table: Path, log: Path, endpoint: str | None, tmp: Path, cwd: Path | None = None
) -> tuple[subprocess.Popen[bytes], dict[str, Any]]:
    """``mca serve`` in its own process; ``endpoint`` None: the config's zenoh file."""
    ready = tmp / f"ready-{time.monotonic_ns()}.json"
    listen = ["--listen", endpoint] if endpoint else []
    proc = mca("serve", "--config", str(cfg), "--table", str(table), "--log", str(log),
               *listen, "--ready-file", str(ready), cwd=cwd,
               stdout=subprocess.PIPE, stderr=subprocess.PIPE)  # fmt: skip
    deadline = time.monotonic() + 20.0
    while not ready.exists():
        if proc.poll() is not None:
            _out, err = proc.communicate()
            raise RuntimeError(f"server exited {proc.returncode}: {err.decode()[-2000:]}")
        if time.monotonic() > deadline:
            proc.kill()
            raise RuntimeError("server did not become ready in 20 s")
        time.sleep(0.02)
    time.sleep(0.05)
    return proc, json.loads(ready.read_text())


def stop(proc: subprocess.Popen[bytes], timeout_s: float = 15.0) -> int:
    """SIGTERM, wait, return the exit code; the process's stderr is printed (shown by pytest
    on failure) when the code is not 0."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
    try:
        _out, err = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        raise
    if proc.returncode != 0 and err:
        print(f"exit {proc.returncode}, stderr:\n{err.decode(errors='replace')[-4000:]}")
    return proc.returncode


def start_collector(endpoint: str, rig: str, out: Path) -> subprocess.Popen[bytes]:
    proc = subprocess.Popen(
        [sys.executable, str(HERE / "service_helpers.py"), "collect", endpoint, rig, str(out)],
        stdout=subprocess.PIPE,
    )
    assert proc.stdout is not None
    line = proc.stdout.readline()
    assert line.strip() == b"ready", line
    return proc


def client(endpoint: str) -> Any:
    import zenoh

    from mca_server.service.zenoh_config import client_config

    return zenoh.open(client_config(endpoint))


def control(
    session: Any, key: str, request: str, timeout_s: float = 3.0
) -> tuple[bool, dict[str, Any]]:
    """Send a control request; (ok, reply JSON)."""
    replies = list(session.get(key, payload=request, timeout=timeout_s))
    assert len(replies) == 1, f"{len(replies)} replies to {request!r}"
    r = replies[0]
    if r.ok is not None:
        return True, json.loads(r.ok.payload.to_string())
    return False, json.loads(r.err.payload.to_string())


MIN_WAIT_S = 30.0


class StatusWatch:
    """The latest status of a rig (subscribed in this process)."""

    def __init__(self, session: Any, key: str) -> None:
        self.latest: dict[str, Any] = {}
        self.states: list[str] = []
        self._lock = threading.Lock()
        self._sub = session.declare_subscriber(key, self._on)

    def _on(self, sample: Any) -> None:
        st = json.loads(sample.payload.to_string())
        with self._lock:
            self.latest = st
            if not self.states or self.states[-1] != st["state"]:
                self.states.append(st["state"])

    def wait_for(self, pred: Any, timeout_s: float = 10.0) -> dict[str, Any]:
        """The first status that meets ``pred``. Not a timing assertion (the log's stamps
        judge timing): on a loaded machine a condition may take longer than ``timeout_s``,
        so the wait is at least ``MIN_WAIT_S``."""
        deadline = time.monotonic() + max(timeout_s, MIN_WAIT_S)
        while time.monotonic() < deadline:
            with self._lock:
                if self.latest and pred(self.latest):
                    return dict(self.latest)
            time.sleep(0.01)
        raise AssertionError(f"status condition not met in {timeout_s} s; last {self.latest}")


def _collect(endpoint: str, rig: str, out: str) -> None:
    import zenoh

    from mca_server.service.zenoh_config import client_config

    stop_ev = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop_ev.set())
    session = zenoh.open(client_config(endpoint))
    sub = session.declare_subscriber(
        f"mca/{rig}/platform/command", zenoh.handlers.RingChannel(1 << 20)
    )
    # A new subscription's route takes a moment to settle: once, samples 225..228 were lost
    # right after the first one arrived. Commands count from "ready": samples flowing, then
    # 0.3 s more, and what came before is dropped.
    deadline = time.monotonic() + 10.0
    while sub.try_recv() is None and time.monotonic() < deadline:
        time.sleep(0.001)
    time.sleep(0.3)
    while sub.try_recv() is not None:
        pass
    print("ready", flush=True)
    chunks: list[bytes] = []
    while not stop_ev.is_set():
        s = sub.try_recv()
        if s is None:
            time.sleep(0.001)
            continue
        chunks.append(s.payload.to_bytes())
    while (s := sub.try_recv()) is not None:
        chunks.append(s.payload.to_bytes())
    Path(out).write_bytes(b"".join(chunks))
    session.close()


if __name__ == "__main__":
    if len(sys.argv) == 5 and sys.argv[1] == "collect":
        _collect(sys.argv[2], sys.argv[3], sys.argv[4])
    else:
        sys.exit(__doc__)
