"""Helper processes of a build die with the process that forked them.

``mca build`` forks a facet helper and verification workers; killed with SIGTERM or SIGKILL,
the build cannot tell them to stop, and a helper blocked on its pipe would wait forever.
Each forked process therefore calls ``die_with_parent`` first: on Linux the kernel sends it
SIGKILL when the forking thread ends (``prctl(PR_SET_PDEATHSIG)``); the helpers are forked
by the build's main thread, so that is when the build ends.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal

#: ``PR_SET_PDEATHSIG`` of <linux/prctl.h>.
PR_SET_PDEATHSIG = 1


def die_with_parent(parent_pid: int) -> None:
    """In a forked child of ``parent_pid``: be killed when the parent ends; exit at once if
    it ended already (between the fork and this call). Elsewhere than Linux: nothing."""
    with contextlib.suppress(OSError, AttributeError):
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
    if os.getppid() != parent_pid:
        os._exit(1)
