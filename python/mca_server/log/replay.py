"""``mca replay``: the audit of a server log, and re-cueing of the logged drive.

From the MCAP alone (``mca_server.log.reader``, bulk numpy decoding):

- **latency**: for every accepted input, the core's receive time (``ReceivedMotion.
  receive_ns``) to the publish time of the command of the tick that first used it
  (``TickTiming.publish_ns`` of ``applied_tick``), both ``CLOCK_MONOTONIC``;
- **tick period jitter**: ``|Δ start_ns − period|`` between consecutive ticks;
- **late ticks**: tick start later than 2 ms after its deadline;
- **lost samples**: gaps in the received sequence numbers (a jump of more than 10 000 or
  a sender-stamp gap over 0.5 s starts a new stream and is not counted);
- **rejected samples** by reason; command sequence gaps; commands outside the limits.

**Determinism**: the core (``_core.Cueing(table, supervised=True)``) is re-run with the
logged control requests and inputs at their logged tick indices, and its commands are
compared with the logged ones bit for bit. ``--config/--table`` re-cue the same drive with
another tuning and report the difference.
"""

from __future__ import annotations

import contextlib
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mca_server.errors import LogError
from mca_server.log import reader as log_read
from mca_server.log.recorder import CDR_TOPICS
from mca_server.wire import protocol

LATE_TICK_US = 2000.0
_NEW_STREAM_SEQ_JUMP = 10_000
_NEW_STREAM_GAP_NS = 500_000_000


def _pct(values: np.ndarray, scale: float = 1.0) -> dict[str, float | None]:
    if values.size == 0:
        return {"p50": None, "p99": None, "p999": None, "max": None}
    q = np.percentile(values, [50, 99, 99.9]) * scale
    return {
        "p50": round(float(q[0]), 3),
        "p99": round(float(q[1]), 3),
        "p999": round(float(q[2]), 3),
        "max": round(float(values.max() * scale), 3),
    }


@dataclass
class Decoded:
    """The hot channels of a log as structured arrays."""

    commands: np.ndarray  # PLATFORM_COMMAND_DTYPE
    ticks: np.ndarray  # TICK_TIMING_DTYPE
    inputs: np.ndarray  # RECEIVED_MOTION_DTYPE, in log order (= push order)
    events: list[dict[str, Any]]
    rejected: list[dict[str, Any]]
    log: log_read.Log


def decode(path: str | Path) -> Decoded:
    sizes = {t: protocol.SCHEMAS[name][1] for t, name in CDR_TOPICS.items()}
    log = log_read.read(path, fixed_sizes=sizes)
    cmd = protocol.platform_command_array(log.topic("/platform/command").data)
    ticks = protocol.tick_timing_array(log.topic("/tick").data)
    inputs = protocol.received_motion_array(log.topic("/vehicle/motion").data)
    events = _json_objects(log, "/events")
    rejected = _json_objects(log, "/input/rejected")
    return Decoded(cmd, ticks, inputs, events, rejected, log)


def _json_objects(log: log_read.Log, topic: str) -> list[dict[str, Any]]:
    """The JSON objects of a topic; LogError naming the topic and message if one is damaged."""
    if topic not in log.topics:
        return []
    out = []
    for i, part in enumerate(log.topics[topic].parts):
        try:
            obj = json.loads(part)
        except (ValueError, RecursionError) as exc:  # UnicodeDecodeError is a ValueError
            raise LogError(f"message {i} of '{topic}' is not JSON: {exc}") from None
        if not isinstance(obj, dict):
            raise LogError(f"message {i} of '{topic}' is not a JSON object")
        out.append(obj)
    return out


def log_config(d: Decoded) -> tuple[dict[str, Any], float]:
    """The config the log was recorded with and its tick rate (Hz), from the metadata
    record ``config`` (it has no CRC); LogError naming the field if either is damaged."""
    meta = d.log.metadata.get("config", {})
    text = meta.get("json", "")
    try:
        cfg = json.loads(text) if text else {}
    except (ValueError, RecursionError) as exc:
        raise LogError(f"the log's metadata 'config' field 'json' is damaged: {exc}") from None
    if not isinstance(cfg, dict):
        raise LogError("the log's metadata 'config' field 'json' is not a JSON object")
    raw_rate = meta.get("tick_rate_hz", "1000.0")
    try:
        rate = float(raw_rate)
    except ValueError:
        rate = math.nan
    if not (math.isfinite(rate) and 0 < rate <= 1e6):
        raise LogError(
            f"the log's metadata 'config' field 'tick_rate_hz' = {raw_rate!r} is damaged"
        )
    return cfg, rate


