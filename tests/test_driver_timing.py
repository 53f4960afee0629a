"""Timing aids of the send loop: SCHED_FIFO with its fallback, the garbage collector held off while streaming."""

from __future__ import annotations

import gc
import os
import threading

import pytest

from drivers.realtime import frozen_gc, set_thread_realtime


def test_frozen_gc_holds_the_collector_off_and_restores_it() -> None:
    assert gc.isenabled()
    with frozen_gc():
        assert not gc.isenabled()
        assert gc.get_freeze_count() > 0
    assert gc.isenabled()
    assert gc.get_freeze_count() == 0


def test_frozen_gc_restores_after_an_error_and_keeps_a_disabled_collector_disabled() -> None:
    with pytest.raises(RuntimeError), frozen_gc():
        raise RuntimeError("stream failed")
    assert gc.isenabled() and gc.get_freeze_count() == 0
    gc.disable()
    try:
        with frozen_gc():
            pass
        assert not gc.isenabled()
    finally:
        gc.enable()


def test_realtime_priority_is_applied_to_the_calling_thread_or_refused_cleanly() -> None:
    outcome: list[tuple[bool, int]] = []

    def body() -> None:
        applied = set_thread_realtime(10)
        outcome.append((applied, os.sched_getscheduler(0)))

    thread = threading.Thread(target=body)
    thread.start()
    thread.join()
    applied, policy = outcome[0]
    assert set_thread_realtime(None) is False
    assert policy == (os.SCHED_FIFO if applied else os.SCHED_OTHER)
    assert os.sched_getscheduler(0) == os.SCHED_OTHER  # only the calling thread changed
