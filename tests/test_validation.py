"""The validator catches a deliberately broken trajectory, one test per check."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from planning.trajectory import TrajectoryParams, build_trajectory
from planning.validation import validate
from test_trajectory_build import circle
from test_trajectory_support import GantryKinematics, flat_plane, in_order


@pytest.fixture(scope="module")
def job():
    kin = GantryKinematics(v=2.0, a=20.0, j=400.0)
    plane = flat_plane()
    contours = [circle(-20, 0, 10), circle(20, 10, 8)]
    params = TrajectoryParams()
    traj = build_trajectory(contours, in_order(2), kin, plane, params, kin.model.home_q)
    return kin, plane, contours, params, traj


def check(job, q=None, kin=None, **kw):
    base_kin, plane, contours, params, traj = job
    kin = kin or base_kin
    broken = traj if q is None else dataclasses.replace(traj, q=q)
    return validate(broken, kin, kin.model.limits, contours, in_order(2), plane, params, **kw)


def failures(rep, name):
    return [f for f in rep.failures if f.check == name]


def test_the_good_trajectory_passes(job) -> None:
    rep = check(job)
    assert rep.passed and not rep.failures and rep.max_deviation_mm < 0.1
    d = rep.to_dict()
    assert d["passed"] and set(d["limit_usage"]) == {"velocity", "acceleration", "jerk"}


def test_position_outside_its_range(job) -> None:
    traj = job[4]
    q = traj.q.copy()
    k = len(q) // 2
    q[k, 4] = 10.5  # q5 range is +-10
    rep = check(job, q)
    (f,) = failures(rep, "position")
    assert (f.index, f.joint, f.value, f.limit) == (k, 5, 10.5, 10.0)
    assert f.time_s == pytest.approx(traj.t[k])


def sine(job, amplitude: float, omega: float) -> np.ndarray:
    """Joint 4 (unused by the gantry's FK) moving as amplitude * sin(omega t)."""
    traj = job[4]
    q = traj.q.copy()
    q[:, 3] = amplitude * np.sin(omega * traj.t)
    return q


def test_velocity_over_its_limit(job) -> None:
    rep = check(job, sine(job, 0.5, 5.0))  # v 2.5 > 2, a 12.5 < 20, j 62 < 400
    assert failures(rep, "velocity") and not failures(rep, "acceleration") and not failures(rep, "jerk")
    f = failures(rep, "velocity")[0]
    assert f.joint == 4 and abs(f.value) > 2.0 and f.limit == 2.0
    assert rep.limit_usage["velocity"][3] == pytest.approx(2.5 / 2.0, rel=0.01)


def test_acceleration_over_its_limit(job) -> None:
    rep = check(job, sine(job, 0.1, 15.0))  # v 1.5, a 22.5 > 20, j 337 < 400
    assert failures(rep, "acceleration") and not failures(rep, "velocity") and not failures(rep, "jerk")
    assert failures(rep, "acceleration")[0].joint == 4


def test_jerk_over_its_limit(job) -> None:
    rep = check(job, sine(job, 0.008, 40.0))  # v 0.32, a 12.8, j 512 > 400
    assert failures(rep, "jerk") and not failures(rep, "velocity") and not failures(rep, "acceleration")
    f = failures(rep, "jerk")[0]
    assert f.joint == 4 and abs(f.value) > 400.0 and f.limit == 400.0


def test_tool_off_the_contour_while_drawing(job) -> None:
    traj = job[4]
    seg = next(s for s in traj.segments if s.kind == "draw")
    q = traj.q.copy()
    n = (seg.end - seg.start) // 2  # inside the drawing, clear of the moves at their limits
    k0 = (seg.start + seg.end) // 2 - n // 2
    q[k0: k0 + n, 0] += 0.003 * np.sin(np.pi * np.arange(n) / n) ** 2  # up to 0.3 mm sideways, gently
    rep = check(job, q)
    dev = failures(rep, "deviation")
    assert dev and all(k0 <= f.index < k0 + n for f in dev) and all(f.value > 0.1 and f.limit == 0.1 for f in dev)
    assert rep.max_deviation_mm > 0.25
    assert not failures(rep, "acceleration") and not failures(rep, "jerk")


def test_drawing_faster_than_the_job_asked(job) -> None:
    """The plan draws at up to 50 mm/s; checked against a job that asked for 40 mm/s it fails
    ``tool_speed`` on drawing samples only, each over 40 mm/s + 1 % by FK recomputed here."""
    kin, plane, contours, params, traj = job
    slower = params.with_(draw_speed_mm_s=40.0)
    rep = validate(traj, kin, kin.model.limits, contours, in_order(2), plane, slower)
    fast = failures(rep, "tool_speed")
    assert fast and rep.failure_counts["tool_speed"] >= len(fast)
    xyz = kin.fk(traj.q)[:, :3, 3]
    draws = [s for s in traj.segments if s.kind == "draw"]
    for f in fast:
        assert any(s.start - 1 <= f.index < s.end for s in draws)
        speed = float(np.linalg.norm(xyz[f.index + 1] - xyz[f.index]) / traj.period_s)
        assert speed == pytest.approx(f.value, rel=1e-9) and f.value > f.limit == pytest.approx(40.4)
    assert not failures(check(job), "tool_speed")


def test_tool_below_the_clearance_during_a_transit(job) -> None:
    _, _, _, params, traj = job
    seg = next(s for s in traj.segments if s.kind == "transit")
    h = traj.q[seg.start: seg.end + 1, 2] * 100.0
    top = np.flatnonzero(h >= params.clearance_mm)
    q = traj.q.copy()
    mid = seg.start + (top[0] + top[-1]) // 2
    n = min(40, (top[-1] - top[0]) // 2)
    q[mid - n: mid + n, 2] -= 0.1 * np.sin(np.pi * np.arange(2 * n) / (2 * n)) ** 2  # sag 10 mm
    rep = check(job, q)
    low = failures(rep, "transit_height")
    assert low and all(mid - n <= f.index < mid + n for f in low)
    assert all(f.value < params.clearance_mm and f.limit == params.clearance_mm for f in low)


def test_too_close_to_a_singularity(job) -> None:
    traj = job[4]
    kin = GantryKinematics(v=2.0, a=20.0, j=400.0, singular_below_mm=50.0)
    rep = check(job, kin=kin)
    bad = {f.index for f in failures(rep, "manipulability")}
    expected = np.flatnonzero(traj.q[:, 2] * 100.0 < 50.0)
    assert rep.failure_counts["manipulability"] == expected.size
    assert bad <= set(expected.tolist()) and rep.min_manipulability == 0.0
    assert not rep.passed


def test_point_to_polyline_distance_is_exact() -> None:
    from planning.validation import point_polyline_distance

    rng = np.random.default_rng(3)
    poly = np.cumsum(rng.normal(0, 1.0, (300, 2)), axis=0)
    pts = np.vstack([poly[rng.integers(0, 300, 500)] + rng.normal(0, 0.05, (500, 2)), rng.uniform(-40, 40, (200, 2))])
    a, b = poly[:-1], poly[1:]
    ref = np.empty(len(pts))
    for i, p in enumerate(pts):  # plain per-point reference
        w = np.clip(((p - a) * (b - a)).sum(1) / ((b - a) ** 2).sum(1), 0, 1)
        ref[i] = np.linalg.norm(p - (a + w[:, None] * (b - a)), axis=1).min()
    np.testing.assert_allclose(point_polyline_distance(pts, poly), ref, atol=1e-12)


def test_coverage_fails_a_trajectory_that_stops_short_of_an_open_strokes_end() -> None:
    """The plan of an open stroke passes; checked against a stroke 16 mm longer than what was
    drawn it still passes the deviation check (the tool stays on it) but fails coverage: the far
    end was never reached."""
    from planning.contour import Contour
    from planning.kinematics import Kinematics
    from planning.pipeline import PlanRequest, plan

    stroke = [[-30.0, 0.0], [0.0, 10.0], [30.0, 0.0]]
    result = plan(PlanRequest(polylines=[{"points": stroke, "closed": False}]))
    assert result.validation.passed and result.validation.max_coverage_gap_mm < 0.1
    longer = Contour(np.vstack([stroke, [[45.0, -5.0]]]), closed=False)
    report = validate(
        result.trajectory, Kinematics(result.robot), result.robot.limits, [longer],
        result.tour, result.work_plane, result.request.trajectory,
    )
    assert set(report.failure_counts) == {"coverage"} and report.failure_counts["coverage"] == 1
    assert report.max_coverage_gap_mm == pytest.approx(np.hypot(15.0, 5.0), abs=0.2)


def _reference_distance(point: np.ndarray, polyline: np.ndarray) -> float:
    """Distance of one point to a polyline by a plain loop over its segments (the projection
    onto each segment clamped to its ends), mm."""
    best = np.inf
    for a, b in zip(polyline[:-1], polyline[1:]):
        ab = b - a
        w = 0.0 if not ab.any() else min(max(float(np.dot(point - a, ab) / np.dot(ab, ab)), 0.0), 1.0)
        best = min(best, float(np.linalg.norm(point - (a + w * ab))))
    return best


@pytest.mark.parametrize("dim", [2, 3])
def test_point_polyline_distance_matches_a_plain_loop(dim: int) -> None:
    """Random walks with repeated vertices (zero-length segments), points near them and far off
    (beyond the block filter's reach, so the fall-back to every segment runs too), in 2-D and 3-D."""
    from planning.validation import point_polyline_distance

    rng = np.random.default_rng(dim)
    for _ in range(5):
        polyline = np.cumsum(rng.normal(scale=0.6, size=(80, dim)), axis=0)
        polyline[10] = polyline[9]
        near = polyline[rng.integers(0, len(polyline), 150)] + rng.normal(scale=0.3, size=(150, dim))
        far = polyline.mean(axis=0) + rng.normal(scale=20.0, size=(60, dim))
        points = np.vstack([near, far])
        got = point_polyline_distance(points, polyline)
        want = np.array([_reference_distance(p, polyline) for p in points])
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
        assert (want > 1.0).sum() > 30  # the far points did leave the block filter's reach
