"""The daemon's promises, each through the real daemon process, Zenoh (peer, loopback, free
ports) and a simulated arm over TCP in this process (its recorded setpoints are the evidence):

- a plan that fails validation is never streamed: the job is ``failed`` / ``validation_failed``
  and the arm records nothing for it (shown by the job after it, whose plan the arm records
  exactly: the later event that must follow anything the failed plan could have sent); nor is
  a job the planner refuses (here ``singularity``);
- a submission beyond ``jobs.max_queued`` is refused with ``queue_full`` and is not stored;
- queued jobs survive a SIGTERM and a restart, and then run in priority order.

(An interrupted job never resumed after a restart: ``tests/test_daemon_reposition.py``.)
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cell.client import CellClient
from cell.settings import PlanningSection
from cell.store import JobStore
from planning.trajectory import TrajectoryParams
from support_daemon import SLOW_MM_S, Daemon, arm, job, planned, stop_all, wait_state  # noqa: F401  (arm: fixture)

NEAR_SINGULAR = [[-1.0, -174.83], [1.0, -174.83], [1.0, -172.83]]
"""A 2 mm triangle at the paper arm's reach (mm on its plane): reachable, but the arm's
manipulability there is below the validator's threshold, so the planner refuses it."""
LOOSE_BUDGET_MM = 0.3
LOOSE_SPLINE = f"[planning.trajectory]\ndeviation_budget_mm = {LOOSE_BUDGET_MM}\n"
"""A cell whose splines may keep 0.3 mm from the contours: its plan of the square's corners is
0.14 mm off them, which the validator's 0.1 mm deviation check fails (the planner is not told
of that tolerance: the gate is what stops it)."""
ROUND = np.round(8.0 * np.c_[np.cos(np.arange(64) * np.pi / 32), np.sin(np.arange(64) * np.pi / 32)], 3).tolist()
"""A 16 mm circle (64 points): no corner to cut, valid under that cell too."""


def test_a_plan_that_fails_validation_is_never_streamed(tmp_path: Path, arm) -> None:
    loose = PlanningSection(trajectory=TrajectoryParams(deviation_budget_mm=LOOSE_BUDGET_MM))
    bad, near, good = job(id="corners"), job(NEAR_SINGULAR, id="near-singular"), job(ROUND, id="after")
    expected = planned(bad, loose)
    assert not expected.validation.passed and expected.validation.failure_counts.get("deviation", 0) > 0
    assert planned(good, loose).validation.passed
    d = Daemon(tmp_path, arm, extra=LOOSE_SPLINE)
    try:
        d.start()
        with d.client() as c:
            c.submit(near)
            final = c.follow("near-singular", timeout_s=60)
            assert final["state"] == "failed" and final["error"]["error"] == "singularity", final
            c.submit(bad)
            final = c.follow("corners", timeout_s=60)
            assert final["state"] == "failed", final
            assert final["error"]["error"] == "validation_failed", final["error"]
            assert final["error"]["details"]["failure_counts"]["deviation"] > 0
            assert c.submit(good) == {"id": "after", "state": "queued"}
            assert c.follow("after", timeout_s=60)["state"] == "done"
        # the arm received the next plan and nothing else (it starts at home: no move to its start)
        np.testing.assert_allclose(arm.recorded_joints_rad(), planned(good, loose).trajectory.q, atol=1e-7)
    finally:
        stop_all([d])


def hold_the_queue(c: CellClient, running: str, ready: str) -> None:
    """A slow job ``running`` on the arm and the one plan ahead ``ready``: jobs submitted after
    this stay ``queued`` (the scheduler plans one job ahead)."""
    c.submit(job(id=running, drawing_speed_mm_s=SLOW_MM_S))
    wait_state(c, running, {"running"})
    c.submit(job(id=ready))
    wait_state(c, ready, {"ready"})


def test_queue_full_is_the_refusal_code(tmp_path: Path, arm) -> None:
    d = Daemon(tmp_path, arm, extra="[jobs]\nmax_queued = 2\n")
    try:
        d.start()
        with d.client() as c:
            hold_the_queue(c, "running", "ready")
            assert c.submit(job(id="q1")) == {"id": "q1", "state": "queued"}
            assert c.submit(job(id="q2")) == {"id": "q2", "state": "queued"}
            refused = c.submit(job(id="q3"))
            assert refused.get("error") == "queue_full", refused
            assert "state" not in refused or refused["state"] != "queued"
            assert c.info("q3").get("error") == "unknown_job"
            assert c.list(10)["counts"]["queued"] == 2
            c.cancel("running")
            assert c.follow("q2", timeout_s=120)["state"] == "done"
    finally:
        stop_all([d])


def test_queued_jobs_survive_sigterm_and_restart_and_run_in_priority_order(tmp_path: Path, arm) -> None:
    priorities = {"low": -5, "mid": 0, "high": 5}
    first = Daemon(tmp_path, arm)
    started = [first]
    try:
        first.start()
        with first.client() as c:
            hold_the_queue(c, "busy", "ahead")
            for job_id, priority in priorities.items():
                assert c.submit(job(id=job_id, priority=priority)) == {"id": job_id, "state": "queued"}
        assert first.stop() == 0, first.log.read_text()
        store = JobStore(first.state_dir)
        states = {job_id: store.get(job_id).state.value for job_id in ("busy", "ahead", *priorities)}
        store.close()
        assert states.pop("busy") == "interrupted"
        assert states.pop("ahead") in {"queued", "ready"}  # a plan waiting for the arm is re-queued at start
        assert states == {"low": "queued", "mid": "queued", "high": "queued"}, states
        second = Daemon(tmp_path, arm)
        started.append(second)
        second.start()
        with second.client() as c:
            finals = {job_id: c.follow(job_id, timeout_s=120) for job_id in ("ahead", *priorities)}
            assert all(f["state"] == "done" for f in finals.values()), finals
            assert c.info("busy")["state"] == "interrupted"
            ran = {job_id: next(e["at"] for e in c.info(job_id)["events"] if e["state"] == "running")
                   for job_id in finals}
    finally:
        stop_all(started)
    # higher priority first, FIFO within one ("ahead" was queued before "mid")
    assert sorted(ran, key=ran.get) == ["high", "ahead", "mid", "low"], ran
