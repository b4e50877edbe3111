"""The server's process memory settings (``mca_server.service.process_memory``), each in a child
process so that the test runner's own heap and memory are left alone."""

from __future__ import annotations

import os
import subprocess
import sys


def _run(code: str, *argv: str) -> str:
    return subprocess.run(
        [sys.executable, "-c", code, *argv], capture_output=True, text=True, check=True, timeout=60
    ).stdout


def test_memory_lock_reports_its_outcome() -> None:
    code = (
        "from mca_server.service.process_memory import lock_memory\n"
        "print(lock_memory())\n"
        "print(open('/proc/self/status').read())\n"
    )
    verdict, status = _run(code).split("\n", 1)
    locked_kb = int(next(ln for ln in status.splitlines() if ln.startswith("VmLck:")).split()[1])
    if os.geteuid() == 0:  # root may lock any amount: the lock must take and pin pages
        assert verdict.startswith("memory locked, ")
        assert locked_kb > 0
    else:  # an unprivileged run may be refused; it must say so and not raise
        assert verdict.startswith(("memory locked", "memory not locked ("))


# The Rust extension's mappings, their size and resident kB, read from /proc/self/smaps.
_RESIDENT = """
import sys
from mca_server import _core
from mca_server.service.process_memory import lock_memory
if sys.argv[1] == "lock":
    print(lock_memory())
else:
    print("not locked")
kb = {"Size:": 0, "Rss:": 0}
inside = False
for line in open("/proc/self/smaps"):
    head = line.split()
    if "-" in head[0] and len(head) >= 5:  # a mapping's first line
        inside = len(head) == 6 and head[5] == _core.__file__
    elif inside and head[0] in kb:
        kb[head[0]] += int(head[1])
print(kb["Size:"], kb["Rss:"])
"""


def test_the_lock_faults_the_whole_extension_in() -> None:
    def run(mode: str) -> tuple[str, int, int]:
        out = _run(_RESIDENT, mode).splitlines()
        size_kb, rss_kb = (int(x) for x in out[1].split())
        return out[0], size_kb, rss_kb

    verdict, size_kb, rss_kb = run("lock")
    _, plain_size_kb, plain_rss_kb = run("plain")
    assert size_kb > 1024 and plain_size_kb == size_kb  # the extension is MiBs of code
    assert plain_rss_kb < 0.9 * plain_size_kb, "only what was run is resident without it"
    if os.geteuid() == 0:
        assert verdict.startswith("memory locked, ") and verdict.endswith("of code pre-faulted")
        assert rss_kb == size_kb, (verdict, size_kb, rss_kb)
    else:
        assert verdict.startswith(("memory locked", "memory not locked ("))


# Frees a 4 MiB block (glibc then raises its dynamic mmap threshold to 4 MiB), allocates
# 512 kiB in the main thread and prints where it lies: in an anonymous mapping of its own
# when large blocks are mapped apart, in the [heap] (the main arena) otherwise.
_PROBE = """
import ctypes, sys
from mca_server.service.process_memory import tune_malloc
if sys.argv[1] == "tuned":
    print(tune_malloc())
else:
    print("default")
libc = ctypes.CDLL(None)
libc.malloc.restype = ctypes.c_void_p
libc.malloc.argtypes = [ctypes.c_size_t]
libc.free.argtypes = [ctypes.c_void_p]
libc.free(libc.malloc(4 << 20))
p = libc.malloc(512 << 10)
for line in open("/proc/self/maps"):
    lo, hi = (int(x, 16) for x in line.split()[0].split("-"))
    if lo <= p < hi:
        print("heap" if line.rstrip().endswith("[heap]") else "mapped")
"""


def test_tuned_malloc_maps_large_blocks_on_their_own() -> None:
    tuned = subprocess.run(
        [sys.executable, "-c", _PROBE, "tuned"], capture_output=True, text=True, check=True
    ).stdout.split()
    default = subprocess.run(
        [sys.executable, "-c", _PROBE, "default"], capture_output=True, text=True, check=True
    ).stdout.split()
    assert " ".join(tuned[:-1]).startswith("malloc tuned (arenas <= 2"), tuned
    assert tuned[-1] == "mapped", tuned
    assert default[-1] == "heap", default  # the probe can tell the difference
