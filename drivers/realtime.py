"""Timing aids for driver threads: Linux SCHED_FIFO, and the garbage collector held off while streaming."""

from __future__ import annotations

import contextlib
import gc
import logging
import os
import threading
from collections.abc import Iterator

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