def _lost(inputs: np.ndarray) -> int:
    if inputs.size < 2:
        return 0
    order = np.argsort(inputs["stamp_ns"], kind="stable")
    seq = inputs["seq"][order].astype(np.int64)
    stamp = inputs["stamp_ns"][order]
    seq_u, idx = np.unique(seq, return_index=True)
    stamp_u = stamp[idx]
    d = np.diff(seq_u)
    gap_t = np.diff(stamp_u)
    same_stream = (d <= _NEW_STREAM_SEQ_JUMP) & (np.abs(gap_t) <= _NEW_STREAM_GAP_NS)
    return int(np.sum((d[same_stream] - 1).clip(min=0)))


def _limit_violations(commands: np.ndarray, cfg: dict[str, Any]) -> dict[str, int]:
    """Commands outside the configured limits (pos/vel/acc and angle/rate), per column."""
    if not cfg:
        return {}
    try:
        return _violations(commands["row"], cfg)
    except (KeyError, TypeError, ValueError) as exc:
        raise LogError(f"the log's metadata 'config' lacks the platform limits: {exc!r}") from None


def _violations(row: np.ndarray, cfg: dict[str, Any]) -> dict[str, int]:
    cols = {c: i for i, c in enumerate(protocol.COMMAND_COLUMNS)}
    tol = 1e-9
    out: dict[str, int] = {}
    for axis, pos, vel, acc in (("surge", "x", "vx", "ax"), ("sway", "y", "vy", "ay"),
                                ("heave", "z", "vz", "az")):  # fmt: skip
        lim = cfg["translation"][axis]
        for col, key in ((pos, "position_m"), (vel, "velocity_m_s"), (acc, "acceleration_m_s2")):
            out[col] = int(np.sum(~(np.abs(row[:, cols[col]]) <= lim[key] * (1 + tol) + tol)))
    for axis, ang, rate in (("roll", "roll", "roll_rate"), ("pitch", "pitch", "pitch_rate"),
                            ("yaw", "yaw", "yaw_rate")):  # fmt: skip
        lim = cfg["rotation"][axis]
        for col, key in ((ang, "angle_rad"), (rate, "rate_rad_s")):
            out[col] = int(np.sum(~(np.abs(row[:, cols[col]]) <= lim[key] * (1 + tol) + tol)))
    return out


def audit(d: Decoded) -> dict[str, Any]:
    """The timing/loss audit of a decoded log (no re-run of the core)."""
    ticks, cmds, inputs = d.ticks, d.commands, d.inputs
    cfg, rate = log_config(d)
    if len(ticks) == 0:
        raise LogError(f"the log has no intact '/tick' message ({d.log.problem or 'none logged'})")
    period_ns = 1e9 / rate
    order = np.argsort(ticks["tick"], kind="stable")
    ticks = ticks[order]
    tick_ids = ticks["tick"].astype(np.int64)
    # latency: accepted input -> publish of the command of the tick that applied it
    acc = inputs[inputs["verdict"] == 0]
    pos = np.searchsorted(tick_ids, acc["applied_tick"].astype(np.int64))
    found = (pos < len(tick_ids)) & (tick_ids[np.minimum(pos, len(tick_ids) - 1)] ==
                                     acc["applied_tick"].astype(np.int64))  # fmt: skip
    # a tick at rest between two heartbeats published nothing (publish_ns 0)
    found &= ticks["publish_ns"][np.minimum(pos, len(tick_ids) - 1)] > 0
    lat_ns = ticks["publish_ns"][pos[found]] - acc["receive_ns"][found]
    start = ticks["start_ns"].astype(np.int64)
    contiguous = np.diff(tick_ids) == 1
    jitter_ns = np.abs(np.diff(start)[contiguous] - period_ns)
    reasons: dict[str, int] = {}
    for v in inputs["verdict"][inputs["verdict"] != 0].tolist():
        name = protocol.VERDICTS[v] if v < len(protocol.VERDICTS) else str(v)
        reasons[name] = reasons.get(name, 0) + 1
    malformed = sum(1 for r in d.rejected if r.get("reason") in ("malformed", "queue_full"))
    if malformed:
        reasons["malformed_or_dropped"] = malformed
    seq = np.sort(cmds["seq"].astype(np.int64))
    viol = _limit_violations(cmds, cfg)
    states = [e for e in d.events if e.get("kind") == "state"]
    return {
        "ticks": len(ticks),
        "tick_gaps": int(np.sum(np.diff(tick_ids) - 1)) if len(tick_ids) > 1 else 0,
        "late_ticks": int(np.sum(ticks["lateness_us"] > LATE_TICK_US)),
        "max_lateness_us": round(float(ticks["lateness_us"].max()), 3) if len(ticks) else None,
        "compute_us": _pct(ticks["compute_us"]),
        "latency_us": _pct(lat_ns.astype(np.float64), 1e-3),
        "latency_samples": int(lat_ns.size),
        # the part of the latency after the tick starts (compute + hand-over + publish);
        # the rest is the wait for the next tick of the 1 ms grid (0..1 period)
        "tick_to_publish_us": _pct(
            (ticks["publish_ns"][pos[found]] - ticks["start_ns"][pos[found]]).astype(np.float64),
            1e-3,
        ),
        "period_jitter_us": {
            k: v for k, v in _pct(jitter_ns, 1e-3).items() if k in ("p50", "p99", "max")
        },
        "inputs": len(inputs),
        "accepted_samples": len(acc),
        "lost_samples": _lost(inputs),
        "rejected_samples": int(sum(reasons.values())),
        "rejected_by_reason": reasons,
        "commands": len(cmds),
        "command_seq_gaps": int(np.sum(np.diff(seq) - 1)) if len(seq) > 1 else 0,
        "commands_finite": bool(np.all(np.isfinite(cmds["row"]))),
        "limit_violations": int(sum(viol.values())),
        "limit_violations_by_column": {k: v for k, v in viol.items() if v},
        "state_changes": [f"{e.get('from')}->{e.get('to')}@{e.get('tick')}" for e in states],
        "log_complete": d.log.complete,
        "log_problem": d.log.problem,
    }


