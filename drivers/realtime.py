"""Timing aids for the stream: Linux SCHED_FIFO threads, locked memory, the garbage collector held off while streaming."""

from __future__ import annotations

import contextlib
import ctypes
import gc
import logging
import os
import resource
import sys
import threading
from collections.abc import Iterator
from pathlib import Path

log = logging.getLogger(__name__)

_refused = threading.Event()  # SCHED_FIFO was refused once: later refusals are logged at debug

GIL_SWITCH_INTERVAL_S = 0.0005
"""The interpreter's switch interval in the stream process, s (Python's default is 5 ms).

A thread that wants the interpreter lock while another runs Python code waits this long before
asking it to let go: with the default, the send thread waking behind any busy thread of its
process could be 5 ms late, above the 4 ms late-cycle threshold."""


def helper_priority(priority: int | None) -> int | None:
    """SCHED_FIFO priority of the threads that serve a stream (reply and status readers, the
    stream process's other threads): one below the send thread's ``priority``, so that a send
    thread woken on a CPU where one of them runs preempts it at once (threads of equal FIFO
    priority do not preempt each other), while ordinary load still never preempts them."""
    return None if priority is None else max(1, priority - 1)


def describe_scheduling() -> str:
    """The calling thread's scheduling as one line: policy and priority, CPUs it may run on,
    the interpreter's switch interval (what the stream process got, for its log)."""
    try:
        policy = os.sched_getscheduler(0)
        name = {os.SCHED_FIFO: "SCHED_FIFO", os.SCHED_RR: "SCHED_RR"}.get(policy, "normal")
        priority = f" {os.sched_getparam(0).sched_priority}" if name != "normal" else ""
        cpus = ",".join(str(c) for c in sorted(os.sched_getaffinity(0)))
    except (AttributeError, OSError) as exc:  # not Linux
        return f"unknown ({exc})"
    return f"{name}{priority} on CPUs {cpus}, switch interval {sys.getswitchinterval() * 1e3:.1f} ms"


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


def thread_policies(pid: int) -> dict[str, int]:
    """How many threads of process ``pid`` run under each scheduling policy, e.g.
    ``{"SCHED_FIFO 49": 4, "SCHED_FIFO 50": 1}`` (read from ``/proc``: Linux only)."""
    names = {0: "normal", 1: "SCHED_FIFO", 2: "SCHED_RR", 3: "batch", 5: "idle"}
    out: dict[str, int] = {}
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            fields = task.joinpath("stat").read_text().rsplit(")", 1)[1].split()
        except OSError:  # the thread ended meanwhile
            continue
        # after the name: field 3 is the state; rt_priority and policy are fields 40 and 41
        priority, policy = int(fields[37]), int(fields[38])
        label = names.get(policy, str(policy)) + (f" {priority}" if policy in (1, 2) else "")
        out[label] = out.get(label, 0) + 1
    return out


class ThreadClock:
    """The calling thread's own scheduler accounting (``/proc/thread-self/schedstat``, Linux):
    time it spent on a CPU and time it waited, runnable, for one (cumulative, s), and how many
    times it was put on a CPU (each wake-up is one).

    Open it on the thread to watch (the file names the thread that opens it); one
    :meth:`read` costs a few microseconds. Where the file is missing every read is None.
    """

    def __init__(self) -> None:
        try:
            self._fd: int | None = os.open("/proc/thread-self/schedstat", os.O_RDONLY)
        except OSError:
            self._fd = None

    def read(self) -> tuple[float, float, int] | None:
        """``(on_cpu_s, run_queue_s, runs)`` so far, or None if unavailable."""
        if self._fd is None:
            return None
        try:
            on_cpu_ns, waited_ns, runs = os.pread(self._fd, 96, 0).split()
        except (OSError, ValueError):
            return None
        return int(on_cpu_ns) * 1e-9, int(waited_ns) * 1e-9, int(runs)

    def close(self) -> None:
        """Close the file (idempotent)."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None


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
