"""Live speed override: the time scaler against independent references, and a running job slowed
and sped up again over Zenoh, checked on what the simulated arm recorded."""

from __future__ import annotations

import json
import subprocess
import sys
from typing import Any

import numpy as np
import pytest
from scipy.interpolate import make_interp_spline

from cell.cmd_watch import speed_for_key
from drivers.time_scale import MAX_SPEED, MIN_SPEED, TimeScaler, control_points, evaluate
from planning.kinematics import Kinematics, load_robot
from planning.pipeline import PlanRequest, plan
from planning.trajectory import TrajectoryParams
from support_daemon import ROBOT, SQUARE, arm, daemons, job, planned  # noqa: F401 (fixtures)
from support_setpoints import LIMITS, assert_recorded_within_limits, ratios


@pytest.fixture(scope="module")
def trajectory() -> np.ndarray:
    """A plan that uses its limits (moves at full jerk): a square and a stroke at 40 mm/s."""
    result = plan(PlanRequest(polylines=[SQUARE, {"points": [[12.0, -6.0], [20.0, 6.0]], "closed": False}],
                              robot=ROBOT, trajectory=TrajectoryParams(draw_speed_mm_s=40.0)))
    assert result.validation.passed
    assert ratios(result.trajectory.q)[2] > 0.95  # the check below is not trivially met
    return result.trajectory.q


def test_full_speed_streams_the_plan_itself(trajectory: np.ndarray) -> None:
    out = np.array(list(TimeScaler(trajectory, LIMITS, 0.008)))
    assert np.array_equal(out, trajectory)


def test_the_interpolant_is_the_cubic_spline_through_the_samples(trajectory: np.ndarray) -> None:
    pad = 40  # held samples: the plan is at rest beyond its ends
    padded = np.concatenate([np.repeat(trajectory[:1], pad, 0), trajectory, np.repeat(trajectory[-1:], pad, 0)])
    reference = make_interp_spline(np.arange(len(padded)) - pad, padded, k=3)
    s = np.random.default_rng(7).uniform(0, len(trajectory) - 1, 500)
    np.testing.assert_allclose(evaluate(control_points(trajectory), s), reference(s), rtol=0, atol=1e-8)
    np.testing.assert_allclose(evaluate(control_points(trajectory), np.arange(len(trajectory))), trajectory,
                               rtol=0, atol=1e-8)


@pytest.mark.parametrize("speed", [0.9, 0.5, 0.1])
def test_a_slower_speed_from_the_start_keeps_the_limits_and_ends_on_the_last_sample(trajectory, speed) -> None:
    scaler = TimeScaler(trajectory, LIMITS, 0.008)
    scaler.request(speed)
    out = np.array(list(scaler))
    assert np.array_equal(out[-1], trajectory[-1]) and np.array_equal(out[0], trajectory[0])
    assert len(out) > 0.95 * len(trajectory) / speed
    assert np.all(ratios(out) <= 1.0)
    # asked before the start: no ramp; v, a, j scale by the speed, its square and cube, the jerk up
    # to the cubic spline's overshoot between samples at the plan's jerk steps (the drawing law
    # switches its jerk between +-j_max: the interpolant's piecewise-constant third derivative
    # overshoots such a step by up to 2x; measured 1.6x at 0.5 and 1.96x at 0.1)
    v, a, j = ratios(out)
    assert v <= 1.02 * speed and a <= 1.1 * speed**2 and j <= 2.0 * speed**3


def test_random_changes_mid_stream_keep_every_difference_within_the_limits(trajectory: np.ndarray) -> None:
    rng = np.random.default_rng(16)
    for _ in range(5):
        scaler = TimeScaler(trajectory, LIMITS, 0.008)
        asks = dict(zip(rng.integers(1, 900, 6).tolist(), rng.uniform(0.05, 1.2, 6).tolist()))
        out, positions = [], []
        for k, row in enumerate(scaler):
            out.append(row)
            positions.append(scaler.position)
            if k in asks:
                scaler.request(asks[k])
        q = np.array(out)
        assert np.all(ratios(q) <= 1.0), ratios(q)
        assert np.all(np.diff(positions) > 0) and np.array_equal(q[-1], trajectory[-1])
        assert scaler.ramps >= 1
        # every setpoint lies on the planned trajectory (the spline through its samples)
        np.testing.assert_allclose(q, evaluate(control_points(trajectory), np.array(positions)), rtol=0, atol=1e-8)


