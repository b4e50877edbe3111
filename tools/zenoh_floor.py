"""The floor under ``mca probe``'s latency on this machine: a Python client built like the
probe's against a zenoh echo in Rust that does nothing else
(``crates/mca_link/examples/zenoh_echo.rs``).

    python tools/zenoh_floor.py [--runs 3] [--seconds 15] [--rate-hz 1000] [--echo-priority 49]

Builds the echo (``cargo build --release``), starts it on a free loopback port with the
server's own session config (``server_config``: peer, the listen endpoint, the same tuning)
and its threads at SCHED_FIFO like the server's data plane, then, in this process, sends a
vehicle-motion payload (the probe's encoder, size and QoS) at ``--rate-hz`` on absolute
deadlines from a thread, as ``mca probe`` does, and stamps each echo in the subscriber's
callback. The round trip (one clock) is what ``mca probe``'s latency would be if the server
took no time at all: zenoh in both processes, loopback TCP, the Python client's thread
wake-ups and GIL. Prints p50 / p99 / p99.9 / max per run and the echoes lost.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import zenoh

from mca_server.service.zenoh_config import client_config, listen_config
from mca_server.wire import protocol
from mca_server.wire.qos import HOT_QOS

ROOT = Path(__file__).resolve().parent.parent
PING, PONG = "mca-floor/ping", "mca-floor/pong"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _echo_binary() -> Path:
    cmd = ["cargo", "build", "--release", "--quiet", "-p", "mca_link", "--example", "zenoh_echo"]
    subprocess.run(cmd, cwd=ROOT, check=True)
    out = subprocess.run(
        ["cargo", "metadata", "--format-version", "1", "--no-deps"],
        cwd=ROOT, check=True, capture_output=True, text=True,
    ).stdout  # fmt: skip
    target = Path(json.loads(out)["target_directory"])
    return target / "release" / "examples" / "zenoh_echo"


def _one_run(session: zenoh.Session, seconds: float, rate_hz: float) -> dict[str, float]:
    n = int(seconds * rate_hz)
    period_ns = round(1e9 / rate_hz)
    send_ns = np.zeros(n, dtype=np.int64)
    recv_ns = np.zeros(n, dtype=np.int64)

    def on_pong(sample: zenoh.Sample) -> None:
        now = time.monotonic_ns()
        seq = protocol.decode_vehicle_motion(sample.payload.to_bytes()).seq - 1
        if 0 <= seq < n and not recv_ns[seq]:
            recv_ns[seq] = now

    sub = session.declare_subscriber(PONG, on_pong)
    pub = session.declare_publisher(PING, encoding="application/cdr", **HOT_QOS)
    time.sleep(0.5)  # routes declared on both sides

    def send() -> None:
        enc, put = protocol.encode_vehicle_motion, pub.put
        t0 = time.monotonic_ns() + 5 * period_ns
        for i in range(n):
            wait_ns = t0 + i * period_ns - time.monotonic_ns()
            if wait_ns > 0:
                time.sleep(wait_ns * 1e-9)
            now = time.monotonic_ns()
            put(enc(i + 1, now, (0.1, 0.2, 9.81), (0.0, 0.0, 0.01)))
            send_ns[i] = now

    sender = threading.Thread(target=send, name="floor-send")
    sender.start()
    sender.join()
    time.sleep(0.2)  # the last echoes
    sub.undeclare()  # type: ignore[no-untyped-call]
    pub.undeclare()  # type: ignore[no-untyped-call]
    got = recv_ns > 0
    rtt_us = (recv_ns[got] - send_ns[got]) / 1e3
    q = np.percentile(rtt_us, [50, 99, 99.9]) if rtt_us.size else [float("nan")] * 3
    return {"p50": q[0], "p99": q[1], "p999": q[2], "max": float(rtt_us.max(initial=0.0)),
            "lost": float(n - int(got.sum())), "samples": float(n)}  # fmt: skip


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--seconds", type=float, default=15.0)
    ap.add_argument("--rate-hz", type=float, default=1000.0)
    ap.add_argument("--echo-priority", type=int, default=49, help="SCHED_FIFO of the echo, 0 = off")
    args = ap.parse_args()
    binary = _echo_binary()
    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    with tempfile.NamedTemporaryFile("w", suffix=".json5", delete=False) as f:
        f.write(str(listen_config(endpoint)))
    echo = subprocess.Popen([str(binary), f.name, str(args.echo_priority)],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)  # fmt: skip
    try:
        assert echo.stdout is not None
        if echo.stdout.readline().strip() != "ready":
            print("zenoh_floor: the echo did not start", file=sys.stderr)
            return 2
        session = zenoh.open(client_config(endpoint))
        try:
            for k in range(args.runs):
                r = _one_run(session, args.seconds, args.rate_hz)
                print(f"run {k + 1}: round trip ms p50/p99/p99.9/max "
                      f"{r['p50'] / 1e3:.2f}/{r['p99'] / 1e3:.2f}/{r['p999'] / 1e3:.2f}/"
                      f"{r['max'] / 1e3:.2f}  lost {r['lost']:.0f} of {r['samples']:.0f}  "
                      f"load {os.getloadavg()[0]:.1f}",
                      flush=True)  # fmt: skip
        finally:
            session.close()  # type: ignore[no-untyped-call]
    finally:
        if echo.stdin is not None:
            echo.stdin.close()
        echo.wait(timeout=10)
        Path(f.name).unlink(missing_ok=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
