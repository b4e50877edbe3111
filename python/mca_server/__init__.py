"""mca: explicit-MPC motion cueing for driving simulators."""

from mca_server.errors import (
    BuildError,
    ConfigError,
    InputError,
    LogError,
    McaError,
    ProtocolError,
    StateError,
    TableError,
)
from mca_server.offline.table_builder import build_table
from mca_server.online.cue import cue
from mca_server.table import Table
from mca_server.version import __version__

__all__ = [
    "BuildError",
    "ConfigError",
    "InputError",
    "LogError",
    "McaError",
    "ProtocolError",
    "StateError",
    "Table",
    "TableError",
    "__version__",
    "build_table",
    "cue",
]
