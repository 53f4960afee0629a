"""The move to a plan's start is planned like every move and passes the plan validator.

Planning level (:func:`planning.reposition.plan_reposition` on the paper arm): from a tool
below the clearance it lifts straight up first (FK of its samples), from above it travels
directly; its samples keep the scaled joint limits (recomputed here by finite differences); a
tool below the contact height is refused by validation. Executor level (real store, board,
JAKA driver in its stream process, simulated arm over TCP): a refused move fails the job
``reposition_failed`` and the arm receives nothing.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from cell.robot import load_cell_robot
from cell.jobs import JobState
from cell.settings import DriverSection
from drivers.sim import SimulatedArm
from planning.kinematics import Kinematics, load_robot
from drivers.stop_profile import deceleration_setpoints, estimate_motion
from planning.reposition import MAX_START_BELOW_CONTACT_MM, plan_reposition
from planning.trajectory import TrajectoryParams
from support_daemon import ROBOT, job, planned, run_job, running_executor

MODEL = load_robot(ROBOT)
KIN = Kinematics(MODEL)
PLANE = MODEL.default_work_plane
PARAMS = TrajectoryParams()
FRACTION = 0.25


def pose_q(xy: tuple[float, float], height_mm: float) -> np.ndarray:
    """Joint angles (rad) of the tool ``height_mm`` above plane point ``xy`` (mm), from home."""
    res = KIN.ik(PLANE.tool_poses(np.array([xy]), height_mm)[0], MODEL.home_q)
    assert res.first_failure() is None
    return res.q[0]


def in_plane(q: np.ndarray) -> np.ndarray:
    """(N, 3) FK tool positions in the plane frame, mm."""
    return PLANE.to_plane(KIN.fk(np.atleast_2d(q))[:, :3, 3])


def test_from_near_the_plane_it_lifts_straight_up_then_travels() -> None:
    here = pose_q((20.0, -15.0), 1.5)
    move = plan_reposition(KIN, PLANE, PARAMS, here, MODEL.home_q, FRACTION)
    assert move.passed, move.message()
    assert move.lift_mm == pytest.approx(PARAMS.clearance_mm - 1.5, abs=1e-6)
    local = in_plane(np.vstack([here, move.q]))
    top = int(np.argmax(local[:, 2] >= PARAMS.clearance_mm - PARAMS.height_tol_mm))
    assert top > 1
    # straight up while below the clearance (the first sample above it is the travel's)
    assert np.abs(local[:top, :2] - [20.0, -15.0]).max() < 1e-3
    assert local[top:, 2].min() >= PARAMS.clearance_mm - PARAMS.height_tol_mm
    np.testing.assert_allclose(move.q[-1], MODEL.home_q, atol=1e-9)
    # independent of the validator: finite differences within the scaled limits (1e-6 rounding)
    q = np.vstack([here, here, move.q, move.q[-1:], move.q[-1:]])
    dt = PARAMS.period_s
    lim = MODEL.limits
    v = np.diff(q, axis=0) / dt
    a = np.diff(q, 2, axis=0) / dt**2
    assert (np.abs(v) <= FRACTION * lim.v_max * (1 + 1e-6)).all()
    assert (np.abs(a) <= FRACTION * lim.a_max * (1 + 1e-6)).all()


def test_from_above_the_clearance_it_does_not_lift() -> None:
    here = pose_q((-30.0, 10.0), 40.0)
    target = pose_q((25.0, 25.0), PARAMS.clearance_mm)
    move = plan_reposition(KIN, PLANE, PARAMS, here, target, FRACTION)
    assert move.passed, move.message()
    assert move.lift_mm == 0.0
    assert in_plane(move.q)[:, 2].min() >= PARAMS.clearance_mm - PARAMS.height_tol_mm


def stopped_states() -> list[np.ndarray]:
    """Where the arm comes to rest when a real plan is stopped (the streamer's own stop profile
    from its three-point motion estimate) on the approach's descent and while drawing: tilted
    a little, some below the contact height."""
    traj = planned(job(id="stopped")).trajectory
    draw = next(s for s in traj.segments if s.kind == "draw")
    ks = list(range(draw.start - 40, draw.start + 3, 3)) + list(range(draw.start + 50, draw.end, 300))
    out = []
    for k in ks:
        p, v, a = estimate_motion(traj.q[k - 2: k + 1], traj.period_s)
        out.append(deceleration_setpoints(p, v, a, load_cell_robot(ROBOT)[1], traj.period_s)[-1])
    return out


def test_every_stop_on_a_descent_or_contour_lifts_straight_up_and_validates() -> None:
    states = stopped_states()
    heights = in_plane(np.array(states))[:, 2]
    assert heights.min() < PARAMS.draw_height_mm - PARAMS.height_tol_mm  # some are pressed in
    assert heights.min() > PARAMS.draw_height_mm - MAX_START_BELOW_CONTACT_MM
    for here, h0 in zip(states, heights):
        move = plan_reposition(KIN, PLANE, PARAMS, here, MODEL.home_q, FRACTION)
        assert move.passed, (h0, move.message())
        local = in_plane(np.vstack([here, move.q]))
        top = int(np.argmax(local[:, 2] >= PARAMS.clearance_mm - PARAMS.height_tol_mm))
        # every sample below the clearance is on the normal (the leg's top lies between two
        # samples: the first one above is already the travel's)
        assert np.abs(local[: max(top, 1), :2] - local[0, :2]).max() < 1e-3
        assert local[:, 2].min() >= min(h0, PARAMS.draw_height_mm) - PARAMS.height_tol_mm
        # the tool keeps its orientation on the lift
        rot = KIN.fk(np.vstack([here, move.q[: max(top - 1, 0)]]))[:, :3, :3]
        assert np.abs(rot - rot[0]).max() < 1e-6


def test_a_tool_below_the_contact_height_is_refused() -> None:
    here = pose_q((0.0, 0.0), -3.0)  # pressed 3 mm into the table
    move = plan_reposition(KIN, PLANE, PARAMS, here, MODEL.home_q, FRACTION)
    assert not move.passed and len(move.q) == 0
    assert "3.000 mm below the contact height" in move.message()


def test_a_start_outside_the_joint_limits_fails_validation() -> None:
    """Home with joint 1 past its upper limit: the tool is high above the plane, the move plans,
    and the validator's position check refuses it."""
    here = MODEL.home_q.copy()
    here[0] = MODEL.limits.q_max[0] + 0.05
    assert in_plane(here)[0, 2] > PARAMS.clearance_mm
    move = plan_reposition(KIN, PLANE, PARAMS, here, MODEL.home_q, FRACTION)
    assert not move.passed
    assert move.validation is not None and move.validation.failure_counts.get("position", 0) > 0
    assert "failed validation (position" in move.message()


@pytest.fixture()
def pressed_arm() -> Iterator[SimulatedArm]:
    """A recording simulated arm whose tool rests 3 mm below the work plane."""
    sim = SimulatedArm(load_cell_robot(ROBOT)[1], initial_joints_rad=pose_q((0.0, 0.0), -3.0), record=True).start()
    yield sim
    sim.close()


def test_refused_move_fails_the_job_and_sends_nothing(tmp_path: Path, pressed_arm: SimulatedArm) -> None:
    settings = DriverSection(reconnect_period_s=0.2, reposition_speed_fraction=FRACTION)
    plan = planned(job(id="pressed")).trajectory
    with running_executor(tmp_path, pressed_arm, settings) as (ex, store):
        record = run_job(ex, store, "pressed", plan.q, plan.period_s)
    assert record["state"] is JobState.FAILED
    assert record["error"]["error"] == "reposition_failed", record["error"]
    assert "below the contact height" in record["error"]["message"]
    assert record["execution"]["reposition"]["passed"] is False
    assert pressed_arm.accepted_setpoints == 0
    assert pressed_arm.recorded_setpoints() == []
