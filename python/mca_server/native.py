"""The native core ``mca_server._core``: loading it with a clear error, and its identity."""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

from mca_server.errors import McaError


def native_core() -> Any:
    """The loaded ``_core`` module (``McaError`` naming the problem if it is missing or stale)."""
    try:
        from mca_server import _core as core
    except ImportError as exc:  # pragma: no cover - broken install
        raise McaError(f"the native core mca_server._core cannot be loaded: {exc}") from None
    if not hasattr(core, "Engine"):
        raise McaError("this build of mca_server._core has no Engine (rebuild: make install)")
    return core


def core_hash() -> str:
    """SHA-256 of the native core library: a replay with another build of the core may
    legitimately differ, and the audit says so."""
    from mca_server import _core as core

    return hashlib.sha256(Path(core.__file__ or "").read_bytes()).hexdigest()
