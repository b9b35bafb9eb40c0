"""Child processes that must not outlive their parent (Linux).

``subprocess.Popen(..., preexec_fn=die_with_parent)`` makes the kernel SIGKILL the child when
the process that started it dies, however it dies (a SIGKILLed launcher or service included),
so a helper such as Rerun's gRPC proxy never lingers on a port after its service.
"""

from __future__ import annotations

import ctypes
import os
import signal

PR_SET_PDEATHSIG = 1


def die_with_parent(nice: int = 0) -> None:
    """Runs in the child between fork and exec: parent-death signal, then ``nice`` (0-19)."""
    libc = ctypes.CDLL("libc.so.6", use_errno=True)
    libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    if nice:
        os.nice(nice)
