"""``mca demo``: the whole product in one command, no external server.

1. builds (or loads from the cache) the default table;
2. starts ``mca serve`` as its own process (own Zenoh session, loopback, a free port);
3. starts ``mca probe`` as a process of its own, simulator and platform at once: it
   publishes the ISO 3888-1 double lane change at 1 kHz (a lead-in at rest, the manoeuvre,
   a short hold), engages, parks after the drive and stamps every send and every command
   received with one clock;
4. stops the server (SIGTERM: the MCAP log ``DIR/demo.mcap`` is finished);
5. runs the replay audit (latency, late ticks, losses, limits, determinism): the inside
   view, beside the probe's outside view (``mca_server.service.probe_report``);
6. compares the fidelity with the classical washout (offline cueing of the same drive);
7. writes ``DIR/demo.png`` and ``DIR/demo.json`` and prints a short summary.
"""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from mca_server import config as config_mod
from mca_server.drives import scenarios
from mca_server.errors import McaError
from mca_server.fidelity import metrics
from mca_server.log.replay import decode, replay
from mca_server.service import probe_report
from mca_server.service.actuator_out import log_summary as actuator_log_summary
from mca_server.service.probe import ProbeRecord
from mca_server.wire import protocol

DRIVE = "double_lane_change"
_TAIL = 500  # samples of the last row sent after the drive, before `park`


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def run_demo(
    out_dir: str | Path,
    *,
    config_path: str | Path | None = None,
    table: str | Path | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Run the demo (default config and its cached table unless given); returns the
    summary (also written to ``DIR/demo.json``)."""
    from mca_server.offline.table_builder import cached_table_path

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    say = print if progress else (lambda *_a, **_k: None)
    t_start = time.monotonic()
    base_text = Path(config_path).read_text() if config_path else config_mod.default_text()
    cfg0 = config_mod.load(config_path) if config_path else config_mod.default()
    say("mca demo: table ...", flush=True)
    table = Path(table) if table else cached_table_path(cfg0, progress=progress)
    cfg_path = out / "demo.toml"
    # SCHED_FIFO for the server and the simulator thread where permitted (root or
    # CAP_SYS_NICE): on a shared machine a drive would otherwise see ticks tens of ms late
    cfg_path.write_text(
        base_text + '\n[service]\nrig = "demo"\n\n[engine]\nrealtime_priority = 50\n'
    )
    cfg = config_mod.load(cfg_path)
    log = out / "demo.mcap"
    ready = out / ".ready.json"
    ready.unlink(missing_ok=True)
    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    say(f"mca demo: starting the server on {endpoint} ...", flush=True)
    server = subprocess.Popen(
        [sys.executable, "-m", "mca_server", "serve", "--config", str(cfg_path), "--table",
         str(table), "--log", str(log), "--listen", endpoint, "--ready-file", str(ready)],
        stdout=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 30.0
        while not ready.exists():
            if server.poll() is not None or time.monotonic() > deadline:
                raise McaError("demo: the server did not start (run `mca serve` to see why)")
            time.sleep(0.02)
        drive = scenarios.drive(DRIVE)
        lead_s = cfg.supervisor.engage_time_s + 0.7
        n_lead = round(lead_s * 1000.0)
        lead = np.repeat(drive[:1], n_lead, axis=0)
        tail = np.repeat(drive[-1:], _TAIL, axis=0)
        feed = np.vstack([lead, drive, tail])
        feed[:, 0] = np.arange(feed.shape[0]) / 1000.0  # one clock for lead-in, drive, hold
        feed_csv = out / "demo_drive.csv"
        scenarios.save_csv(feed_csv, feed)
        record_path = out / "probe.npz"
        record_path.unlink(missing_ok=True)
        # The simulator and the platform are a process of their own (as real ones would
        # be): `mca probe` sends the drive, engages, parks, and stamps every send and every
        # command received with one clock, the outside view of the run.
        probe = subprocess.Popen(
            [sys.executable, "-m", "mca_server", "probe", str(feed_csv), "--config",
             str(cfg_path), "--connect", endpoint, "--first-seq", "1", "--lead-s", "0",
             "--tail-s", "0", "--idle-s", "1", "--realtime-priority", "40", "--record",
             str(record_path), "--json"],
            stdout=subprocess.PIPE, text=True,
        )  # fmt: skip
        say(f"mca demo: driving the {DRIVE} ({drive[-1, 0]:.1f} s) ...", flush=True)
        probe_out, _ = probe.communicate(timeout=feed.shape[0] / 1000.0 + 60.0)
        if not record_path.exists():
            raise McaError(f"demo: the probe failed (exit {probe.returncode}): {probe_out}")
    finally:
        if server.poll() is None:
            server.send_signal(signal.SIGTERM)
        server.wait(timeout=30)
    say("mca demo: auditing the log ...", flush=True)
    audit = replay(log)
    outside = probe_report.summarise(ProbeRecord.load(record_path), log)
    fidelity = _fidelity(log, feed, n_lead, drive, cfg0, table)
    summary = {
        "log": str(log),
        "plot": str(out / "demo.png"),
        "drive": DRIVE,
        "ticks": audit["ticks"],
        "latency_us": audit["latency_us"],
        "period_jitter_us": audit["period_jitter_us"],
        "late_ticks": audit["late_ticks"],
        "max_lateness_us": audit["max_lateness_us"],
        "lost_samples": audit["lost_samples"],
        "rejected_samples": audit["rejected_samples"],
        "limit_violations": audit["limit_violations"],
        "commands_finite": audit["commands_finite"],
        "deterministic": audit["deterministic"],
        "states": audit["state_changes"],
        "fidelity": fidelity,
        "outside": outside,
        "wall_time_s": round(time.monotonic() - t_start, 1),
    }
    if cfg0.hexapod is not None:
        summary["actuators"] = actuator_log_summary(log, cfg0)
    _plot(log, feed, drive, cfg0, table, out / "demo.png", summary)
    (out / "demo.json").write_text(json.dumps(summary, indent=1))
    ready.unlink(missing_ok=True)
    return summary


def _online_reference(log: Path, feed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Logged commands of the run and the vehicle input each one used (by input seq)."""
    d = decode(log)
    cmds = d.commands[np.argsort(d.commands["tick"], kind="stable")]
    seq = cmds["input_seq"].astype(np.int64)
    ref = np.full((len(cmds), 7), np.nan)
    ok = (seq >= 1) & (seq <= len(feed))
    ref[ok] = feed[seq[ok] - 1]
    return cmds, ref


def _fidelity(
    log: Path, feed: np.ndarray, n_lead: int, drive: np.ndarray, cfg: Any, table: Path
) -> dict[str, Any]:
    from mca_server.online.cue import cue

    cmds, ref = _online_reference(log, feed)
    running = (cmds["state"] == 2) & (cmds["input_seq"] > n_lead)
    c = {n: i for i, n in enumerate(protocol.COMMAND_COLUMNS)}
    online = {}
    for col, j in (("fx", 1), ("fy", 2)):
        err = cmds["row"][running, c[col]] - ref[running, j]
        online[col] = round(float(np.sqrt(np.mean(err**2))), 4) if err.size else None
    offline = {}
    for algo in ("mpc", "washout"):
        sim = cue(cfg, drive, algorithm=algo, table=table)
        s = metrics.summary(drive, sim, cfg)
        offline[algo] = {k: round(v, 4) for k, v in s.items() if k.startswith("rmse")}
    ratio = offline["mpc"]["rmse_sf"] / max(offline["washout"]["rmse_sf"], 1e-12)
    return {
        "online_rmse_m_s2": online,
        "offline": offline,
        "mpc_over_washout_rmse": round(ratio, 3),
    }


def _plot(
    log: Path, feed: np.ndarray, drive: np.ndarray, cfg: Any, table: Path, path: Path,
    summary: dict[str, Any],
) -> None:  # fmt: skip
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from mca_server.online.cue import cue

    d = decode(log)
    cmds, ref = _online_reference(log, feed)
    c = {n: i for i, n in enumerate(protocol.COMMAND_COLUMNS)}
    t = cmds["row"][:, 0] - cmds["row"][0, 0]
    wash = cue(cfg, drive, algorithm="washout", table=table)
    # the offline washout on the time base of the online run (drive starts after the lead-in)
    n_lead = len(feed) - len(drive) - _TAIL
    first = int(np.argmax(cmds["input_seq"] > n_lead))
    t_w = wash[:, 0] + t[first] if len(cmds) else wash[:, 0]
    fig, ax = plt.subplots(2, 2, figsize=(12, 7), constrained_layout=True)
    a = ax[0, 0]
    a.plot(t, ref[:, 2], "k", lw=1, label="vehicle ay")
    a.plot(
        t, cmds["row"][:, c["fy"]], "C0", label=f"platform fy, online ({cfg.cueing['sway'].model})"
    )
    a.plot(t_w, wash[:, c["fy"]], "C1--", lw=1, label="platform fy, classical washout")
    a.set(xlabel="s", ylabel="m/s²", title="lateral specific force")
    a.legend(fontsize=8)
    a = ax[0, 1]
    lim = cfg.translation["sway"].position_m
    a.plot(t, cmds["row"][:, c["y"]], "C0", label="y (m)")
    a.plot(t, cmds["row"][:, c["roll"]] * 10, "C2", label="roll (rad ×10)")
    a.axhline(lim, color="r", lw=0.8, ls=":")
    a.axhline(-lim, color="r", lw=0.8, ls=":", label="y limit")
    a.set(xlabel="s", title="platform sway and roll")
    a.legend(fontsize=8)
    a = ax[1, 0]
    acc = d.inputs[d.inputs["verdict"] == 0]
    order = np.argsort(d.ticks["tick"])
    ticks = d.ticks[order]
    pos = np.searchsorted(ticks["tick"], acc["applied_tick"])
    ok = pos < len(ticks)
    ok[ok] &= ticks["publish_ns"][pos[ok]] > 0  # 0: at rest, not published
    lat = (ticks["publish_ns"][pos[ok]] - acc["receive_ns"][ok]) / 1e3
    a.hist(lat, bins=80, color="C0")
    a.set(xlabel="µs", ylabel="samples", title="input → command latency (from the MCAP)")
    a = ax[1, 1]
    a.plot(ticks["tick"] / 1000.0, ticks["lateness_us"], "C3", lw=0.6)
    a.set(xlabel="s", ylabel="µs", title="tick start lateness")
    lat_s = summary["latency_us"]
    fig.suptitle(
        f"mca demo: {DRIVE}; latency p50 {lat_s['p50']} µs p99 {lat_s['p99']} µs; "
        f"late ticks {summary['late_ticks']}; limit violations {summary['limit_violations']}"
    )
    fig.savefig(path, dpi=90)
    plt.close(fig)


def print_summary(s: dict[str, Any]) -> None:
    lat, f = s["latency_us"], s["fidelity"]
    print(f"mca demo: done in {s['wall_time_s']} s; log {s['log']}, plot {s['plot']}")
    print(f"  ticks {s['ticks']}, states {' '.join(s['states'])}")
    print(f"  inside view (the log's audit), server receive -> publish, us: p50 {lat['p50']} "
          f"p99 {lat['p99']} p99.9 {lat['p999']} max {lat['max']}; "
          f"late ticks (>2 ms) {s['late_ticks']} (worst {s['max_lateness_us']} us)")  # fmt: skip
    kept = s["limit_violations"] == 0 and s["commands_finite"]
    print("\n".join("  " + line for line in probe_report.text(s["outside"])))
    print(f"  lost samples {s['lost_samples']}, rejected {s['rejected_samples']}; limits kept: "
          f"{kept}; deterministic: {s['deterministic']}")  # fmt: skip
    if "actuators" in s:
        a = s["actuators"]
        print(f"  hexapod: {a['published']} actuator set-points, lengths {a.get('length_min_m')}"
              f"..{a.get('length_max_m')} m in stroke {a.get('stroke_m')}, |rate| <= "
              f"{a.get('rate_max_m_s')} m/s (limit {a.get('velocity_m_s')}); violations "
              f"{a['violations']}")  # fmt: skip
    print(f"  fidelity (RMS specific-force error, offline, same drive): explicit MPC "
          f"{f['offline']['mpc']['rmse_sf']} vs classical washout "
          f"{f['offline']['washout']['rmse_sf']} m/s² (ratio {f['mpc_over_washout_rmse']}); "
          f"online fx/fy {f['online_rmse_m_s2']}")  # fmt: skip
