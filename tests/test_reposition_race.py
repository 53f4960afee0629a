"""A stream never starts from a status position that lags where the controller really is.

The arm's status reports its actual position ``LAG_CYCLES`` controller cycles late
(``SimFaults.status_lag_cycles``: what a starved controller or a slow status pipeline looks like,
as on a loaded machine). Right after a job ends, the latest status still shows the arm far behind
the end of that job. The next job's move to its start must be planned from where the arm is (at
rest, as the controller sees it), not from that stale position, and its plan must not start
until the status shows the move's end: otherwise the first setpoint of a stream is a step the
controller refuses as over-speed (``robot_error``) or the pre-send guard stops it
(``limit_violation``). Real store, board, JAKA driver and executor, simulated arm over TCP.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from cell.robot import load_cell_robot
from cell.executor import Executor
from cell.jobs import JobState
from cell.settings import DriverSection
from cell.store import JobStore
from drivers.sim import SimFaults, SimulatedArm
from planning.kinematics.model import load_robot
from planning.trajectory.profiles import plan_segment
from support_daemon import ROBOT, run_job, running_executor

LIMITS = load_cell_robot(ROBOT)[1]
HOME = load_robot(ROBOT).home_q
PERIOD_S = 0.008
LAG_CYCLES = 100  # 0.8 s: longer than the time from one job's end to the next job's first setpoint
FIRST_END = HOME + np.array([0.6, -0.3, 0.3, 0.0, 0.4, 0.0])  # rad
SECOND_START = HOME + np.array([0.2, 0.0, 0.1, 0.0, 0.0, 0.0])  # rad


def _move(start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """Jerk-limited setpoints (rad) from ``start`` to ``end`` at half the servo limits, ``start`` first."""
    segment = plan_segment(
        start, end, LIMITS.v_max * 0.5, LIMITS.a_max * 0.5,
        LIMITS.j_max * 0.5, PERIOD_S,
    )
    steps = int(round(segment.duration_s / PERIOD_S))
    q, _, _ = segment.evaluate(np.arange(0, steps + 1) * PERIOD_S)
    q[-1] = end
    return q


@pytest.fixture()
def lagging_arm() -> Iterator[SimulatedArm]:
    """A simulated arm at home whose status reports the actual position LAG_CYCLES late."""
    sim = SimulatedArm(
        LIMITS, initial_joints_rad=HOME, faults=SimFaults(status_lag_cycles=LAG_CYCLES), record=True
    ).start()
    yield sim
    sim.close()


@pytest.fixture()
def executor(tmp_path: Path, lagging_arm: SimulatedArm) -> Iterator[tuple[Executor, JobStore]]:
    """The daemon's executor (moves to the start at full servo speed) on the lagging arm."""
    settings = DriverSection(reconnect_period_s=0.2, reposition_speed_fraction=1.0)
    with running_executor(tmp_path, lagging_arm, settings) as pair:
        yield pair


def test_move_to_the_start_begins_where_the_arm_is_not_where_a_lagging_status_says(
    executor: tuple[Executor, JobStore], lagging_arm: SimulatedArm
) -> None:
    ex, store = executor
    first = run_job(ex, store, "first", _move(HOME, FIRST_END), PERIOD_S)
    assert first["state"] is JobState.DONE, first["error"]
    n_first = lagging_arm.accepted_setpoints
    # the status still shows the arm on its way: the next job starts from a stale position
    assert np.abs(np.radians(lagging_arm.status_packet()["joint_actual_position"]) - FIRST_END).max() > 0.1

    second_plan = _move(SECOND_START, SECOND_START + np.array([0.0, 0.1, 0.0, 0.0, 0.0, 0.0]))
    second = run_job(ex, store, "second", second_plan, PERIOD_S)

    assert second["state"] is JobState.DONE, second["error"]
    assert second["execution"]["stream"] == "plan"
    recorded = lagging_arm.recorded_joints_rad()
    max_step = LIMITS.v_max * PERIOD_S + 1e-6
    # the move to the start left from where the first job ended
    assert np.all(np.abs(recorded[n_first] - FIRST_END) <= max_step)
    assert np.all(np.abs(np.diff(recorded, axis=0)) <= max_step)
    np.testing.assert_allclose(recorded[-len(second_plan):], second_plan, atol=1e-7)
