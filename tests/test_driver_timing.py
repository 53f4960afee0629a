"""Timing of the send loop: the periodic clock's absolute deadlines, SCHED_FIFO with its fallback, the
garbage collector held off while streaming."""

from __future__ import annotations

import gc
import os
import threading

import pytest

from drivers import clock as clock_module
from drivers.clock import PeriodicClock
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


class _FakeTime:
    """A monotonic clock that moves only when slept on, by the time asked (s)."""

    def __init__(self) -> None:
        self.now = 100.0
        self.sleeps: list[float] = []

    def monotonic(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        self.sleeps.append(seconds)
        self.now += seconds


def test_clock_sleeps_to_each_deadline_and_keeps_the_grid_when_late(monkeypatch: pytest.MonkeyPatch) -> None:
    fake = _FakeTime()
    monkeypatch.setattr(clock_module.time, "monotonic", fake.monotonic)
    monkeypatch.setattr(clock_module.time, "sleep", fake.sleep)
    clock = PeriodicClock(0.008, start_s=100.008)
    assert clock.wait() == pytest.approx(100.008)
    assert fake.sleeps == [pytest.approx(0.008)]
    assert clock.next_deadline == pytest.approx(100.016)
    fake.now = 100.030  # late: the next two deadlines have passed, so no sleep and no re-anchoring
    assert [clock.wait(), clock.wait()] == [pytest.approx(100.016), pytest.approx(100.024)]
    assert clock.wait() == pytest.approx(100.032)
    assert fake.sleeps == [pytest.approx(0.008), pytest.approx(0.002)]


def test_clock_refuses_a_non_positive_period() -> None:
    with pytest.raises(ValueError):
        PeriodicClock(0.0)
