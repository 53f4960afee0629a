"""The move to a plan's start after a job interrupted mid-contour, through the real daemon.

A slow job is stopped by SIGTERM while the pen is on the paper (the daemon decelerates the arm
to rest there); a restarted daemon on the same state folder runs the next job. Checked on the
setpoints the simulated arm (in this process, over TCP) recorded, by forward kinematics: the
interrupted job is never resumed (after the restart the arm receives exactly the move to the
next plan's start and that plan), and that move first rises straight along the plane normal to
the clearance before any in-plane travel, and was validated (its summary is in the job's
execution document).
"""

from __future__ import annotations

import signal
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from planning.kinematics import Kinematics, load_robot
from support_daemon import (
    ROBOT,
    SLOW_MM_S,
    Daemon,
    at_rest,
    job,
    make_arm,
    planned,
    settled_count,
    stop_all,
    submit_until_drawing,
)

LEG_XY_TOL_MM = 1e-3
"""How far the lift leg may stray in the plane from where it starts (IK residual), mm."""
DRAW_MARGIN = 30
"""Setpoints into the first contour before the daemon is stopped (the pen is on the paper)."""


@pytest.fixture()
def interrupted(tmp_path: Path) -> Iterator[dict]:
    """A job stopped mid-contour by SIGTERM, then a restarted daemon running the next job."""
    arm = make_arm()
    started: list[Daemon] = []
    try:
        first = Daemon(tmp_path, arm)
        started.append(first)
        first.start()
        with first.client() as c:
            slow_plan = submit_until_drawing(c, arm, job(id="slow", drawing_speed_mm_s=SLOW_MM_S), DRAW_MARGIN)
        draw_start = next(s.start for s in slow_plan.segments if s.kind == "draw")
        assert first.stop(signal.SIGTERM) == 0, first.log.read_text()
        assert at_rest(arm)
        n_slow = settled_count(lambda: arm.accepted_setpoints)
        assert draw_start + DRAW_MARGIN <= n_slow < len(slow_plan.q)
        second = Daemon(tmp_path, arm)
        started.append(second)
        second.start()
        following = job(id="following")
        with second.client() as c:
            info_slow = c.info("slow")
            c.submit(following)
            final = c.follow("following", timeout_s=90)
        result = planned(following)
        yield {"arm": arm, "n_slow": n_slow, "slow": info_slow, "final": final, "plan": result.trajectory,
               "clearance_mm": result.request.trajectory.clearance_mm}
    finally:
        try:
            stop_all(started)
        finally:
            arm.close()


def test_interrupted_job_is_never_resumed(interrupted: dict) -> None:
    arm, n_slow = interrupted["arm"], interrupted["n_slow"]
    assert interrupted["slow"]["state"] == "interrupted"
    assert interrupted["slow"]["error"]["error"] == "shutting_down"
    final, plan = interrupted["final"], interrupted["plan"]
    assert final["state"] == "done", final
    recorded = arm.recorded_joints_rad()
    n_move = final["execution"]["reposition"]
    after = recorded[n_slow:]
    moved = after[: len(after) - len(plan.q)]
    # exactly the move and the next plan, nothing of the interrupted job after its stop
    np.testing.assert_allclose(after[len(moved):], plan.q, atol=1e-7)
    assert len(moved) == round(n_move["duration_s"] / plan.period_s)
    assert settled_count(lambda: arm.accepted_setpoints) == len(recorded)


def test_move_after_the_interruption_lifts_straight_up_first_and_was_validated(interrupted: dict) -> None:
    arm, n_slow, plan = interrupted["arm"], interrupted["n_slow"], interrupted["plan"]
    summary = interrupted["final"]["execution"]["reposition"]
    assert summary["passed"] is True and summary["failure_counts"] == {}
    model = load_robot(ROBOT)
    kin = Kinematics(model)
    plane = model.default_work_plane
    recorded = arm.recorded_joints_rad()
    stopped_at = recorded[n_slow - 1]
    moved = recorded[n_slow: len(recorded) - len(plan.q)]
    local = plane.to_plane(kin.fk(np.vstack([stopped_at, moved]))[:, :3, 3])
    clearance = interrupted["clearance_mm"]
    assert local[0, 2] < 0.5  # the pen was on the paper
    assert summary["lift_mm"] == pytest.approx(clearance - local[0, 2], abs=1e-6)
    reached = int(np.argmax(local[:, 2] >= clearance - 1e-3))
    assert reached > 0
    # the tool rises along the normal: no in-plane motion until it is at the clearance
    assert np.abs(local[: reached + 1, :2] - local[0, :2]).max() < LEG_XY_TOL_MM
    assert np.all(np.diff(local[: reached + 1, 2]) >= -1e-9)
    # then travels at or above the clearance to the plan's start
    assert local[reached:, 2].min() >= clearance - 1e-3
    np.testing.assert_allclose(moved[-1], plan.q[0], atol=1e-7)
    print(f"\nreposition after the interrupted job: lift {summary['lift_mm']:.3f} mm from "
          f"{summary['start_height_mm']:.4f} mm, {summary['duration_s']:.3f} s ({len(moved)} setpoints), "
          f"validation passed={summary['passed']}, limit usage "
          f"{ {k: round(max(v), 3) for k, v in summary['limit_usage'].items()} }")
