"""Issue 13 item 11: the helper processes of ``mca build`` die with it, whatever kills it
(SIGTERM, SIGKILL): none is left blocked on its pipe."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest


def children_of(pid: int) -> set[int]:
    """Live (not zombie) processes whose parent is ``pid``."""
    out = set()
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid and fields[0] != "Z":
                out.add(int(entry.name))
    return out


def alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL], ids=["SIGTERM", "SIGKILL"])
def test_11_build_helpers_die_with_the_build(tmp_path: Path, sig: signal.Signals) -> None:
    build = subprocess.Popen(
        [sys.executable, "-m", "mca_server", "build", "-o", str(tmp_path / "t.mcat"),
         "--workers", "2", "--quiet"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    helpers: set[int] = set()
    try:
        deadline = time.monotonic() + 120
        while not helpers and build.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
            helpers = children_of(build.pid)
        assert helpers, "the build forked no helper"
        time.sleep(0.5)  # the helper is at work (blocked on its pipe between batches)
        helpers |= children_of(build.pid)
        os.kill(build.pid, sig)
        build.wait(timeout=30)
        gone_by = time.monotonic() + 2.0
        while any(alive(p) for p in helpers) and time.monotonic() < gone_by:
            time.sleep(0.05)
        left = [p for p in helpers if alive(p)]
        assert not left, f"helpers {left} outlived the build"
    finally:
        if build.poll() is None:
            build.kill()
            build.wait()
        for p in helpers:  # a failed run must not leave them behind either
            if alive(p):
                os.kill(p, signal.SIGKILL)
