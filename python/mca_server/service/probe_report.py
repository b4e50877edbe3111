"""The figures of a probe run (``mca_server.service.probe``): the outside view of the server.

From the probe's record alone (one clock, the probe's ``CLOCK_MONOTONIC``):

- **latency** of each sample: its send to the receipt of the first command whose
  ``input_seq`` ≥ the sample's ``seq`` (p50 / p99 / p99.9 / max);
- **unrequested parks**: the state leaving ``engaging``/``running`` at a tick where the probe
  asked for no ``park``/``estop``, with the sender's longest gap before it (so a park can be
  blamed on the sender or on the server);
- **command spacing** at the probe while the platform moves (at rest the stream is a
  heartbeat), lost commands (``seq`` gaps);
- **sender pauses**: gaps between the probe's own sends;
- **server CPU** (% of one core) while running and while idle, from /proc/<pid>/stat.

The **split** of the latency into send → server receive, receive → publish and publish →
probe receive needs the server's stamps: with the server's MCAP log, the receive stamp is
``/vehicle/motion``'s ``receive_ns`` and the publish stamp ``/tick``'s ``publish_ns``, both
``CLOCK_MONOTONIC`` like the probe's (same machine); the log also gives the **tick
lateness** and the reason of each state change. Without a log the publish stamp is the
command's own ``stamp_ns`` (Unix time, converted to the probe's clock) and the split has
two parts only. The report says which (``split.source``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from mca_server.service.probe import ProbeRecord
from mca_server.wire import protocol

_LEAVING = (1, 2)  # engaging, running
_STOPPED = (0, 3, 4)  # idle, parking, fault
_MOVING = (1, 2, 3)  # engaging, running, parking: a command every tick
_LATE_MS = 2.0  # as the replay audit counts late ticks


def pct(values: np.ndarray, scale: float = 1.0) -> dict[str, float | None]:
    """p50 / p99 / p99.9 / max of ``values`` × ``scale`` (None for no values)."""
    if values.size == 0:
        return {"p50": None, "p99": None, "p999": None, "max": None}
    q = np.percentile(values, [50, 99, 99.9]) * scale
    return {
        "p50": round(float(q[0]), 1),
        "p99": round(float(q[1]), 1),
        "p999": round(float(q[2]), 1),
        "max": round(float(values.max() * scale), 1),
    }


def first_use(record: ProbeRecord) -> tuple[np.ndarray, np.ndarray]:
    """For every sample with one: (its index, the index of the first command received with
    ``input_seq`` ≥ its ``seq``)."""
    seqs = record.first_seq + np.arange(len(record.send_ns), dtype=np.int64)
    used = np.maximum.accumulate(record.commands["input_seq"].astype(np.int64))
    cmd = np.searchsorted(used, seqs, side="left")
    ok = cmd < len(used)
    return np.flatnonzero(ok), cmd[ok]


def _server_stamps(log: Path) -> dict[str, np.ndarray]:
    from mca_server.log.replay import decode

    d = decode(log)
    acc = d.inputs[d.inputs["verdict"] == 0]
    o = np.argsort(acc["seq"], kind="stable")
    t = np.argsort(d.ticks["tick"], kind="stable")
    return {
        "seq": acc["seq"][o].astype(np.int64),
        "receive_ns": acc["receive_ns"][o],
        "tick": d.ticks["tick"][t].astype(np.int64),
        "publish_ns": d.ticks["publish_ns"][t],
        "lateness_us": d.ticks["lateness_us"][t],
        "events": np.array(d.events, dtype=object),
    }


def _lookup(keys: np.ndarray, values: np.ndarray, want: np.ndarray) -> tuple[np.ndarray, ...]:
    if len(keys) == 0:
        return np.zeros(len(want), bool), np.zeros(len(want), np.int64)
    pos = np.minimum(np.searchsorted(keys, want), len(keys) - 1)
    found = keys[pos] == want
    return found, values[pos]


def _split(
    record: ProbeRecord, s_i: np.ndarray, c_i: np.ndarray, server: dict[str, np.ndarray] | None
) -> dict[str, Any]:
    send = record.send_ns[s_i]
    recv = record.recv_ns[c_i]
    if server is None:
        publish = record.commands["stamp_ns"][c_i] - record.realtime_offset_ns
        parts = {"send_to_publish_us": publish - send, "publish_to_receive_us": recv - publish}
        source = "command stamp_ns (Unix time at publication, converted to the probe's clock)"
    else:
        seqs = record.first_seq + s_i
        got_rx, rx = _lookup(server["seq"], server["receive_ns"], seqs)
        got_pub, pub = _lookup(
            server["tick"], server["publish_ns"], record.commands["tick"][c_i].astype(np.int64)
        )
        ok = got_rx & got_pub
        send, recv, rx, pub = send[ok], recv[ok], rx[ok], pub[ok]
        parts = {
            "send_to_server_receive_us": rx - send,
            "receive_to_publish_us": pub - rx,
            "publish_to_receive_us": recv - pub,
        }
        source = "server log (/vehicle/motion receive_ns, /tick publish_ns; CLOCK_MONOTONIC)"
    total = recv - send
    slow = total >= np.percentile(total, 99) if total.size else np.zeros(0, bool)
    return {
        "source": source,
        "samples": int(total.size),
        **{k: pct(v.astype(np.float64), 1e-3) for k, v in parts.items()},
        "slowest_1pct_mean_us": {
            k: round(float(v[slow].mean()) * 1e-3, 1) if slow.any() else None
            for k, v in parts.items()
        },
    }


def _parks(record: ProbeRecord, server: dict[str, np.ndarray] | None) -> dict[str, Any]:
    state = record.commands["state"].astype(np.int64)
    tick = record.commands["tick"].astype(np.int64)
    asked = [
        int(r["tick"])
        for r in record.requests
        if r.get("ok") and r["request"] in ("park", "estop") and "tick" in r
    ]
    names = protocol.STATES
    changes, unrequested = [], []
    for i in (np.flatnonzero(state[1:] != state[:-1]) + 1).tolist():
        a, b, k = int(state[i - 1]), int(state[i]), int(tick[i])
        changes.append(f"{names[a]}->{names[b]}@{k}")
        if a in _LEAVING and b in _STOPPED and not any(abs(k - t) <= 2 for t in asked):
            unrequested.append(_blame(record, i, k, server))
    out: dict[str, Any] = {
        "state_changes": changes,
        "unrequested_parks": len(unrequested),
        "unrequested": unrequested,
    }
    if server is not None and changes:
        # the server's own account of each change in the probe's window (/events)
        first, last = int(tick.min()), int(tick.max())
        out["state_reasons"] = [
            f"{e.get('from')}->{e.get('to')}@{e.get('tick')}: {e.get('reason', '?')}"
            for e in server["events"]
            if e.get("kind") == "state" and first <= int(e.get("tick", -1)) <= last
        ]
    return out


def _max_gap_ms(stamps: np.ndarray, start_ns: int, end_ns: int) -> float | None:
    """The longest gap between consecutive ``stamps`` (sorted) that starts in the window."""
    if stamps.size < 2:
        return None
    gaps = np.diff(stamps)
    starts = stamps[:-1]
    sel = (starts > start_ns) & (starts <= end_ns)
    return round(float(gaps[sel].max()) / 1e6, 2) if sel.any() else None


def _blame(
    record: ProbeRecord, i: int, tick: int, server: dict[str, np.ndarray] | None
) -> dict[str, Any]:
    """What came before an unrequested park (command ``i``): the longest gap of the sender's
    sends and of the server's receipts that began in the stale timeout (+ 0.2 s) before it,
    and the server's reason for the state change (from the log's ``/events``)."""
    window_ns = round(((record.stale_timeout_s or 0.05) + 0.2) * 1e9)
    at = int(record.recv_ns[i])
    out: dict[str, Any] = {
        "tick": tick,
        "to": protocol.STATES[int(record.commands["state"][i])],
        "sender_max_gap_ms": _max_gap_ms(record.send_ns, at - window_ns, at),
    }
    if server is not None:
        rx = np.sort(server["receive_ns"])
        out["server_max_receive_gap_ms"] = _max_gap_ms(rx, at - window_ns, at)
        reasons = [
            e.get("reason")
            for e in server["events"]
            if e.get("kind") == "state" and abs(int(e.get("tick", -9)) - tick) <= 2
        ]
        out["reason"] = next((r for r in reasons if r), None)
    return out


def _spacing(record: ProbeRecord) -> dict[str, Any]:
    """Spacing of the commands while the platform moves (engaging, running, parking): at rest
    the stream is a heartbeat (docs/protocol.md), whose gaps are no delay."""
    moving = np.isin(record.commands["state"], _MOVING)
    both = moving[1:] & moving[:-1]
    gaps_ms = np.diff(record.recv_ns)[both].astype(np.float64) / 1e6
    seq = record.commands["seq"].astype(np.int64)
    return {
        "spacing_ms": pct(gaps_ms),
        "gaps_over_2ms": int(np.sum(gaps_ms > _LATE_MS)),
        "lost_commands": int(np.sum(np.diff(seq) - 1)) if seq.size > 1 else 0,
        "commands": int(seq.size),
    }


def _tick_lateness(record: ProbeRecord, server: dict[str, np.ndarray]) -> dict[str, Any]:
    ticks = record.commands["tick"].astype(np.int64)
    if ticks.size == 0:
        return {}
    sel = (server["tick"] >= ticks.min()) & (server["tick"] <= ticks.max())
    late = server["lateness_us"][sel]
    period_us = 1e6 / record.tick_rate_hz
    n = max(int(late.size), 1)
    return {
        "ticks": int(late.size),
        "late_over_period": int(np.sum(late > period_us)),
        "late_over_period_pct": round(100.0 * np.sum(late > period_us) / n, 3),
        "late_over_2ms": int(np.sum(late > _LATE_MS * 1e3)),
        "lateness_us": pct(late),
    }


def _sender(record: ProbeRecord) -> dict[str, Any]:
    gaps_ms = np.diff(record.send_ns).astype(np.float64) / 1e6
    period_ms = 1e3 / record.rate_hz
    return {
        "samples": int(record.send_ns.size),
        "gap_ms": pct(gaps_ms),
        "gaps_over_2_periods": int(np.sum(gaps_ms > 2 * period_ms)),
        "gaps_over_10ms": int(np.sum(gaps_ms > 10.0)),
        "gaps_over_40ms": int(np.sum(gaps_ms > 40.0)),
    }


def _cpu(record: ProbeRecord) -> dict[str, Any]:
    out: dict[str, Any] = {"pid": record.server_pid}
    for name, w in record.cpu.items():
        out[f"{name}_pct_of_one_core"] = (
            round(100.0 * w["cpu_s"] / w["wall_s"], 1) if w["wall_s"] > 0 else None
        )
    return out


def _status_delta(record: ProbeRecord) -> dict[str, Any]:
    a, b = record.status_first, record.status_last
    keys = ("ticks", "late_ticks", "missed_ticks", "inputs_received", "inputs_dropped")
    return {k: b[k] - a[k] for k in keys if isinstance(a.get(k), int) and isinstance(b.get(k), int)}


def summarise(record: ProbeRecord, log: str | Path | None = None) -> dict[str, Any]:
    """Every figure of the run as a JSON-ready dict (``log``: the server's MCAP, for the
    split, the tick lateness and the reasons of state changes)."""
    server = _server_stamps(Path(log)) if log is not None else None
    s_i, c_i = first_use(record)
    latency = (record.recv_ns[c_i] - record.send_ns[s_i]).astype(np.float64)
    out: dict[str, Any] = {
        "drive": record.drive,
        "rate_hz": record.rate_hz,
        "latency_us": pct(latency, 1e-3),
        "latency_samples": int(latency.size),
        "samples_without_command": int(record.send_ns.size - latency.size),
        "split": _split(record, s_i, c_i, server),
        **_parks(record, server),
        "commands": _spacing(record),
        "sender": _sender(record),
        "server_cpu": _cpu(record),
        "status_delta": _status_delta(record),
        "requests": [
            {k: r.get(k) for k in ("request", "ok", "tick", "state")} for r in record.requests
        ],
    }
    if server is not None:
        out["tick_lateness_log"] = _tick_lateness(record, server)
    return out


def _ms(p: dict[str, float | None], scale: float = 1e-3) -> str:
    return " / ".join(
        "-" if p[k] is None else f"{p[k] * scale:.2f}"  # type: ignore[operator]
        for k in ("p50", "p99", "p999", "max")
    )


def text(s: dict[str, Any]) -> list[str]:
    """The summary as lines for a terminal."""
    sp, c, snd, cpu = s["split"], s["commands"], s["sender"], s["server_cpu"]
    lines = [
        f"outside view (mca probe, {s['drive'] or 'drive'} at {s['rate_hz']:g} Hz): "
        f"{snd['samples']} samples sent, {c['commands']} commands received, "
        f"{c['lost_commands']} lost",
        f"  send -> first command using it, ms p50/p99/p99.9/max: {_ms(s['latency_us'])} "
        f"({s['latency_samples']} samples, {s['samples_without_command']} without one)",
    ]
    parts = [k for k in sp if k.endswith("_us") and k != "slowest_1pct_mean_us"]
    for k in parts:
        lines.append(f"    {k[:-3].replace('_', ' ')}: {_ms(sp[k])}")
    slow = " / ".join(
        f"{v * 1e-3:.2f}" if v is not None else "-" for v in sp["slowest_1pct_mean_us"].values()
    )
    lines.append(f"    slowest 1 %, mean ms of each part: {slow}  [{sp['source']}]")
    lines.append(
        f"  unrequested parks: {s['unrequested_parks']} {s['unrequested'] or ''}; "
        f"states {' '.join(s['state_changes'])}"
    )
    if s.get("state_reasons"):
        lines.append(f"  state changes (server's /events): {'; '.join(s['state_reasons'])}")
    lines.append(
        f"  command spacing at the probe while moving, ms: {_ms(c['spacing_ms'], 1.0)}; "
        f"gaps > 2 ms: {c['gaps_over_2ms']}"
    )
    if "tick_lateness_log" in s:
        t = s["tick_lateness_log"]
        lines.append(
            f"  tick lateness (log): {t['late_over_period']} ticks > 1 period "
            f"({t['late_over_period_pct']} %), {t['late_over_2ms']} > 2 ms; us "
            f"p50/p99/p99.9/max {_ms(t['lateness_us'], 1.0)}"
        )
    lines.append(
        f"  sender: send gaps ms {_ms(snd['gap_ms'], 1.0)}; > 10 ms: "
        f"{snd['gaps_over_10ms']}, > 40 ms: {snd['gaps_over_40ms']}"
    )
    run, idle = cpu.get("running_pct_of_one_core"), cpu.get("idle_pct_of_one_core")
    lines.append(f"  server CPU (pid {cpu['pid']}): running {run} %, idle {idle} % of one core")
    return lines