def test_requests_are_clamped_to_the_override_range(trajectory: np.ndarray) -> None:
    scaler = TimeScaler(trajectory, LIMITS, 0.008)
    assert scaler.request(0.01) == MIN_SPEED and scaler.request(7.0) == MAX_SPEED


def tool_on_plane(q: np.ndarray) -> np.ndarray:
    """Tool positions (N, 2) on the robot's work plane, mm."""
    model = load_robot(ROBOT)
    return model.default_work_plane.to_plane(Kinematics(model).fk(q)[:, :3, 3])[:, :2]


def polyline_distance(path: np.ndarray, point: np.ndarray) -> float:
    """Least distance (mm) from ``point`` (2,) to the polyline through ``path`` (N, 2), mm."""
    a, b = path[:-1], path[1:]
    ab = b - a
    u = np.clip(np.einsum("ij,ij->i", point - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300), 0.0, 1.0)
    return float(np.linalg.norm(a + u[:, None] * ab - point, axis=1).min())


def test_a_running_job_slowed_and_sped_up_over_zenoh(daemons, arm) -> None:
    d = daemons(arm)
    doc = job(id="override-1")
    expected = planned(doc)
    n, period = len(expected.trajectory.q), expected.trajectory.period_s
    statuses: list[dict[str, Any]] = []
    replies: list[dict[str, Any]] = []

    def on_status(status: dict[str, Any]) -> None:
        statuses.append(status)
        fraction = status.get("progress", {}).get("fraction", 0.0)
        if fraction > 0.15 and not replies:
            replies.append(c.speed("override-1", 40))
        elif fraction > 0.6 and len(replies) == 1:
            replies.append(c.speed("override-1", 100))

    with d.client() as c:
        assert c.speed("override-1", 50)["error"] == "unknown_job"
        assert c.submit(doc)["state"] == "queued"
        final = c.follow("override-1", on_status, timeout_s=90)
        assert final["state"] == "done", final
        after = c.speed("override-1", 50)
        cli = subprocess.run([sys.executable, "-m", "cell.cli", "speed", "override-1", "50", "--config", str(d.config)],
                             capture_output=True, text=True, timeout=60)
        bad = [c.speed("override-1", p) for p in (5, 101)] + [c.query(c.keys.job_speed("override-1"), "{}")]
    assert replies == [{"id": "override-1", "state": "running", "percent": 40.0},
                       {"id": "override-1", "state": "running", "percent": 100.0}]
    assert after["error"] == "not_running" and all(r["error"] == "invalid_speed" for r in bad)
    assert cli.returncode == 2 and json.loads(cli.stdout)["error"] == "not_running"
    recorded = arm.recorded_joints_rad()
    assert len(recorded) > n + 50  # slowed for a while
    assert_recorded_within_limits(recorded)
    np.testing.assert_allclose(recorded[-1], expected.trajectory.q[-1], atol=1e-7)
    # every vertex of the square drawn: a corner blend cuts a 90 degree corner by up to the
    # deviation budget / sin 45 deg (planning/validation.py, coverage), slowed or not; measured
    # to the recorded path between its samples (the samples alone lie up to half a period's
    # travel from a vertex, depending on when the override changed the timing)
    gaps = np.array([polyline_distance(tool_on_plane(recorded), v) for v in np.array(SQUARE, float)])
    assert gaps.max() < expected.request.trajectory.deviation_budget_mm / np.sin(np.pi / 4), gaps
    # progress followed the override: at 40 % the ETA is the plan's remaining time / 0.4
    slowed = [s["progress"] for s in statuses if s.get("progress", {}).get("speed") == 0.4]
    assert slowed
    for p in slowed:
        assert p["eta_s"] == pytest.approx(n * (1 - p["fraction"]) * period / 0.4, rel=1e-9)
    assert statuses[-1]["execution"]["sent"] == len(recorded)


def test_watch_keys_step_and_set_the_speed() -> None:
    assert [speed_for_key(k, 50.0) for k in "-+0139x"] == [40.0, 60.0, 100.0, 10.0, 30.0, 90.0, None]
    assert speed_for_key("-", 10.0) == 10.0 and speed_for_key("+", 100.0) == 100.0
