"""Why a send was late (drivers/base.py LateCauses, drivers/realtime.py ThreadClock): the send
thread's own scheduler accounting against independent clocks, and real late cycles of each cause
made on purpose: another thread holding the interpreter lock (lock), a real-time spinner
process on the send thread's CPU (run queue)."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from drivers.base import LateCauses, SendStats, StopReason
from bench.stream import start_fake_robot
from cell.robot import load_cell_robot
from drivers.jaka import JakaConfig, JakaDriver
from drivers.realtime import ThreadClock, set_thread_realtime
from drivers.streamer import Streamer
from test_driver_conformance import motion

MODEL = "jaka-zu7"


def _on_thread(fn):  # type: ignore[no-untyped-def]
    out: list[object] = []
    worker = threading.Thread(target=lambda: out.append(fn()))
    worker.start()
    worker.join()
    return out[0]


def test_the_thread_clock_agrees_with_the_threads_cpu_clock() -> None:
    def measure() -> tuple[float, float, float, float, float]:
        clock = ThreadClock()
        try:
            a, cpu_a, wall_a = clock.read(), time.thread_time(), time.monotonic()
            while time.thread_time() - cpu_a < 0.05:  # on a CPU for 50 ms (longer on a busy machine)
                pass
            b, cpu_b, wall_b = clock.read(), time.thread_time(), time.monotonic()
            # the stimulus, not a wait: 50 ms blocked off the CPU, over which the clock is read
            time.sleep(0.05)
            c, cpu_c = clock.read(), time.thread_time()
        finally:
            clock.close()
        assert a is not None and b is not None and c is not None
        assert c[2] > b[2]  # woken from the sleep: put on a CPU again
        return b[0] - a[0], cpu_b - cpu_a, c[0] - b[0], cpu_c - cpu_b, b[1] - a[1], wall_b - wall_a

    spun, spun_reference, slept, slept_reference, queued, wall = _on_thread(measure)
    assert spun == pytest.approx(spun_reference, abs=0.005)
    # blocked, the thread was (almost) never on a CPU, by its own CPU clock as by the schedstat's
    assert slept == pytest.approx(slept_reference, abs=0.005) and slept < 0.01
    # while spinning, the thread was on a CPU or waiting for one: the two add up to the wall time
    # (less any time its virtual CPU was stopped by the host)
    assert 0.0 <= queued <= wall - spun + 0.005


def test_the_causes_are_counted_from_each_late_cycles_accounting() -> None:
    threshold = 0.004
    lateness = np.array([0.0, 0.005, 0.006, 0.010, 0.0, 0.020, 0.008])
    # (on CPU s, waiting for one s, times put on a CPU) over each cycle
    clock = np.array([[1e-4, 0.0, 1], [1e-4, 0.003, 2], [0.004, 1e-4, 1], [2e-4, 3e-4, 4], [0.0, 0.002, 1],
                      [0.011, 0.009, 1], [1e-4, 1e-4, 2]])
    stats = SendStats.from_times(np.arange(7) * 0.008, lateness, threshold, clock)
    # 5 ms late, 3 ms queued: run queue; 6 ms late, 4 ms on CPU: on CPU; 10 ms late with neither,
    # woken 4 times: lock; 20 ms late, 9 ms queued (< 10) and 11 ms on CPU: on CPU; 8 ms late,
    # neither, woken twice: wake
    assert stats.late_cycles == 5
    assert stats.late_causes == LateCauses(run_queue=1, on_cpu=2, lock=1, wake=1, run_queue_max_s=0.009)
    assert SendStats.from_times(np.arange(7) * 0.008, lateness, threshold).late_causes is None


@pytest.fixture
def ready(tmp_path: Path) -> Iterator[tuple[np.ndarray, JakaDriver]]:
    """The driver in this process, connected to ``tracecell fake-robot`` in its own (so that a
    thread holding this interpreter's lock does not stop the arm's status stream too)."""
    robot, limits = load_cell_robot(MODEL)
    proc, command_port, status_port = start_fake_robot(MODEL, tmp_path / "arm.log", None)
    driver = JakaDriver(limits, JakaConfig(command_port=command_port, status_port=status_port))
    try:
        driver.connect()
        driver.prepare()
        yield robot.home_q, driver
    finally:
        driver.disconnect()
        proc.terminate()
        proc.wait(30)


def test_a_thread_holding_the_interpreter_lock_makes_late_cycles_spent_waiting_for_it(ready: tuple[np.ndarray, JakaDriver]) -> None:
    home, driver = ready
    started = threading.Event()

    def hold_the_lock() -> None:
        started.set()
        sum(range(3_000_000))  # one C call: the lock is not let go for its ~30 ms

    def on_progress(progress: object) -> None:
        if not started.is_set() and getattr(progress, "sent_index", 0) >= 50:
            threading.Thread(target=hold_the_lock, daemon=True).start()

    result = driver.stream(motion(150, start=home), on_progress=on_progress)
    assert result.reason is StopReason.COMPLETED and started.is_set()
    causes = result.stats.late_causes
    assert causes is not None and result.stats.late_cycles >= 1
    assert causes.lock >= 1, causes  # the send thread slept on the lock, on no run queue
    assert causes.run_queue + causes.on_cpu + causes.lock + causes.wake == result.stats.late_cycles


def fifo_allowed() -> bool:
    """Whether this machine lets a thread of ours run under SCHED_FIFO (tried on a thread of its own)."""
    return bool(_on_thread(lambda: set_thread_realtime(1)))


def test_a_real_time_process_on_the_send_threads_cpu_makes_late_cycles_spent_on_the_run_queue(
    ready: tuple[np.ndarray, JakaDriver],
) -> None:
    assert fifo_allowed(), "SCHED_FIFO refused: the suite runs as root or with CAP_SYS_NICE (as the README's command in CI)"
    home, driver = ready
    cpu = min(os.sched_getaffinity(0))
    spinner: list[subprocess.Popen[bytes]] = []
    # the spinner: 60 ms busy under SCHED_FIFO 90 on the CPU the send thread is pinned to
    code = ("import os, time; os.sched_setaffinity(0, {%d}); os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(90));"
            "end = time.monotonic() + 0.06\nwhile time.monotonic() < end: pass" % cpu)

    def on_progress(progress: object) -> None:
        if not spinner and getattr(progress, "sent_index", 0) >= 50:
            os.sched_setaffinity(driver_thread[0], {cpu})
            spinner.append(subprocess.Popen([sys.executable, "-c", code]))

    driver_thread: list[int] = []  # the send thread's id, to pin it to the spinner's CPU
    streamer_run = Streamer._run

    def record_thread(self: Streamer, *args: object) -> object:
        driver_thread.append(threading.get_native_id())
        return streamer_run(self, *args)  # type: ignore[arg-type]

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(Streamer, "_run", record_thread)
        try:
            result = driver.stream(motion(150, start=home), on_progress=on_progress)
        finally:
            for proc in spinner:
                proc.wait(10)
    assert result.reason is StopReason.COMPLETED and spinner and spinner[0].returncode == 0
    causes = result.stats.late_causes
    assert causes is not None and causes.run_queue >= 1, (result.stats.late_cycles, causes)
    assert causes.run_queue_max_s >= 0.02, causes
