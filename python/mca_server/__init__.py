"""mca: explicit-MPC motion cueing for driving simulators."""

from mca_server.errors import (
    BuildError,
    ConfigError,
    LogError,
    McaError,
    ProtocolError,
    TableError,
)

__version__ = "0.1.0"

__all__ = [
    "BuildError",
    "ConfigError",
    "LogError",
    "McaError",
    "ProtocolError",
    "TableError",
    "__version__",
]
