"""The trajectory starts and ends where the job says, so the reported free travel is driven.

For the bundled logo planned with ``return_to_start`` false and with a ``start_mm``, the tool
path is recomputed by forward kinematics from the trajectory's joint samples: every move's
in-plane chord (where it leaves the plane point it lifts off / starts from, to where it lowers /
ends) sums to ``metrics.free_travel_mm``, the lift and lower legs do not move the tool in the
plane, and the first and last states are the ones the job asked for.
"""

from __future__ import annotations

import numpy as np
import pytest

from config import config_path
from planning.errors import UnreachableError
from planning.kinematics import Kinematics
from planning.pipeline import PlanRequest, PlanResult, plan
from planning.trajectory.samples import KIND_DRAW, KIND_RETRACT, KIND_RETURN

LOGO = config_path("samples", "logo.png")
START_MM = (60.0, -40.0)
"""A start point on the paper arm's plane, away from the point below home (mm)."""
LEG_XY_TOL_MM = 1e-3
"""How far a lift / lower leg sample may stray in the plane from its foot point (IK residual), mm."""
CHORD_TOL_MM = 1e-6
"""Per-move tolerance of the recomputed chord against the ordering's leg length, mm."""


def tool_in_plane(result: PlanResult) -> np.ndarray:
    """(N, 3) FK tool positions of every trajectory sample in the plane frame, mm."""
    kin = Kinematics(result.robot)
    return result.work_plane.to_plane(kin.fk(result.trajectory.q)[:, :3, 3])


def moves(result: PlanResult) -> list[np.ndarray]:
    """Sample indices of each move, the state it starts from included."""
    return [np.arange(max(s.start - 1, 0), s.end + 1) for s in result.trajectory.segments if s.kind != KIND_DRAW]


def recomputed_free_travel(result: PlanResult) -> float:
    """Sum over the moves of the in-plane distance between their first and last FK samples, mm."""
    local = tool_in_plane(result)
    return float(sum(np.linalg.norm(local[idx[-1], :2] - local[idx[0], :2]) for idx in moves(result)))


@pytest.fixture(scope="module")
def no_return() -> PlanResult:
    result = plan(PlanRequest(picture=str(LOGO), seed=3, return_to_start=False))
    assert result.validation.passed, result.validation.failure_counts
    return result


@pytest.fixture(scope="module")
def from_start() -> PlanResult:
    result = plan(PlanRequest(picture=str(LOGO), seed=3, start_mm=START_MM))
    assert result.validation.passed, result.validation.failure_counts
    return result


@pytest.mark.parametrize("name", ["no_return", "from_start"])
def test_reported_free_travel_is_the_driven_one(name: str, request: pytest.FixtureRequest) -> None:
    result: PlanResult = request.getfixturevalue(name)
    n_moves = len(moves(result))
    assert n_moves == len(result.tour.order) + 1
    recomputed = recomputed_free_travel(result)
    print(f"\n{name}: metrics.free_travel_mm {result.tour.free_travel_mm:.4f} mm, recomputed by FK {recomputed:.4f} mm "
          f"({n_moves} moves)")
    assert recomputed == pytest.approx(result.tour.free_travel_mm, abs=CHORD_TOL_MM * n_moves)


@pytest.mark.parametrize("name", ["no_return", "from_start"])
def test_lift_and_lower_legs_stay_above_their_foot(name: str, request: pytest.FixtureRequest) -> None:
    """The move rule (README): below the leg height a move only goes up or down, its in-plane
    position an end's; farther than the clearance radius from both ends it is at or above the
    clearance (so only a hop between close points stays below the clearance)."""
    result: PlanResult = request.getfixturevalue(name)
    local = tool_in_plane(result)
    p = result.request.trajectory
    leg_top = p.draw_height_mm + p.leg_height_mm
    tol = p.height_tol_mm
    low_samples = 0
    for idx in moves(result):
        pts = local[idx]
        d_start = np.linalg.norm(pts[:, :2] - pts[0, :2], axis=1)
        d_end = np.linalg.norm(pts[:, :2] - pts[-1, :2], axis=1)
        low = pts[:, 2] < leg_top - tol
        assert np.all(np.minimum(d_start, d_end)[low] < LEG_XY_TOL_MM), "a move drags the tool sideways low"
        away = np.minimum(d_start, d_end) > p.clearance_radius_mm + tol
        assert np.all(pts[away, 2] >= p.clearance_mm - tol), "a move dips below the clearance away from its ends"
        assert pts[:, 2].min() >= p.draw_height_mm - tol
        low_samples += int(low.sum())
    assert low_samples > 0  # the legs were there to check


def test_no_return_ends_lifted_above_the_last_exit(no_return: PlanResult) -> None:
    traj, tour = no_return.trajectory, no_return.tour
    assert traj.segments[-1].kind == KIND_RETRACT
    local = tool_in_plane(no_return)
    last = no_return.contours[int(tour.order[-1])].drawn_from(int(tour.entries[-1]), bool(tour.reversed[-1]))[-1]
    np.testing.assert_allclose(local[-1, :2], last, atol=LEG_XY_TOL_MM)
    assert local[-1, 2] == pytest.approx(no_return.request.trajectory.clearance_mm, abs=1e-6)
    home = tool_in_plane(no_return)[0]
    assert np.linalg.norm(local[-1] - home) > 10.0  # it did not drive back home


def test_start_mm_begins_and_ends_at_the_start_lifted(from_start: PlanResult) -> None:
    traj = from_start.trajectory
    assert traj.segments[-1].kind == KIND_RETURN
    local = tool_in_plane(from_start)
    clearance = from_start.request.trajectory.clearance_mm
    for k in (0, -1):
        np.testing.assert_allclose(local[k, :2], START_MM, atol=1e-6)
        assert local[k, 2] == pytest.approx(clearance, abs=1e-6)
    np.testing.assert_allclose(traj.q[-1], traj.q[0], atol=1e-9)
    np.testing.assert_allclose(from_start.tour.to_dict(from_start.problem)["start"], START_MM)


def test_unreachable_start_is_refused_before_planning_moves() -> None:
    with pytest.raises(UnreachableError, match="start point"):
        plan(PlanRequest(polylines=[[[0, 0], [10, 0], [10, 10]]], start_mm=(5000.0, 0.0)))
