"""``mca log recover IN.mcap -o OUT.mcap``: salvage a truncated log."""

from __future__ import annotations

import argparse

from mca_server.log.recover import recover

HELP = "log tools: 'recover' salvages a truncated or corrupt MCAP log"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="log_command", required=True, metavar="ACTION")
    rec = sub.add_parser("recover", help="rewrite the intact part of IN as a valid MCAP file")
    rec.add_argument("input", help="the (truncated) MCAP log")
    rec.add_argument("-o", "--output", required=True, help="the recovered MCAP file")


def run(args: argparse.Namespace) -> int:
    report = recover(args.input, args.output)
    state = "complete" if report.complete else "truncated"
    print(
        f"{args.input}: {state}; read {report.bytes_read} of {report.bytes_total} bytes, "
        f"{report.chunks} chunks, {report.total_messages} messages, {report.metadata} metadata, "
        f"{report.attachments} attachments -> {args.output}"
    )
    if report.skipped:
        print(
            f"  skipped {report.skipped} damaged record(s), {report.bytes_skipped} bytes "
            "(reading went on at the next intact chunk)"
        )
    for topic, n in sorted(report.messages.items()):
        print(f"  {topic}: {n}")
    if report.stopped_at:
        print(f"  stopped at: {report.stopped_at}")
    return 0
