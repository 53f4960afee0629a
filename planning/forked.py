"""Work on the second core: one forked child computing a function, its result (or exception)
coming back pickled through a pipe.

``os.fork`` itself, not ``multiprocessing``: the daemon's planner runs in a daemonic process,
which multiprocessing does not let have children. A fork is only made where it is safe (this
process runs a single thread: a fork copies locks other threads may hold) and useful (the process
may run on two CPUs). Users: the trajectory stage's second half (:mod:`planning.trajectory.contour_batch`)
and the ordering stage's random baseline (:mod:`planning.pipeline`).
"""

from __future__ import annotations

import ctypes
import logging
import os
import pickle
import signal
import threading
from collections.abc import Callable
from typing import Any, Generic, TypeVar

log = logging.getLogger(__name__)


def can_fork() -> bool:
    """Whether a forked worker is safe here: ``os.fork`` exists and this process runs a single
    thread (a fork copies locks other threads may hold)."""
    return hasattr(os, "fork") and threading.active_count() == 1


def second_core() -> bool:
    """Whether forking a worker is safe (:func:`can_fork`) and can run beside this process: it
    may use two CPUs or more."""
    return can_fork() and len(os.sched_getaffinity(0)) >= 2


class ForkedWorkerError(RuntimeError):
    """The forked worker failed in a way that is not a planning error (it died, or raised
    something that cannot cross the process boundary)."""


T = TypeVar("T")
_PR_SET_PDEATHSIG = 1


def _die_with_parent() -> None:
    """Ask Linux to kill this (forked) process when its parent dies, e.g. when the daemon
    terminates a planner whose job was cancelled; elsewhere the child simply finishes first."""
    try:
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
    except (OSError, AttributeError):
        log.debug("no prctl here: a forked worker outlives a killed parent until it finishes")


class Forked(Generic[T]):
    """One forked child computing ``fn(*args)`` from the moment it is made; the pickled result
    (or exception) comes back through a pipe (:meth:`result`)."""

    def __init__(self, fn: Callable[..., T], *args: Any) -> None:
        self._read, write = os.pipe()
        self.pid = os.fork()
        if self.pid == 0:  # the child: compute, send, leave without running the parent's exit code
            os.close(self._read)
            try:
                _die_with_parent()
                try:
                    payload = pickle.dumps((True, fn(*args)))
                except BaseException as exc:  # noqa: BLE001 (everything goes back to the parent)
                    try:
                        payload = pickle.dumps((False, exc))
                    except Exception:  # noqa: BLE001
                        payload = pickle.dumps((False, ForkedWorkerError(f"{type(exc).__name__}: {exc}")))
                with os.fdopen(write, "wb") as pipe:
                    pipe.write(payload)
            finally:
                os._exit(0)
        os.close(write)

    def result(self) -> T:
        """Wait for the child; its return value, or its exception raised here."""
        try:
            with os.fdopen(self._read, "rb") as pipe:
                payload = pipe.read()
        finally:
            os.waitpid(self.pid, 0)
        if not payload:
            raise ForkedWorkerError("the forked worker died without a result")
        ok, value = pickle.loads(payload)
        if not ok:
            raise value
        return value

    def abandon(self) -> None:
        """Kill the child and reap it (the caller failed first)."""
        os.kill(self.pid, signal.SIGKILL)
        os.close(self._read)
        os.waitpid(self.pid, 0)
