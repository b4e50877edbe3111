"""The ``mca`` command line. Each subcommand lives in ``mca_server.commands.<name>``.

A command module defines ``HELP`` (one line), ``add_arguments(parser)`` and
``run(args) -> int``. Every ``McaError`` is reported as one clear line and exit code 2;
anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from mca_server.errors import McaError

#: Subcommands in the order ``mca --help`` lists them, with their one-line help. Only the
#: module of the command being run is imported, so ``mca`` starts fast.
COMMANDS: dict[str, str] = {
    "build": "build and verify the explicit-MPC region table of a config",
    "workspace": "per-DOF limits proven to keep every hexapod actuator in its stroke",
    "cue": "cue a vehicle drive CSV into 1 kHz platform commands (offline)",
    "serve": "run the real-time cueing server (Zenoh in/out, MCAP log)",
    "sim": "publish a built-in manoeuvre or a CSV drive as vehicle motion over Zenoh",
    "probe": "measure a running server from outside: latency, its split, parks, CPU (one clock)",
    "demo": "one command: server + simulated drive over Zenoh, MCAP log, audit, plot",
    "replay": "audit a server log: latency, jitter, losses, determinism; re-cue it",
    "log": "log tools: 'recover' salvages a truncated MCAP log",
    "evaluate": "objective cueing metrics of drives x algorithms x configs",
    "report": "HTML report of one or more drives (plots, OMCT, metrics, baselines)",
    "tune": "sweep tuning keys over the drives; Pareto front of fidelity vs workspace",
}


def _parser(argv: Sequence[str]) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="mca", description="Explicit-MPC motion cueing.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    chosen = next((a for a in argv if not a.startswith("-")), None)
    for name, help_text in COMMANDS.items():
        if name != chosen:
            sub.add_parser(name, help=help_text)
            continue
        module = importlib.import_module(f"mca_server.commands.{name}")
        p = sub.add_parser(name, help=module.HELP, description=module.HELP)
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


#: Commands that hold a zenoh session: run as the program, they end the process without
#: interpreter finalization (``_exit_now``).
EXIT_AT_ONCE = frozenset({"serve", "sim", "probe"})


def main(argv: Sequence[str] | None = None) -> int:
    as_program = argv is None
    argv = list(sys.argv[1:] if argv is None else argv)
    args = _parser(argv).parse_args(argv)
    try:
        code: int = args._run(args)
    except McaError as exc:
        print(f"mca {args.command}: error: {exc}", file=sys.stderr)
        code = 2
    except KeyboardInterrupt:
        code = 130
    if as_program and args.command in EXIT_AT_ONCE:
        _exit_now(code)
    return code


def _exit_now(code: int) -> None:
    """End the process here, once the command has stopped everything (the server's log is
    finished, its session closed). Zenoh's runtime threads may still drop Python objects while
    the interpreter finalizes; CPython then ends such a thread with ``pthread_exit``, whose
    forced unwind through Rust frames aborts the process ("FATAL: exception not rethrown",
    exit -6)."""
    import os

    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


if __name__ == "__main__":
    sys.exit(main())
