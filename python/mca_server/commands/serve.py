"""``mca serve --config C.toml``: run the cueing server on Zenoh until SIGINT/SIGTERM."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING

from mca_server import config as config_mod
from mca_server.service.server import Server, ServerOptions, serve
from mca_server.service.table_choice import cached_table_for

if TYPE_CHECKING:
    import zenoh

HELP = "run the real-time cueing server (Zenoh in/out, MCAP log)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", help="config TOML (default: the built-in default)")
    parser.add_argument("--table", help="table .mcat (default: build/load the cached table)")
    parser.add_argument(
        "--log", help="MCAP log path (default: <service.log_dir>/mca-<rig>-<utc>.mcap)"
    )
    parser.add_argument("--listen", help="zenoh endpoint to listen on, e.g. tcp/127.0.0.1:7447 "
                        "(overrides the default; ignored with service.zenoh_config)")  # fmt: skip
    parser.add_argument("--ready-file", help="write the config document here once serving")


def run(args: argparse.Namespace) -> int:
    from mca_server.service.zenoh_config import config_path, listen_config, server_config

    cfg = config_mod.resolve(args.config)
    # The zenoh config is read before a table is built: a typo there fails in a second.
    zconf_path = config_path(cfg.service.zenoh_config, cfg.base_dir)
    zconf: zenoh.Config | None
    if zconf_path:
        zconf = server_config(zconf_path)
    else:
        zconf = listen_config(args.listen) if args.listen else None
    table = Path(args.table) if args.table else cached_table_for(cfg)
    options = ServerOptions(table_path=table, log_path=Path(args.log) if args.log else None,
                            zenoh_config=zconf)  # fmt: skip

    def ready(server: Server) -> None:
        print(f"mca serve: rig '{cfg.service.rig}' on '{server.keys.base}/**', "
              f"log {server.log_path}", flush=True)  # fmt: skip
        if args.ready_file:
            Path(args.ready_file).write_text(json.dumps(server.config_document()))

    server = serve(cfg, options, ready=ready)
    print(f"mca serve: stopped; {server.commands_published} commands published, "
          f"log {server.log_path}")  # fmt: skip
    return 0
