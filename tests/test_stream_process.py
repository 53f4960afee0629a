"""The stream process (drivers/stream_process.py, drivers/stream_host.py) against the simulated arm
over real sockets: a real child process, real pipes. The daemon-level faults (killed, crashed,
hung, daemon gone) are in tests/test_faults_stream.py."""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from bench.stream import start_fake_robot
from cell.robot import load_cell_robot
from drivers.base import StopReason, StreamProgress
from drivers.errors import CommandTimeoutError, DriverError, LimitViolationError, NotReadyError
from drivers.jaka import JakaConfig
from drivers.jaka.protocol import wire_rad
from drivers.realtime import GIL_SWITCH_INTERVAL_S, thread_policies
from drivers.sim import SimulatedArm
from drivers.stream_host import ReportWriter
from drivers.stream_messages import FrameReader, ProgressReport, WireError
from drivers.stream_process import ProcessDriver, describe_exit
from support_daemon import process_gone
from support_wait import until
from test_driver_conformance import HOME, LIMITS, motion
from test_late_causes import fifo_allowed


@pytest.fixture
def arm() -> Iterator[SimulatedArm]:
    sim = SimulatedArm(LIMITS, initial_joints_rad=HOME, record=True).start()
    yield sim
    sim.close()


@pytest.fixture
def driver(arm: SimulatedArm) -> Iterator[ProcessDriver]:
    d = ProcessDriver(LIMITS, JakaConfig(command_port=arm.command_port, status_port=arm.status_port))
    d.connect()
    d.prepare()
    yield d
    pid = d.pid
    d.close()
    assert pid is not None and process_gone(pid, within_s=0.0)  # close() reaps it


def test_streams_exactly_the_array_and_reports_progress_and_state(driver: ProcessDriver, arm: SimulatedArm) -> None:
    q = motion(300)
    seen: list[StreamProgress] = []
    caller = threading.current_thread()
    threads: set[threading.Thread] = set()

    def on_progress(p: StreamProgress) -> None:
        seen.append(p)
        threads.add(threading.current_thread())

    result = driver.stream(q, on_progress=on_progress)
    assert result.reason is StopReason.COMPLETED and result.error is None
    assert result.sent == 300 and result.last_accepted_index == 299
    np.testing.assert_allclose(arm.recorded_joints_rad(), wire_rad(q), atol=0)
    assert seen and seen[-1].sent_index == 299
    assert [p.sent_index for p in seen] == sorted(p.sent_index for p in seen)
    assert threads == {caller}  # progress is handed over on the streaming caller's thread
    assert result.stats.sent == 300 and result.stats.interval_p50_s == pytest.approx(0.008, abs=0.002)
    ended = time.monotonic()
    until(lambda: driver.state.received_at > ended, 2.0,  # the next status packet, forwarded by the stream process
          "a state reported after the stream", poll_s=0.005)
    assert driver.state.commanded_joints_rad is not None
    np.testing.assert_allclose(driver.state.commanded_joints_rad, wire_rad(q[-1]), atol=1e-7)
    assert driver.memory_lock in {"all", "current", "none"}


def test_cancel_decelerates_to_rest(driver: ProcessDriver, arm: SimulatedArm) -> None:
    cancel = threading.Event()

    def on_progress(p: StreamProgress) -> None:
        if p.sent_index >= 100:
            cancel.set()

    result = driver.stream(motion(1000), on_progress=on_progress, cancel=cancel)
    assert result.reason is StopReason.CANCELLED
    assert 100 <= result.sent < 1000 and result.decel_sent > 0
    recorded = arm.recorded_joints_rad()
    assert len(recorded) == result.sent + result.decel_sent
    last_step = np.abs(recorded[-1] - recorded[-2]).max() / 0.008
    assert last_step < 0.01  # at rest at the end: rad/s


def test_the_pre_send_check_runs_in_the_stream_process(driver: ProcessDriver, arm: SimulatedArm) -> None:
    q = motion(100)
    q[40, 2] = LIMITS.q_max[2] + 0.1
    result = driver.stream(q)
    assert result.reason is StopReason.LIMIT_VIOLATION
    assert isinstance(result.error, LimitViolationError)
    assert result.violation is not None and result.violation.index == 40 and result.violation.joint == 2
    assert result.error.violation == result.violation  # rebuilt with its attributes
    assert len(arm.recorded_joints_rad()) == 40  # the bad setpoint and everything after: never sent


def test_arrays_only_and_connected_only(arm: SimulatedArm) -> None:
    d = ProcessDriver(LIMITS, JakaConfig(command_port=arm.command_port, status_port=arm.status_port))
    try:
        with pytest.raises(NotReadyError):
            d.stream(motion(10))
        d.connect()
        with pytest.raises(ValueError, match="array"):
            d.stream(iter(motion(10)))
        with pytest.raises(ValueError, match="shape"):
            d.stream(np.zeros((10, 5)))
        with pytest.raises(NotReadyError, match="servo"):  # not prepared: refused in the stream process
            d.stream(motion(10))
        assert arm.accepted_setpoints == 0
    finally:
        d.close()


