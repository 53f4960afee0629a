"""Fault matrix of the stream process (drivers/stream_process.py), through the real daemon.

The stream process killed (SIGKILL), crashed (SIGSEGV), hung (SIGSTOP) mid-stream and killed
while idle; and the daemon killed mid-stream, where the stream process must bring the arm to a
controlled stop (decelerate to rest) and exit. For each row: the job's final state and reason,
what the arm received, the daemon still serving and the next job (queued meanwhile) done. The
table is in docs/reliability.md.
"""

from __future__ import annotations

import os
import resource
import signal
from collections.abc import Iterator

import numpy as np
import pytest

from cell.robot import load_cell_robot
from drivers.sim import SimulatedArm
from support_daemon import ArmCell as Cell
from support_daemon import (  # noqa: F401  (daemons: fixture)
    ROBOT,
    at_rest,
    daemons,
    job,
    make_arm,
    process_gone,
    process_stopped,
    settled_count,
    stream_process_pid,
    wait_accepted,
    wait_state,
)
from support_wait import until

FOLLOW_S = 60.0
MID = 60  # this many setpoints into the job's stream (~0.5 s)
PERIOD_S = 0.008
SILENCE_S = 1.0  # the daemon's default [driver] stream_silence_s


@pytest.fixture(scope="module", autouse=True)
def no_core_files() -> Iterator[None]:
    """A crashed stream process must not leave a core file in the repository (inherited limit)."""
    before = resource.getrlimit(resource.RLIMIT_CORE)
    resource.setrlimit(resource.RLIMIT_CORE, (0, before[1]))
    yield
    resource.setrlimit(resource.RLIMIT_CORE, before)


@pytest.fixture(scope="module")
def cell(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Cell]:
    c = Cell(tmp_path_factory.mktemp("faults-stream"), lambda job_id: job(id=job_id), FOLLOW_S)
    try:
        yield c
    finally:
        c.close()


def _streaming(cell: Cell, job_id: str) -> int:
    """Wait until ``job_id`` has streamed MID setpoints; the accepted count then."""
    before = cell.arm.accepted_setpoints
    wait_state(cell.client, job_id, {"running"})
    return wait_accepted(cell.arm, before + MID, within_s=20)


def _next_job_runs(cell: Cell, job_id: str, old_pid: int) -> None:
    """The job queued during the fault runs to done, on a fresh stream process."""
    final = cell.client.follow(job_id, timeout_s=FOLLOW_S)
    assert final["state"] == "done", final
    assert stream_process_pid(cell.daemon, other_than=old_pid) != old_pid
    assert cell.daemon.alive()


@pytest.mark.parametrize(("sig", "name"), [(signal.SIGKILL, "SIGKILL"), (signal.SIGSEGV, "SIGSEGV")])
def test_stream_process_killed_or_crashed_mid_stream(cell: Cell, sig: signal.Signals, name: str) -> None:
    cell.submit(f"died-{name}")
    cell.submit(f"died-{name}-queued")  # planned and waiting meanwhile
    _streaming(cell, f"died-{name}")
    pid = stream_process_pid(cell.daemon)
    os.kill(pid, sig)
    final = cell.client.follow(f"died-{name}", timeout_s=FOLLOW_S)
    assert final["state"] == "failed", final
    assert final["error"]["error"] == "stream_process_died", final["error"]
    assert f"killed by signal {name}" in final["error"]["message"], final["error"]
    assert at_rest(cell.arm)
    _next_job_runs(cell, f"died-{name}-queued", pid)


def test_stream_process_hung_mid_stream_is_killed_and_the_job_fails(cell: Cell) -> None:
    cell.submit("hung")
    cell.submit("hung-queued")
    _streaming(cell, "hung")
    pid = stream_process_pid(cell.daemon)
    os.kill(pid, signal.SIGSTOP)
    try:
        assert process_stopped(pid, within_s=5.0), "SIGSTOP did not stop the stream process"
        # setpoints already on the wire when it stopped still arrive; count from there
        stopped_at = settled_count(lambda: cell.arm.accepted_setpoints)
        final = cell.client.follow("hung", timeout_s=FOLLOW_S)
        assert final["state"] == "failed", final
        assert final["error"]["error"] == "stream_process_hung", final["error"]
        assert process_gone(pid, within_s=5.0), "the hung stream process was not killed"
        # the arm holds the last target it got: nothing arrived after the stop
        assert cell.arm.accepted_setpoints == stopped_at
        assert at_rest(cell.arm)
    finally:
        if not process_gone(pid, within_s=0.0):
            os.kill(pid, signal.SIGCONT)
    _next_job_runs(cell, "hung-queued", pid)


def test_stream_process_killed_while_idle_next_job_runs(cell: Cell) -> None:
    pid = stream_process_pid(cell.daemon)
    os.kill(pid, signal.SIGKILL)
    assert process_gone(pid, within_s=5.0)
    cell.submit("after-idle-kill")
    _next_job_runs(cell, "after-idle-kill", pid)


def _speeds(recorded: np.ndarray) -> np.ndarray:
    """Largest joint speed of each step between recorded setpoints, rad/s."""
    return np.abs(np.diff(recorded, axis=0)).max(axis=1) / PERIOD_S


def test_daemon_killed_mid_stream_stream_process_stops_the_arm_smoothly_and_exits(daemons) -> None:
    arm: SimulatedArm = make_arm()
    try:
        d = daemons(arm, sub="cell")
        with d.client() as c:
            c.submit(job(id="orphaned", drawing_speed_mm_s=40.0))
            c.submit(job(id="queued-behind"))
            wait_state(c, "orphaned", {"running"})
            pid = stream_process_pid(d)
            # kill the daemon while the arm is visibly moving
            until(lambda: len(rec := arm.recorded_joints_rad()) > 3 and _speeds(rec[-4:]).min() > 0.05, 20,
                  "the arm moving", poll_s=0.005)
            d.kill()
        before = arm.recorded_joints_rad()  # from here on only the orphaned stream process sends
        speed_at_kill = float(_speeds(before[-4:]).max())
        at_kill = len(before)
        assert process_gone(pid, within_s=10.0), "the stream process kept running without its daemon"
        assert at_rest(arm)
        after = arm.recorded_joints_rad()[at_kill - 1:]
        assert len(after) > 1, "nothing was sent after the kill: the arm stopped dead"
        assert len(after) < 250, f"{len(after)} setpoints after the kill: kept streaming?"
        speeds = _speeds(after)
        # a jerk-limited approach to rest ends with a step of about jerk * T^2 / 6 (the velocity
        # falls as jerk * t^2 / 2 over the last period); jerk * T^2 / 2 leaves room for the
        # discretised final segment and is still far below the speed at the kill
        limits = load_cell_robot(ROBOT)[1]
        last_step_bound = float(limits.j_max.max()) * PERIOD_S**2 / 2.0
        assert last_step_bound < 0.2 * speed_at_kill, (last_step_bound, speed_at_kill)
        assert speeds[-1] < last_step_bound, "stopped dead instead of decelerating"
        # a jerk-limited stop: inside the acceleration limits all the way to rest
        acceleration = np.abs(np.diff(after, n=2, axis=0)) / PERIOD_S**2
        assert np.all(acceleration <= limits.a_max * 1.05 + 1e-6)

        d = daemons(arm, sub="cell")  # same state folder
        with d.client() as c:
            info = c.info("orphaned")
            assert info["state"] == "interrupted" and info["error"]["error"] == "daemon_restarted", info
            assert c.follow("queued-behind", timeout_s=FOLLOW_S)["state"] == "done"
    finally:
        arm.close()
