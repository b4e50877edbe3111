"""``mca sim``: publish a drive as vehicle motion over Zenoh at real-time pace.

A drive is a built-in manoeuvre (``mca_server.drives.scenarios.NAMES``), a CSV of the offline
cueing input format (``t,ax,ay,az,p,q,r``) or a server log (``.mcap``). Samples are sent on
absolute deadlines (sleep, then a short spin) so the rate does not drift; each carries a
strictly increasing ``seq`` and the sender's ``CLOCK_MONOTONIC`` stamp.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import numpy as np
import zenoh

from mca_server.drives import scenarios
from mca_server.wire import protocol
from mca_server.wire.keys import RigKeys
from mca_server.wire.qos import HOT_QOS

_SPIN_S = 2e-4


@dataclass
class SimResult:
    sent: int
    first_seq: int
    last_seq: int
    duration_s: float
    max_late_us: float


def resample(drive: np.ndarray, rate_hz: float) -> np.ndarray:
    """Zero-order-free resampling (linear interpolation) of an (n,7) drive to ``rate_hz``."""
    t = np.arange(drive[0, 0], drive[-1, 0] + 0.5 / rate_hz, 1.0 / rate_hz)
    t = t[t <= drive[-1, 0] + 1e-12]
    return np.column_stack([t] + [np.interp(t, drive[:, 0], drive[:, j]) for j in range(1, 7)])


def load_drive(source: str, rate_hz: float) -> np.ndarray:
    """A built-in name, a CSV or an MCAP file as an (n,7) drive at ``rate_hz``."""
    _label, data = scenarios.load(source, rate_hz)
    if source not in scenarios.NAMES:
        data = resample(data, rate_hz)
    return data


def publish_drive(
    session: zenoh.Session,
    keys: RigKeys,
    drive: np.ndarray,
    *,
    rate_hz: float,
    first_seq: int = 1,
    stop: threading.Event | None = None,
    hold_s: float = 0.0,
    realtime_priority: int = 0,
) -> SimResult:
    """Publish every row of ``drive`` at ``rate_hz`` (then keep the last row ``hold_s`` s).

    ``realtime_priority`` > 0 puts the calling thread in SCHED_FIFO (best effort: ignored
    where not permitted), so a loaded machine does not stretch the sending period.
    """
    if realtime_priority > 0:
        import contextlib
        import os

        with contextlib.suppress(PermissionError, OSError):
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(realtime_priority))
    pub = session.declare_publisher(keys.vehicle_motion, encoding="application/cdr", **HOT_QOS)
    period_ns = round(1e9 / rate_hz)
    rows = drive[:, 1:7].tolist()
    n_hold = round(hold_s * rate_hz)
    rows += [rows[-1]] * n_hold
    enc = protocol.encode_vehicle_motion
    put = pub.put
    seq = first_seq
    t0 = time.monotonic_ns() + 2 * period_ns
    max_late = 0
    for i, row in enumerate(rows):
        if stop is not None and stop.is_set():
            break
        deadline = t0 + i * period_ns
        now = time.monotonic_ns()
        if deadline - now > _SPIN_S * 1e9:
            time.sleep((deadline - now) * 1e-9 - _SPIN_S)
        while (now := time.monotonic_ns()) < deadline:
            pass
        max_late = max(max_late, now - deadline)
        put(enc(seq, now, row[:3], row[3:]))
        seq += 1
    pub.undeclare()  # type: ignore[no-untyped-call]
    return SimResult(seq - first_seq, first_seq, seq - 1, (time.monotonic_ns() - t0) * 1e-9,
                     max_late / 1e3)  # fmt: skip
