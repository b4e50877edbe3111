"""``mca replay LOG.mcap [--json]``: latency audit, determinism check, re-cueing."""

from __future__ import annotations

import argparse
import json

from mca_server.log.replay import replay

HELP = "audit a server log: latency, jitter, late ticks, losses, determinism; re-cue it"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("log", help="an MCAP log written by `mca serve`")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--config", help="re-cue the drive with this config (its cached table)")
    parser.add_argument("--table", help="re-cue the drive with this table (.mcat)")
    parser.add_argument("--log-table", help="the table the log was made with (default: the "
                        "one attached to the log)")  # fmt: skip
    parser.add_argument("--no-determinism", action="store_true", help="skip the core re-run")


def run(args: argparse.Namespace) -> int:
    recue_table = args.table
    if args.config and not recue_table:
        from mca_server import config as config_mod
        from mca_server.offline.table_builder import cached_table_path

        recue_table = str(cached_table_path(config_mod.load(args.config)))
    report = replay(args.log, table=args.log_table, recue_table=recue_table,
                    check_determinism=not args.no_determinism)  # fmt: skip
    if args.json:
        print(json.dumps(report))
        return 0
    lat, jit = report["latency_us"], report["period_jitter_us"]
    print(
        f"{args.log}: {report['ticks']} ticks, {report['commands']} commands, "
        f"{report['inputs']} inputs ({'complete' if report['log_complete'] else 'truncated'})"
    )
    print(
        f"  input->command latency us: p50 {lat['p50']}  p99 {lat['p99']}  "
        f"p99.9 {lat['p999']}  max {lat['max']}  ({report['latency_samples']} samples)"
    )
    tp = report["tick_to_publish_us"]
    print(
        f"  of which tick start->publish us: p50 {tp['p50']}  p99 {tp['p99']}  max {tp['max']}"
        " (the rest is the wait for the next tick)"
    )
    print(
        f"  tick period jitter us: p50 {jit['p50']}  p99 {jit['p99']}  max {jit['max']}; "
        f"late ticks (>2 ms): {report['late_ticks']}, max lateness {report['max_lateness_us']} us"
    )
    print(
        f"  lost samples: {report['lost_samples']}, rejected: {report['rejected_samples']} "
        f"{report['rejected_by_reason']}, command seq gaps: {report['command_seq_gaps']}"
    )
    print(f"  limits: {report['limit_violations']} violations; finite: {report['commands_finite']}")
    print(f"  states: {', '.join(report['state_changes']) or '-'}")
    print(f"  deterministic: {report['deterministic']} {report.get('determinism', '')}")
    if "recue" in report:
        r = report["recue"]["tracking_rms_m_s2"]
        print(
            f"  re-cue with {report['recue']['table']}: tracking RMS logged {r['logged']}, "
            f"re-cued {r['recued']}"
        )
    print(f"  time: audit {report['audit_time_s']} s, determinism/re-cue "
          f"{report['determinism_time_s']} s")  # fmt: skip
    return 0
