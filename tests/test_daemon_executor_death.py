"""A dead executor is never silent: the real daemon, Zenoh, planner and stream process, a
simulated arm over TCP, and exceptions provoked through third-party calls only
(:mod:`support_executor_faults`: a test-only ``sitecustomize.py``, unreachable in production).

- An exception the executor does not expect while a job runs (the stop profile's ``ValueError``,
  re-raised from the stream process when a cancel asks for a stop ruckig cannot plan): the arm
  ends at rest, the job fails ``internal_error``, the executor carries on and runs the next job,
  the daemon keeps serving (and exits 0 on SIGTERM).
- Something that escapes the executor's handler and ends its thread (a ``BaseException`` in the
  move to a plan's start): the job fails ``internal_error``, nothing is sent for it, the daemon
  exits 70 by itself (systemd restarts it), and a restart runs the jobs still queued.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cell.robot import load_cell_robot
from cell.daemon import EXIT_EXECUTOR_DIED
from cell.store import JobStore
from drivers.sim import SimulatedArm
from planning.kinematics import Kinematics, load_robot
from support_daemon import ROBOT, SLOW_MM_S, Daemon, at_rest, job, make_arm, settled_count, stop_all, wait_accepted, wait_state
from support_executor_faults import INJECTED, site_dir


def test_an_exception_mid_stream_fails_the_job_stops_the_arm_and_the_executor_goes_on(tmp_path: Path) -> None:
    arm = make_arm()
    d = Daemon(tmp_path, arm, site_dir=site_dir(tmp_path / "site", "stop_profile"))
    try:
        d.start()
        with d.client() as c:
            c.submit(job(id="victim", drawing_speed_mm_s=SLOW_MM_S))
            wait_state(c, "victim", {"running"})
            wait_accepted(arm, 100)  # moving along the plan
            assert c.cancel("victim").get("cancel") == "requested"
            final = c.follow("victim", timeout_s=30)
            assert final["state"] == "failed", final
            assert final["error"]["error"] == "internal_error", final
            assert "ruckig could not plan the stop" in final["error"]["message"]
            assert at_rest(arm)
            n_victim = settled_count(lambda: arm.accepted_setpoints)
            c.submit(job(id="next"))
            assert c.follow("next", timeout_s=90)["state"] == "done"
            assert arm.accepted_setpoints > n_victim
        assert d.alive()
        assert d.stop() == 0, d.log.read_text()
        assert "internal error in the executor: ValueError" in d.log.read_text()
    finally:
        try:
            stop_all([d])
        finally:
            arm.close()


def near_the_plane() -> SimulatedArm:
    """A recording simulated arm whose tool rests 1 mm above the work plane (e.g. after a jog):
    the move to a plan's start begins with a lift leg."""
    model = load_robot(ROBOT)
    pose = model.default_work_plane.tool_poses(np.zeros((1, 2)), 1.0)[0]
    q = Kinematics(model).ik(pose, model.home_q).q[0]
    return SimulatedArm(load_cell_robot(ROBOT)[1], initial_joints_rad=q, record=True).start()


def test_a_dead_executor_thread_exits_the_daemon_non_zero_and_a_restart_runs_the_queue(tmp_path: Path) -> None:
    arm = near_the_plane()
    started: list[Daemon] = []
    try:
        d = Daemon(tmp_path, arm, site_dir=site_dir(tmp_path / "site", "reposition_abort"))
        started.append(d)
        d.start()
        with d.client() as c:
            c.submit(job(id="victim"))
            c.submit(job(id="later", priority=-1))
            assert d.process is not None
            code = d.process.wait(60)
        assert code == EXIT_EXECUTOR_DIED, d.log.read_text()
        log_text = d.log.read_text()
        assert "the executor thread died" in log_text and INJECTED in log_text
        store = JobStore(d.state_dir)
        victim, later = store.get("victim"), store.get("later")
        store.close()
        assert victim.state.value == "failed" and victim.error["error"] == "internal_error", victim
        assert later.state.value in {"queued", "planning", "ready"}
        assert arm.recorded_setpoints() == []  # nothing was sent for the victim
        (tmp_path / "again").mkdir()
        restarted = Daemon(tmp_path / "again", arm, state_dir=d.state_dir)
        started.append(restarted)
        restarted.start()
        with restarted.client() as c:
            assert c.follow("later", timeout_s=90)["state"] == "done"
            assert c.info("victim")["state"] == "failed"
        recorded = arm.recorded_joints_rad()
        assert len(recorded) > 0 and np.isfinite(recorded).all()
        assert restarted.stop() == 0
    finally:
        try:
            stop_all(started)
        finally:
            arm.close()