def _table_of(d: Decoded, table: str | Path | None, workdir: Path | None) -> Path | None:
    if table is not None:
        return Path(table)
    meta = d.log.metadata.get("config", {})
    name = meta.get("table_attachment", "")
    if name and name in d.log.attachments:
        import hashlib
        import tempfile

        data = d.log.attachments[name]
        digest = hashlib.sha256(data).hexdigest()
        if meta.get("table_hash") and digest != meta["table_hash"]:
            raise LogError("the table attached to the log does not match its recorded hash")
        out = (workdir or Path(tempfile.gettempdir())) / f"mca-replay-{digest[:16]}.mcat"
        if not out.exists():
            out.write_bytes(data)
        return out
    path = meta.get("table_path", "")
    return Path(path) if path and Path(path).exists() else None


def rerun(d: Decoded, table_path: Path, rate_hz: float, algorithm: str = "mpc") -> np.ndarray:
    """Re-run the supervised core on the logged requests and inputs; commands (k, 19)."""
    from mca_server import _core

    cue = _core.Cueing(str(table_path), algorithm, rate_hz, True)
    tick_ids = np.sort(d.ticks["tick"].astype(np.int64))
    if len(tick_ids) == 0:
        return np.zeros((0, 19))
    first, last = int(tick_ids[0]), int(tick_ids[-1])
    requests: dict[int, list[str]] = {}
    for ev in d.events:
        if ev.get("kind") == "request":
            requests.setdefault(int(ev["tick"]), []).append(str(ev["request"]))
    inp = d.inputs  # log order = the order the core took them
    applied = inp["applied_tick"].astype(np.int64)
    if np.any(np.diff(applied) < 0):
        raise LogError("inputs in the log are not in the order the core applied them")
    rows_np = np.column_stack(
        [inp["seq"].astype(np.float64), inp["stamp_ns"] * 1e-9, inp["specific_force"],
         inp["angular_rate"]]
    )  # fmt: skip
    if hasattr(cue, "replay"):  # bulk re-run in the core, GIL released (same semantics)
        keep = (applied >= first) & (applied <= last)
        table = np.column_stack([(applied[keep] - first).astype(np.float64), rows_np[keep]])
        bulk_reqs = [(k - first, r) for k in sorted(requests) if first <= k <= last
                for r in requests[k]]  # fmt: skip
        return np.asarray(cue.replay(last - first + 1, np.ascontiguousarray(table), bulk_reqs))
    rows = rows_np.tolist()
    ks = np.arange(first, last + 2)
    bounds = np.searchsorted(applied, ks).tolist()
    push = getattr(cue, "push", None)
    step = cue.step
    out = np.empty((last - first + 1, 19))
    for i, k in enumerate(range(first, last + 1)):
        reqs = requests.get(k)
        if reqs:
            for req in reqs:
                # a refusal here was a refusal in the log too (accepted=false)
                with contextlib.suppress(Exception):
                    cue.request(req)
        a, b = bounds[i], bounds[i + 1]
        if b - a == 1:
            out[i] = step(rows[a])
        elif b == a:
            out[i] = step(None)
        else:
            if push is None:
                raise LogError(
                    f"tick {k} took {b - a} inputs; this core's Cueing cannot push "
                    "without a tick (needs Cueing.push)"
                )
            for r in rows[a : b - 1]:
                push(r)
            out[i] = step(rows[b - 1])
    return out


