"""Reading an input file safely: a regular file only, at most a bounded number of bytes.

A FIFO or a character device given as an input (``mkfifo t.mcat``, ``/dev/zero``) would block
a reader forever or fill the memory; every loader reads through ``read_input``, which refuses
what is not a regular file and anything larger than its bound, naming the file.
"""

from __future__ import annotations

import os
import stat
from collections.abc import Callable
from pathlib import Path

from mca_server.errors import McaError

#: Largest config or drive CSV read (bytes): far above any real one.
TEXT_LIMIT_BYTES = 256 * 1024 * 1024
#: Largest region table or MCAP log read (bytes).
BINARY_LIMIT_BYTES = 16 * 1024 * 1024 * 1024
#: Bytes a ``check_head`` of ``read_input`` sees (a table's header and CRC are 76).
HEAD_BYTES = 4096


def read_input(
    path: str | Path,
    what: str,
    error: type[McaError],
    limit_bytes: int = BINARY_LIMIT_BYTES,
    check_head: Callable[[bytes, int], int] | None = None,
) -> bytes:
    """The bytes of the regular file ``path``; ``error`` naming ``what`` and the file if it
    cannot be opened, is not a regular file or is larger than ``limit_bytes``.
    ``check_head(first bytes, file size)``, if given, sees the first ``HEAD_BYTES`` before
    the rest is read: it returns the most bytes to read (e.g. the size the file's header
    declares) or raises ``error`` to refuse the file, the message prefixed with the file."""
    p = Path(path)
    try:
        # O_NONBLOCK: opening a FIFO without a writer must not block; a regular file ignores it
        fd = os.open(p, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except OSError as exc:
        raise error(f"cannot read {what} '{p}': {exc.strerror}") from None
    with os.fdopen(fd, "rb") as fh:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise error(f"{what} '{p}' is not a regular file")
        if info.st_size > limit_bytes:
            raise error(
                f"{what} '{p}' has {info.st_size} bytes, more than the {limit_bytes} "
                "bytes a reader accepts"
            )
        try:
            bound = limit_bytes
            if check_head:
                try:
                    bound = min(bound, check_head(fh.read(HEAD_BYTES), info.st_size))
                except error as exc:
                    raise error(f"{p}: {exc}") from None
                fh.seek(0)
            data = fh.read(bound + 1)  # one more: a file that grew is seen
        except OSError as exc:
            raise error(f"cannot read {what} '{p}': {exc.strerror}") from None
    if len(data) > limit_bytes:
        raise error(f"{what} '{p}' grew beyond {limit_bytes} bytes while being read")
    return data


def decode_text(data: bytes, path: str | Path, what: str, error: type[McaError]) -> str:
    """``data`` as UTF-8, or ``error`` naming the file, the line and the byte offset."""
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise error(
            f"{what} '{path}' is not UTF-8: byte 0x{data[exc.start]:02x} at offset "
            f"{exc.start} (line {line}); save the file as UTF-8"
        ) from None


def check_output(path: str | Path, what: str, error: type[McaError]) -> None:
    """``error`` unless ``path`` can be written as a file: not a directory, in an existing,
    writable directory. Commands call it before their work, not after it."""
    p = Path(path)
    if p.is_dir():
        raise error(f"{what} '{p}' is a directory; give a file name")
    parent = p.parent
    if not parent.is_dir():
        raise error(f"{what} '{p}': directory '{parent}' does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise error(f"{what} '{p}': directory '{parent}' is not writable")
