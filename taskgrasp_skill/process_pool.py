"""Worker processes that die with their parent and a pool that stops at once: what Ctrl-C needs of a long job."""

from __future__ import annotations

import ctypes
import os
import signal
from concurrent.futures import ProcessPoolExecutor


def die_with_parent(parent: int) -> None:
    """Pool worker start: die with the parent (a killed job leaves no orphans writing files), ignore Ctrl-C."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGKILL))  # PR_SET_PDEATHSIG (Linux); elsewhere the pool's pipes end it
    except (OSError, AttributeError):
        pass
    if os.getppid() != parent:  # the parent died before prctl took effect
        os._exit(1)
    # Ctrl-C reaches the whole process group: the parent stops the pool, a worker must not die on its own
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def stop_pool(pool: ProcessPoolExecutor) -> None:
    """Terminate the workers at once (a file in flight is never half-written); the pool then fails its futures."""
    # cancelling the futures here too would race the pool's own thread, which fails them when a worker dies
    if hasattr(pool, "terminate_workers"):  # Python 3.14+
        pool.terminate_workers()
        return
    procs = list((getattr(pool, "_processes", None) or {}).values())  # before 3.14 the only handle on them
    for proc in procs:
        if proc.is_alive():
            proc.terminate()
    for proc in procs:
        proc.join(timeout=5)
