"""The one exception tree of mca. Every error a user can see is an ``McaError``."""

from __future__ import annotations


class McaError(Exception):
    """Base class of every error raised by mca."""


class ConfigError(McaError, ValueError):
    """A configuration file or value is invalid. The message names the key."""


class TableError(McaError, ValueError):
    """A region table (``.mcat``) is invalid, corrupt or does not match its config."""


class BuildError(McaError, RuntimeError):
    """The offline builder failed (mp-QP exploration or verification)."""


class ProtocolError(McaError, ValueError):
    """A wire message is malformed (bad length, version, or field)."""


class LogError(McaError, ValueError):
    """An MCAP log is unreadable or lacks a channel that the audit needs."""


class InputError(McaError, ValueError):
    """Input data or an argument is malformed (array shape, CSV column, non-finite value)."""


class StateError(McaError, ValueError):
    """A request is invalid in the current state (e.g. engage while in fault)."""
