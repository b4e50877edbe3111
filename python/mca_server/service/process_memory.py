"""Process-wide settings of the server: a flat heap, pages that stay in RAM, real-time threads.

- :func:`tune_malloc` (always, first thing at server start): glibc's malloc otherwise gives
  each thread its own arena (zenoh's runtime threads, the recorder, the I/O threads) and
  raises its mmap threshold every time a large block is freed, so that the MCAP chunk
  buffers and zenoh's batches end up carved from the arenas, whose resident size then
  creeps up by fragmentation for minutes. With at most two arenas and fixed mmap/trim
  thresholds, large blocks are mapped and unmapped on their own and the heap stays flat
  (docs/service.md has the figures).
- :func:`lock_memory` (with ``engine.realtime_priority > 0``): ``mlockall`` so that no page
  of the process is reclaimed and faulted back in under the tick thread.
(SCHED_FIFO for the data-plane threads is set by the Rust data plane, ``_core.Link``.)

Both report their outcome as a short string and never raise.
"""

from __future__ import annotations

import ctypes
import os

# <malloc.h> (glibc)
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD, _M_ARENA_MAX = -1, -3, -8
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
    ONFAULT nothing is faulted in up front (thread stacks keep their small RSS)."""
    mcl_current, mcl_future, mcl_onfault = 1, 2, 4  # <sys/mman.h> on Linux
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        rc = libc.mlockall(mcl_current | mcl_future | mcl_onfault)
    except (OSError, AttributeError) as exc:
        return f"memory not locked ({exc})"
    if rc != 0:
        return f"memory not locked ({os.strerror(ctypes.get_errno())})"
    return "memory locked"
