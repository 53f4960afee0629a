"""Real-time scheduling of driver threads (Linux SCHED_FIFO)."""

from __future__ import annotations

import logging
import os

log = logging.getLogger(__name__)


def set_thread_realtime(priority: int | None) -> None:
    """Put the calling thread under SCHED_FIFO at ``priority`` (1-99); None leaves it alone.

    Needs CAP_SYS_NICE (or an rtprio limit); without it a warning is logged and the thread keeps
    normal scheduling.
    """
    if priority is None:
        return
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (AttributeError, OSError) as exc:
        log.warning("cannot give thread real-time priority %d: %s", priority, exc)
