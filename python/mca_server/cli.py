"""The ``mca`` command line. Each subcommand lives in ``mca_server.commands.<name>``.

A command module defines ``HELP`` (one line), ``add_arguments(parser)`` and
``run(args) -> int``. The error contract of every command (README, "Errors"): bad input (an
``McaError``, or an ``OSError`` naming a file) is one line ``mca <cmd>: error: ...`` and exit
code 2; any other exception is a bug: one line saying so and exit code 1. A traceback is shown
only with ``MCA_DEBUG=1`` in the environment.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import traceback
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
    except KeyboardInterrupt:
        code = 130
    except Exception as exc:
        code = report_error(args.command, exc)
    if as_program and args.command in EXIT_AT_ONCE:
        _exit_now(code)
    return code


#: Exit code of bad input (an ``McaError``) and of an internal error (a bug).
EXIT_BAD_INPUT, EXIT_BUG = 2, 1


def report_error(command: str, exc: BaseException) -> int:
    """Print the one line of the error contract for ``exc`` and return the exit code."""
    if os.environ.get("MCA_DEBUG") == "1":
        traceback.print_exception(exc)
    if isinstance(exc, McaError):
        line, code = f"mca {command}: error: {exc}", EXIT_BAD_INPUT
    elif isinstance(exc, OSError) and exc.filename is not None:
        line, code = f"mca {command}: error: {exc.filename}: {exc.strerror}", EXIT_BAD_INPUT
    else:
        line = (
            f"mca {command}: internal error (a bug in mca, please report it): "
            f"{type(exc).__name__}: {exc}; run with MCA_DEBUG=1 for the traceback"
        )
        code = EXIT_BUG
    print(" ".join(line.split()), file=sys.stderr)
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