def determinism(d: Decoded, table_path: Path, rate_hz: float) -> dict[str, Any]:
    logged = d.commands[np.argsort(d.commands["tick"], kind="stable")]
    first = int(d.ticks["tick"].min()) if len(d.ticks) else 0
    if first != 0:
        return {"deterministic": None, "why": f"log starts at tick {first}, not 0"}
    try:
        again = rerun(d, table_path, rate_hz)
    except LogError as exc:
        return {"deterministic": None, "why": str(exc)}
    from mca_server.native import core_hash

    logged_core = d.log.metadata.get("config", {}).get("core_sha256", "")
    same_core = None if not logged_core else logged_core == core_hash()
    idx = logged["tick"].astype(np.int64) - first
    ok_idx = idx < len(again)
    a, b = again[idx[ok_idx]], logged["row"][ok_idx]
    same = np.all(a.view(np.uint64) == b.view(np.uint64), axis=1)
    mismatched = int(np.sum(~same))
    first_bad = int(logged["tick"][ok_idx][~same][0]) if mismatched else None
    return {"deterministic": mismatched == 0, "mismatched_ticks": mismatched,
            "first_mismatch_tick": first_bad, "compared_ticks": int(np.sum(ok_idx)),
            "same_core_build": same_core}  # fmt: skip


def recue(d: Decoded, table_path: Path, rate_hz: float) -> dict[str, Any]:
    """Re-cue the logged drive with another table; compare tracking with the logged run."""
    cmds = d.commands[np.argsort(d.commands["tick"], kind="stable")]
    again = rerun(d, table_path, rate_hz)
    first = int(d.ticks["tick"].min()) if len(d.ticks) else 0
    # per tick, the command the platform had: the last one published at or before it (at
    # rest the stream is a heartbeat, and the platform holds the last command between two)
    k = np.searchsorted(cmds["tick"].astype(np.int64), first + np.arange(len(again)), "right") - 1
    had = k >= 0
    logged, again = cmds["row"][k[had]], again[had]
    ticks = first + np.flatnonzero(had)
    n = len(ticks)
    # vehicle reference per tick: the latest accepted input at or before each tick
    acc = d.inputs[d.inputs["verdict"] == 0]
    j = np.searchsorted(acc["applied_tick"].astype(np.int64), ticks, side="right") - 1
    if len(acc):
        ref = np.where(j[:, None] >= 0, acc["specific_force"][np.maximum(j, 0)], np.nan)
    else:  # no input was accepted: nothing to track
        ref = np.full((n, 3), np.nan)
    cols = [protocol.COMMAND_COLUMNS.index(c) for c in ("fx", "fy")]
    mask = np.all(np.isfinite(ref[:, :2]), axis=1)

    def rms(rows: np.ndarray) -> list[float]:
        err = rows[:n][mask][:, cols] - ref[mask][:, :2]
        return [round(float(math.sqrt(np.mean(e**2))), 4) if len(e) else 0.0 for e in err.T]

    return {"table": str(table_path), "ticks": int(n),
            "tracking_rms_m_s2": {"logged": dict(zip(("fx", "fy"), rms(logged), strict=True)),
                                  "recued": dict(zip(("fx", "fy"), rms(again), strict=True))},
            "max_abs_diff": {c: round(float(np.max(np.abs(again[:n, i] - logged[:n, i]))), 6)
                             for i, c in enumerate(protocol.COMMAND_COLUMNS) if i}}  # fmt: skip


def replay(
    path: str | Path,
    *,
    table: str | Path | None = None,
    recue_table: str | Path | None = None,
    check_determinism: bool = True,
) -> dict[str, Any]:
    """The whole report of ``mca replay`` as a JSON-ready dict."""
    import time

    t0 = time.perf_counter()
    d = decode(path)
    report = audit(d)
    _, rate = log_config(d)
    report["deterministic"] = None
    report["audit_time_s"] = round(time.perf_counter() - t0, 3)  # read + decode + audit
    t1 = time.perf_counter()
    if check_determinism:
        tpath = _table_of(d, table, None)
        if tpath is None:
            report["determinism"] = {"why": "no table (none attached; pass --table)"}
        else:
            det = determinism(d, tpath, rate)
            report["deterministic"] = det.pop("deterministic")
            report["determinism"] = det
    if recue_table is not None:
        report["recue"] = recue(d, Path(recue_table), rate)
    report["determinism_time_s"] = round(time.perf_counter() - t1, 3)
    report["total_time_s"] = round(time.perf_counter() - t0, 3)
    return report
