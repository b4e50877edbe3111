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

#: Subcommands in the order ``mca --help`` lists them.
COMMANDS = (
    "build",
    "cue",
    "serve",
    "sim",
    "demo",
    "replay",
    "log",
    "evaluate",
    "report",
    "tune",
)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="mca", description="Explicit-MPC motion cueing.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMANDS:
        try:
            module = importlib.import_module(f"mca_server.commands.{name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"mca_server.commands.{name}":
                raise
            continue  # command not part of this build
        p = sub.add_parser(name, help=module.HELP, description=module.HELP)
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        code: int = args._run(args)
    except McaError as exc:
        print(f"mca {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    return code


if __name__ == "__main__":
    sys.exit(main())
