"""The server's memory lock (``engine.realtime_priority > 0``), in a child process so that the
test runner's own memory is not locked."""

from __future__ import annotations

import os
import subprocess
import sys


def test_memory_lock_reports_its_outcome() -> None:
    code = (
        "from mca_server.service import _lock_memory\n"
        "print(_lock_memory())\n"
        "print(open('/proc/self/status').read())\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=60
    ).stdout
    verdict, status = out.split("\n", 1)
    locked_kb = int(next(ln for ln in status.splitlines() if ln.startswith("VmLck:")).split()[1])
    if os.geteuid() == 0:  # root may lock any amount: the lock must take and pin pages
        assert verdict == "memory locked"
        assert locked_kb > 0
    else:  # an unprivileged run may be refused; it must say so and not raise
        assert verdict == "memory locked" or verdict.startswith("memory not locked (")
