"""mca: explicit-MPC motion cueing for driving simulators."""

from mca_server.build import build_table
from mca_server.cue import cue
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
from mca_server.table import Table

__version__ = "0.1.0"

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
