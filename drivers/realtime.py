"""Timing aids for the stream: Linux SCHED_FIFO threads, locked memory, the garbage collector held off while streaming."""

from __future__ import annotations

import contextlib
import ctypes
import gc
import logging
import os
import resource
import threading
from collections.abc import Iterator
from pathlib import Path

log = logging.getLogger(__name__)

_refused = threading.Event()  # SCHED_FIFO was refused once: later refusals are logged at debug


def set_thread_realtime(priority: int | None) -> bool:
    """Put the calling thread under SCHED_FIFO at ``priority`` (1-99); None leaves it alone.

    Needs root, CAP_SYS_NICE or an rtprio limit; without it the thread keeps normal scheduling
    and the first refusal in the process is logged as a warning. Returns True if the thread now
    runs under SCHED_FIFO.
    """
    if priority is None:
        return False
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (AttributeError, OSError) as exc:
        level = logging.DEBUG if _refused.is_set() else logging.WARNING
        _refused.set()
        log.log(level, "cannot give thread real-time priority %d (normal scheduling kept): %s", priority, exc)
        return False
    return True


@contextlib.contextmanager
def frozen_gc() -> Iterator[None]:
    """Hold the cyclic garbage collector off for the duration (a stream), then restore it.

    A full collection holds the GIL for milliseconds (~8 ms in the bench process, more in a big
    one), so a streaming thread that wakes during it sends late. Here every tracked object is
    moved to the permanent generation (``gc.freeze``) and collection is disabled; afterwards the
    objects are unfrozen and the collector re-enabled if it was. Cost: cyclic garbage made during
    the stream is only collected after it (reference counting still frees everything else).
    """
    was_enabled = gc.isenabled()
    gc.disable()
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()
        if was_enabled:
            gc.enable()


_MCL_CURRENT, _MCL_FUTURE = 1, 2
_CAP_IPC_LOCK = 14


def _may_lock_unbounded() -> bool:
    """Locking every future page can never hit a limit: RLIMIT_MEMLOCK unlimited, or CAP_IPC_LOCK."""
    if resource.getrlimit(resource.RLIMIT_MEMLOCK)[0] == resource.RLIM_INFINITY:
        return True
    try:
        status = Path("/proc/self/status").read_text()
    except OSError:
        return False
    caps = next((line.split()[1] for line in status.splitlines() if line.startswith("CapEff:")), "0")
    return bool(int(caps, 16) >> _CAP_IPC_LOCK & 1)


def lock_memory() -> str:
    """Lock the process's memory in RAM (``mlockall``), so no page of the stream is ever paged out.

    Future pages too (``MCL_FUTURE``) only where that can never fail a later allocation
    (RLIMIT_MEMLOCK unlimited, or CAP_IPC_LOCK: e.g. systemd's ``LimitMEMLOCK=infinity``); else the
    current pages only, if they fit the limit. Returns ``"all"``, ``"current"`` or ``"none"``
    (refused or not Linux: logged once as a warning, the process goes on unlocked).
    """
    future = _may_lock_unbounded()
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        failed = libc.mlockall(_MCL_CURRENT | (_MCL_FUTURE if future else 0)) != 0
        error = os.strerror(ctypes.get_errno()) if failed else ""
    except (AttributeError, OSError) as exc:
        failed, error = True, str(exc)
    if failed:
        log.warning("cannot lock the stream process's memory (mlockall: %s); it may be paged out", error)
        return "none"
    return "all" if future else "current"