def test_a_refused_connect_comes_back_as_the_drivers_error() -> None:
    d = ProcessDriver(LIMITS, JakaConfig(command_port=1, status_port=1, connect_timeout_s=0.2))
    try:
        with pytest.raises(DriverError, match="cannot connect"):
            d.connect()
        assert d.pid is not None  # the process stays up for the next attempt
    finally:
        d.close()


def test_reports_never_wait_for_a_reader() -> None:
    read_end, write_end = os.pipe()
    writer = ReportWriter(write_end, deliver_timeout_s=0.05)
    try:
        report = ProgressReport(1, StreamProgress(10, 9, 0, False))
        written = 0
        started = time.monotonic()
        while writer.offer(report):  # nobody reads: the pipe fills up, then offers are dropped
            written += 1
        assert written > 0 and writer.dropped == 1
        assert not writer.deliver(report)  # a reply waits for room, but only so long
        assert time.monotonic() - started < 5.0
        frames = FrameReader(read_end)
        assert all(frames.read() == report for _ in range(written))  # whole frames, none torn
    finally:
        os.close(read_end)
        os.close(write_end)


def test_errors_cross_as_themselves() -> None:
    error = WireError.of(CommandTimeoutError("servo_j", 0.5)).rebuild()
    assert isinstance(error, CommandTimeoutError)
    assert str(error) == "no reply to 'servo_j' within 0.500 s"
    assert error.cmd_name == "servo_j" and error.timeout_s == 0.5
    other = WireError.of(KeyError("x")).rebuild()
    assert type(other) is DriverError and "KeyError" in str(other)


def test_describe_exit() -> None:
    assert describe_exit(-9) == "killed by signal SIGKILL"
    assert describe_exit(-11) == "killed by signal SIGSEGV"
    assert describe_exit(1) == "exit code 1"


def test_a_caller_holding_the_interpreter_for_a_second_delays_no_setpoint(tmp_path: Path) -> None:
    """What the daemon does (a huge reply, a garbage collection) cannot hold the send loop: the
    arm (``tracecell fake-robot``, its own process, recording arrivals) keeps getting setpoints
    while the streaming caller holds this interpreter's lock for a whole second."""
    record = tmp_path / "arm.npz"
    robot, command_port, status_port = start_fake_robot("jaka-zu7", tmp_path / "arm.log", None, ("--record", str(record)))
    limits = load_cell_robot("jaka-zu7")[1]
    driver = ProcessDriver(limits, JakaConfig(command_port=command_port, status_port=status_port))
    held: list[float] = []

    def hold_the_interpreter(p: StreamProgress) -> None:
        if p.sent_index < 100 or held:
            return
        interval = sys.getswitchinterval()
        sys.setswitchinterval(10.0)  # no other thread of this process runs meanwhile
        try:
            held.append(time.monotonic())
            while time.monotonic() < held[0] + 1.0:
                pass
            held.append(time.monotonic())
        finally:
            sys.setswitchinterval(interval)

    try:
        driver.connect()
        driver.prepare()
        result = driver.stream(motion(500, start=driver.state.joints_rad), on_progress=hold_the_interpreter)
        assert result.reason is StopReason.COMPLETED, result
    finally:
        driver.close()
        robot.send_signal(signal.SIGTERM)
        robot.wait(30)
    arrivals = np.load(record)["times_s"]
    assert len(arrivals) == 500
    during = np.count_nonzero((arrivals > held[0]) & (arrivals < held[1]))
    assert during >= 60, f"only {during} of ~125 setpoints reached the arm while the caller held its interpreter"


def test_the_send_thread_runs_one_priority_above_the_stream_processs_other_threads(driver: ProcessDriver) -> None:
    """What the stream process got is what it says it got (read back from /proc while it streams)."""
    seen: list[dict[str, int]] = []

    def on_progress(_p: StreamProgress) -> None:
        if not seen:
            seen.append(thread_policies(driver.pid))

    assert driver.stream(motion(50), on_progress=on_progress).reason is StopReason.COMPLETED
    priority = JakaConfig().realtime_priority
    if fifo_allowed():
        assert driver.scheduling.startswith(f"SCHED_FIFO {priority - 1} on CPUs "), driver.scheduling
        assert seen[0].get(f"SCHED_FIFO {priority}") == 1, seen  # the send thread
        assert set(seen[0]) == {f"SCHED_FIFO {priority}", f"SCHED_FIFO {priority - 1}"}, seen
    else:  # refused: every thread kept normal scheduling (and a warning was logged)
        assert driver.scheduling.startswith("normal on CPUs "), driver.scheduling
        assert set(seen[0]) == {"normal"}, seen
    assert driver.scheduling.endswith(f"switch interval {GIL_SWITCH_INTERVAL_S * 1e3:.1f} ms"), driver.scheduling
