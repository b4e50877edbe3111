"""Process-wide settings of the server: a flat heap, pages that stay in RAM, real-time threads.

- :func:`tune_malloc` (always, first thing at server start): glibc's malloc otherwise gives
  each thread its own arena (zenoh's runtime threads, the recorder, the I/O threads) and
  raises its mmap threshold every time a large block is freed, so that the MCAP chunk
  buffers and zenoh's batches end up carved from the arenas, whose resident size then
  creeps up by fragmentation for minutes. With at most two arenas and fixed mmap/trim
  thresholds, large blocks are mapped and unmapped on their own and the heap stays flat
  (docs/service.md has the figures).
- :func:`lock_memory` (with ``engine.realtime_priority > 0``): ``mlockall`` so that no page
  of the process is reclaimed and faulted back in under the tick thread, then
  :func:`prefault_code`: every page of the Rust extension (the tick thread's code, its
  constants) mapped and locked at once, so that a code path the first drive takes (engage,
  running, parking) does not fault its pages in under the tick thread.
(SCHED_FIFO for the data-plane threads is set by the Rust data plane, ``_core.Link``.)

Both report their outcome as a short string and never raise.
"""

from __future__ import annotations

import ctypes
import os
from pathlib import Path

from mca_server.errors import McaError
from mca_server.native import native_core

# <malloc.h> (glibc)
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD, _M_ARENA_MAX = -1, -3, -8
# <sys/mman.h> (Linux)
_MCL_CURRENT, _MCL_FUTURE, _MCL_ONFAULT = 1, 2, 4
_MADV_POPULATE_READ, _MADV_POPULATE_WRITE = 22, 23  # Linux 5.14
ARENA_MAX = 2
MMAP_THRESHOLD_BYTES = 128 * 1024
TRIM_THRESHOLD_BYTES = 256 * 1024


def tune_malloc() -> str:
    """At most :data:`ARENA_MAX` malloc arenas; blocks of :data:`MMAP_THRESHOLD_BYTES` and
    more mapped on their own; free memory above :data:`TRIM_THRESHOLD_BYTES` at the top of
    the heap returned. Takes effect for threads started afterwards."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        mallopt = libc.mallopt
    except (OSError, AttributeError) as exc:
        return f"malloc not tuned ({exc})"
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    settings = (
        (_M_ARENA_MAX, ARENA_MAX),
        (_M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES),
        (_M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES),
    )
    if not all(mallopt(param, value) == 1 for param, value in settings):
        return "malloc not tuned (mallopt refused a setting)"
    return (
        f"malloc tuned (arenas <= {ARENA_MAX}, mmap >= {MMAP_THRESHOLD_BYTES // 1024} kB, "
        f"trim > {TRIM_THRESHOLD_BYTES // 1024} kB)"
    )


def lock_memory() -> str:
    """``mlockall(MCL_CURRENT | MCL_FUTURE | MCL_ONFAULT)``: every page of this process stays
    in RAM once touched, so that a reclaim of the page cache (``drop_caches``) cannot make
    the tick thread fault its code back in from disk (stalls of tens of ms were seen). With
    ONFAULT nothing is faulted in up front (thread stacks keep their small RSS); the Rust
    extension's pages are then faulted in and locked by :func:`prefault_code`."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        rc = libc.mlockall(_MCL_CURRENT | _MCL_FUTURE | _MCL_ONFAULT)
    except (OSError, AttributeError) as exc:
        return f"memory not locked ({exc})"
    if rc != 0:
        return f"memory not locked ({os.strerror(ctypes.get_errno())})"
    return f"memory locked, {prefault_code()}"


def _mappings_of(path: Path) -> list[tuple[int, int, bool]]:
    """(start, length, writable) of every mapping of the file ``path`` in this process."""
    target = os.path.realpath(path)
    out = []
    with open("/proc/self/maps") as maps:
        for line in maps:
            fields = line.split(maxsplit=5)
            if len(fields) == 6 and fields[5].strip() == target:
                lo, hi = (int(x, 16) for x in fields[0].split("-"))
                out.append((lo, hi - lo, fields[1][1] == "w"))
    return out


def prefault_code(path: Path | None = None) -> str:
    """Fault in every mapped page of the shared object ``path`` (default: the Rust extension,
    ``mca_server._core``) with ``madvise(MADV_POPULATE_READ)``, its writable data (statics)
    with ``MADV_POPULATE_WRITE`` (the copy-on-write fault of a first store happens now);
    under ``mlockall`` the pages are then locked. Returns what was done in a few words;
    never raises."""
    try:
        if path is None:
            path = Path(native_core().__file__ or "")  # the extension the tick thread runs
        spans = _mappings_of(path)
        libc = ctypes.CDLL(None, use_errno=True)
        madvise = libc.madvise
    except (OSError, AttributeError, McaError) as exc:
        return f"code not pre-faulted ({exc})"
    madvise.argtypes = [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_int]
    done = 0
    for start, length, writable in spans:
        advice = _MADV_POPULATE_WRITE if writable else _MADV_POPULATE_READ
        if madvise(start, length, advice) != 0:
            return f"code not pre-faulted ({os.strerror(ctypes.get_errno())})"
        done += length
    if not done:
        return f"code not pre-faulted ({path.name} is not mapped)"
    return f"{done / 2**20:.1f} MiB of code pre-faulted"
