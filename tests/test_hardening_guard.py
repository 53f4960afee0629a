"""The last check before a setpoint leaves the PC (drivers/guard.py), in the daemon's own path.

The driver-level cases are in tests/test_driver_conformance.py. Here a validated plan is tampered
with *after* the planner's validator passed it and handed to the daemon's executor exactly as the
scheduler does (real store, board, JAKA driver, simulated arm over TCP): the out-of-limit setpoint
never reaches the arm, the job fails ``limit_violation``, the arm comes to rest, and the next,
untampered job runs.
"""

from __future__ import annotations

import functools
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from cell.robot import load_cell_robot
from cell.executor import Executor
from cell.jobs import JobState
from cell.settings import DriverSection
from cell.store import JobStore
from drivers.sim import SimulatedArm
from support_daemon import ROBOT, arm, at_rest, job, planned, run_job, running_executor  # noqa: F401  (arm: fixture)

LIMITS = load_cell_robot(ROBOT)[1]
N_SETPOINTS = 250  # the first 2 s of a real plan: enough to stream, quick to run


@functools.cache
def _plan() -> tuple[np.ndarray, float]:
    """The first setpoints of a validated plan (rad) and its period (s)."""
    result = planned(job())
    assert result.validation.passed
    q = np.array(result.trajectory.q[:N_SETPOINTS], dtype=float)
    q.setflags(write=False)
    return q, result.trajectory.period_s


@pytest.fixture()
def executor(tmp_path: Path, arm: SimulatedArm) -> Iterator[tuple[Executor, JobStore]]:
    """The daemon's executor on a real store and driver, connected to the simulated arm."""
    with running_executor(tmp_path, arm, DriverSection(reconnect_period_s=0.2)) as pair:
        yield pair


@pytest.mark.parametrize("kind", ["position_max", "velocity", "not_finite"])
def test_a_tampered_setpoint_never_reaches_the_arm(executor, arm, kind: str) -> None:
    ex, store = executor
    valid, period_s = _plan()
    q = valid.copy()
    k = len(q) // 2
    bad = q[k].copy()
    if kind == "position_max":
        bad[1] = LIMITS.q_max[1] + 0.05
    elif kind == "velocity":  # inside the position range, but a step far beyond one period's reach
        bad[0] = float(np.clip(q[k - 1, 0] + 0.2, LIMITS.q_min[0], LIMITS.q_max[0]))
    else:
        bad[2] = float("nan")
    q[k] = bad
    record = run_job(ex, store, "tampered", q, period_s)

    assert record["state"] is JobState.FAILED
    assert record["error"]["error"] == "limit_violation", record["error"]
    assert kind in record["error"]["message"]
    recorded = arm.recorded_joints_rad()
    assert len(recorded) >= k  # everything before the bad setpoint went out (then the stop)
    np.testing.assert_allclose(recorded[:k], q[:k], atol=1e-7)
    assert not any(np.allclose(row, bad, atol=1e-7, equal_nan=False) for row in recorded)
    assert np.all(recorded >= LIMITS.q_min) and np.all(recorded <= LIMITS.q_max)
    steps = np.abs(np.diff(recorded, axis=0))
    assert np.all(steps <= LIMITS.v_max * period_s + 1e-6)
    assert at_rest(arm)

    n_before = arm.accepted_setpoints
    again = run_job(ex, store, "untampered", valid, period_s)
    assert again["state"] is JobState.DONE, again["error"]
    assert arm.accepted_setpoints > n_before
