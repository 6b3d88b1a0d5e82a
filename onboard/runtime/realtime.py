"""Process set-up for a steady loop: one BLAS thread, memory locked, SCHED_FIFO.

Each was measured to matter with three agents at 250 Hz on two cores
(docs/performance.md, "Agent loop"):

- **BLAS threads.** numpy's OpenBLAS starts a worker thread at import. For
  the controller's small matrices it only adds a hand-over: the loop thread
  waits (on the CPU) for a worker that runs at normal priority and is
  preempted by the other agents' realtime loops, so a 0.3 ms control step
  took 2-4 ms. One thread: :func:`limit_blas_threads`.
- **Memory.** The kernel pages out memory that has not been touched for a
  while (here DAMON's ``pageout``; on a Raspberry Pi, memory pressure), and
  code pages come back from disk with a major fault of 5-12 ms in the middle
  of a tick. :func:`lock_memory` locks what is resident and, on fault,
  whatever is touched later (``MCL_ONFAULT``: no 500 MB of mapped but unused
  libraries pulled into RAM).
- **Scheduling.** :func:`set_realtime`: SCHED_FIFO for the loop thread (and
  the zenoh threads started after it).

All three degrade to a warning where refused (no root, a finite
RLIMIT_MEMLOCK, a kernel without the flag): the agent runs, less steadily.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import logging
import os
import resource

__all__ = ["set_realtime", "lock_memory", "memlock_refusal", "limit_blas_threads"]

log = logging.getLogger("fpr.agent")

MCL_CURRENT, MCL_FUTURE, MCL_ONFAULT = 1, 2, 4  # <sys/mman.h> (Linux)


def set_realtime(priority: int) -> bool:
    """Give the calling (loop) thread SCHED_FIFO ``priority``; False if refused."""
    if priority <= 0:
        return False
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (PermissionError, OSError, AttributeError) as exc:
        log.warning("realtime priority %d refused (%s): running with normal scheduling", priority, exc)
        return False
    log.info("loop thread runs SCHED_FIFO priority %d", priority)
    return True


def memlock_refusal(soft_limit: int, euid: int) -> str | None:
    """Why memory must not be locked, or None.

    With ``MCL_FUTURE``, an allocation that would pass RLIMIT_MEMLOCK fails
    (MemoryError in the loop) instead of being refused once at start-up, so
    lock only when the limit cannot be reached: root, or no limit (systemd
    ``LimitMEMLOCK=infinity``).
    """
    if euid == 0 or soft_limit == resource.RLIM_INFINITY:
        return None
    return (f"RLIMIT_MEMLOCK is {soft_limit} bytes: not locking (a locked agent would fail to allocate "
            "past it); run as root or with LimitMEMLOCK=infinity")


def lock_memory() -> bool:
    """``mlockall(MCL_CURRENT | MCL_FUTURE | MCL_ONFAULT)``; False (warned) if refused."""
    why = memlock_refusal(resource.getrlimit(resource.RLIMIT_MEMLOCK)[0], os.geteuid())
    if why is not None:
        log.warning("memory lock refused: %s", why)
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or None, use_errno=True)
        if libc.mlockall(MCL_CURRENT | MCL_FUTURE | MCL_ONFAULT) != 0:
            raise OSError(ctypes.get_errno(), os.strerror(ctypes.get_errno()))
    except (OSError, AttributeError) as exc:
        log.warning("memory lock refused (%s): pages may be swapped out under the loop", exc)
        return False
    log.info("memory locked (mlockall, on fault)")
    return True


def limit_blas_threads(n: int = 1) -> int:
    """Limit numpy's BLAS/OpenMP pools to ``n`` threads; returns the pools changed."""
    from threadpoolctl import threadpool_info, threadpool_limits

    pools = [p for p in threadpool_info() if p.get("num_threads", 1) != n]
    threadpool_limits(limits=n)
    if pools:
        log.info("BLAS/OpenMP thread pools limited to %d thread(s): %s", n,
                 ", ".join(f"{p['internal_api']} ({p['num_threads']})" for p in pools))
    return len(pools)
