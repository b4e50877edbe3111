"""A one-line progress display on stderr for the mp-QP exploration."""

from __future__ import annotations

import sys
import time


class Progress:
    """Rewrites one stderr line at most every 0.25 s; silent unless enabled."""

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled
        self.last = 0.0
        self.t0 = time.perf_counter()

    def show(self, text: str, force: bool = False) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if force or now - self.last > 0.25:
            self.last = now
            sys.stderr.write(f"\r[mpqp {now - self.t0:6.1f} s] {text}\033[K")
            sys.stderr.flush()

    def done(self, text: str) -> None:
        if self.enabled:
            sys.stderr.write(f"\r[mpqp] {text}\033[K\n")
            sys.stderr.flush()
