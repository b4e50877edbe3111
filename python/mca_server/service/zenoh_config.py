"""Zenoh session settings for the server and its clients (sim, operator tools, tests).

Default (no ``service.zenoh_config``): peer mode, the server listens on
``tcp/127.0.0.1:7447`` only, multicast scouting off, clients connect to that endpoint.
A zenoh JSON5 file named by ``service.zenoh_config`` replaces these defaults wholesale
(mode, endpoints, TLS, user/password, access control are all zenoh's own keys), and
mca then only adds its latency settings below, unless the file sets them itself.

Latency/no-loss settings (zenoh's defaults drop samples at 1 kHz; docs/service.md has the
figures): larger transmission queues, batching kept but commands and
inputs are sent ``express`` (not held for batching) with ``CongestionControl.BLOCK`` (a
full queue waits instead of dropping) at ``Priority.REAL_TIME``.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import zenoh

from mca_server.errors import ConfigError

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"

# Applied unless the user's file sets the same key.
_TUNING: dict[str, object] = {
    "transport/link/tx/queue/size/real_time": 16,
    "transport/link/tx/queue/size/interactive_high": 8,
    "transport/link/tx/queue/size/data": 16,
    "transport/link/tx/queue/congestion_control/drop/wait_before_drop": 5000,
}


# zenoh's errors say where in zenoh's source they were raised (at the end, or inside the
# brackets of a nested error): not the user's business.
_SOURCE_LOCATION = re.compile(r"\s+at \S+?\.rs:\d+\.?(?=[\])}]*(?:\s|$))")


def zenoh_reason(exc: BaseException) -> str:
    """A zenoh error's message on one line, without zenoh's source locations."""
    return _SOURCE_LOCATION.sub("", " ".join(str(exc).split()))


def config_path(name: str, base_dir: str | Path) -> Path | None:
    """``service.zenoh_config`` as a path (relative ones from the config file's folder)."""
    if not name:
        return None
    p = Path(name)
    return p if p.is_absolute() else Path(base_dir) / p


def _load(path: str | Path) -> zenoh.Config:
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"'service.zenoh_config' = '{p}': no such file")
    try:
        return zenoh.Config.from_file(str(p))
    except Exception as exc:  # zenoh.ZError: bad JSON5 or unknown key
        raise ConfigError(f"zenoh config '{p}' is invalid: {zenoh_reason(exc)}") from None


def _tune(conf: zenoh.Config, user_set: bool) -> zenoh.Config:
    for key, value in _TUNING.items():
        if user_set:
            try:
                current = json.loads(conf.get_json(key))
            except Exception:
                current = None
            default = json.loads(zenoh.Config().get_json(key))
            if current != default:
                continue  # the user's file chose a value: keep it
        conf.insert_json5(key, json.dumps(value))
    return conf


def server_config(zenoh_config_path: str | Path | None = None) -> zenoh.Config:
    """The server's session config: the user's file, or loopback peer defaults."""
    if zenoh_config_path:
        return _tune(_load(zenoh_config_path), user_set=True)
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("listen/endpoints", json.dumps([DEFAULT_ENDPOINT]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    return _tune(conf, user_set=False)


def listen_config(endpoint: str) -> zenoh.Config:
    """Loopback peer config listening on ``endpoint`` (tests, demo)."""
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("listen/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    return _tune(conf, user_set=False)


def client_config(
    connect: str | None = DEFAULT_ENDPOINT, zenoh_config_path: str | Path | None = None
) -> zenoh.Config:
    """A client-side session (sim, operator, tests): a file, or connect to ``connect``."""
    if zenoh_config_path:
        return _tune(_load(zenoh_config_path), user_set=True)
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("listen/endpoints", "[]")
    conf.insert_json5("connect/endpoints", json.dumps([connect or DEFAULT_ENDPOINT]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    return _tune(conf, user_set=False)
