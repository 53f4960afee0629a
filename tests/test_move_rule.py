"""The move rule (planning/trajectory/clearance.py): straight legs of the leg height, above it in
between, at or above the clearance away from the move's ends; the planner's hops and the
validator's enforcement."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from planning.trajectory import TrajectoryParams, build_trajectory
from planning.trajectory.clearance import job_rule, move_violations
from planning.trajectory.transitions import TransitPlanner
from planning.validation import validate
from test_trajectory_build import circle
from test_trajectory_support import GantryKinematics, flat_plane, in_order

PARAMS = TrajectoryParams()
RULE = job_rule(PARAMS)


def hop(a: tuple[float, float], b: tuple[float, float], peak_mm: float, n: int = 200) -> np.ndarray:
    """(N, 3) a move that rises straight 1 mm at a, arcs to b with its top at ``peak_mm``, and
    comes straight down at b (plane frame, mm)."""
    a3, b3 = np.array([*a, 0.0]), np.array([*b, 0.0])
    up = np.linspace(0.0, 1.0, 20)
    lift = a3 + np.outer(up, [0.0, 0.0, 1.0])
    u = np.linspace(0.0, 1.0, n)
    over = a3 + np.outer(u, b3 - a3)
    over[:, 2] = 1.0 + (peak_mm - 1.0) * np.sin(np.pi * u)
    lower = b3 + np.outer(up[::-1], [0.0, 0.0, 1.0])
    return np.vstack([lift, over[1:-1], lower])


def test_a_short_hop_inside_the_discs_keeps_the_rule() -> None:
    path = hop((0.0, 0.0), (3.0, 0.0), 1.5)  # every point within 2 mm of one end
    assert move_violations(path, RULE, True, True).size == 0


def test_a_long_move_that_stays_low_breaks_the_rule_exactly_away_from_its_ends() -> None:
    path = hop((0.0, 0.0), (10.0, 0.0), 3.0)
    bad = move_violations(path, RULE, True, True)
    d = np.minimum(np.linalg.norm(path[:, :2], axis=1), np.linalg.norm(path[:, :2] - [10.0, 0.0], axis=1))
    expected = np.flatnonzero((d > RULE.radius_mm) & (path[:, 2] < RULE.clearance_mm - RULE.tol_mm))
    assert bad.size > 0
    np.testing.assert_array_equal(bad, expected)
    # lifted to the clearance over the same ground, it keeps the rule
    assert move_violations(hop((0.0, 0.0), (10.0, 0.0), 30.0), RULE, True, True).size == 0


def test_a_leg_that_drifts_sideways_below_the_leg_height_breaks_the_rule() -> None:
    path = hop((0.0, 0.0), (3.0, 0.0), 1.5)
    path[5:15, 0] += 0.05  # dragged 0.05 mm over the work while still below 1 mm
    np.testing.assert_array_equal(move_violations(path, RULE, True, True), np.arange(5, 15))


def test_coming_back_down_between_the_legs_or_below_the_contact_breaks_the_rule() -> None:
    path = hop((0.0, 0.0), (3.0, 0.0), 1.5)
    mid = len(path) // 2
    path[mid, 2] = 0.5  # inside the disc, but below the leg height
    assert mid in move_violations(path, RULE, True, True)
    path = hop((0.0, 0.0), (3.0, 0.0), 1.5)
    path[0, 2] = -0.01
    assert 0 in move_violations(path, RULE, True, True)


def test_a_move_that_never_reaches_the_leg_height_fails_everywhere() -> None:
    path = hop((0.0, 0.0), (1.0, 0.0), 1.5)
    path[:, 2] = np.minimum(path[:, 2], 0.9)
    assert move_violations(path, RULE, True, True).size == len(path)


@pytest.fixture(scope="module")
def job():
    kin = GantryKinematics(v=2.0, a=20.0, j=400.0)
    plane = flat_plane()
    contours = [circle(-20, 0, 10), circle(20, 10, 8)]
    traj = build_trajectory(contours, in_order(2), kin, plane, PARAMS, kin.model.home_q)
    return kin, plane, contours, traj


def test_validator_fails_a_move_that_dips_below_the_clearance_away_from_its_ends(job) -> None:
    kin, plane, contours, traj = job
    assert validate(traj, kin, kin.model.limits, contours, in_order(2), plane, PARAMS).passed
    seg = next(s for s in traj.segments if s.kind == "transit")
    assert seg.extra_lift_mm < 0.0  # a move of legs below the clearance, its travel rising over it
    idx = np.arange(seg.start - 1, seg.end + 1)
    local = plane.to_plane(kin.fk(traj.q[idx])[:, :3, 3])
    d = np.minimum(np.linalg.norm(local[:, :2] - local[0, :2], axis=1),
                   np.linalg.norm(local[:, :2] - local[-1, :2], axis=1))
    away = np.flatnonzero(d > PARAMS.clearance_radius_mm + 1.0)
    mid = away[len(away) // 2]
    n = min(20, len(away) // 3)
    q = traj.q.copy()
    target = idx[mid - n: mid + n]
    # the gantry's joint 3 is the height: sag the tool 4.5 mm (to 0.5 mm above the work)
    sag = np.sin(np.pi * np.arange(2 * n) / (2 * n)) ** 2
    q[target] = [kin.ik(plane.tool_poses(local[[i], :2], max(local[i, 2] - 4.5 * w, 0.5))[0]).q[0]
                 for i, w in zip(range(mid - n, mid + n), sag)]
    rep = validate(dataclasses.replace(traj, q=q), kin, kin.model.limits, contours, in_order(2), plane, PARAMS)
    low = [f for f in rep.failures if f.check == "transit_height"]
    assert low and all(target[0] <= f.index <= target[-1] for f in low)


def test_planner_hops_between_close_points_below_the_clearance_and_faster() -> None:
    kin = GantryKinematics(v=2.0, a=20.0, j=400.0)
    plane = flat_plane()
    a, b = np.array([0.0, 0.0]), np.array([3.0, 1.0])
    qa, qb = (kin.ik(plane.tool_poses(p[None], 0.0)[0]).q[0] for p in (a, b))
    hop_move = TransitPlanner(kin, plane, kin.model.limits, PARAMS).plan(qa, qb, a, b)
    legs_to_clearance = PARAMS.with_(clearance_radius_mm=0.0)
    full = TransitPlanner(kin, plane, kin.model.limits, legs_to_clearance).plan(qa, qb, a, b)
    local = plane.to_plane(kin.fk(np.vstack([qa, hop_move.q]))[:, :3, 3])
    assert local[:, 2].max() < PARAMS.clearance_mm  # it did not climb to the clearance
    assert move_violations(local, RULE, True, True).size == 0
    assert hop_move.duration_s < full.duration_s
    full_local = plane.to_plane(kin.fk(np.vstack([qa, full.q]))[:, :3, 3])
    assert full_local[:, 2].max() >= PARAMS.clearance_mm - 1e-3


def keeps_rule_by_hand(local: np.ndarray, a: np.ndarray, b: np.ndarray, tol: float = 1e-3) -> bool:
    """The move rule checked here, not with the planner's helper: straight 1 mm legs over a and
    b, at least 1 mm up in between, at or above the 5 mm clearance farther than 2 mm from both."""
    h = local[:, 2]
    d_a = np.linalg.norm(local[:, :2] - a, axis=1)
    d_b = np.linalg.norm(local[:, :2] - b, axis=1)
    up = np.flatnonzero(h >= 1.0 - tol)
    first, last = up[0], up[-1]
    return bool(np.all(d_a[:first] <= tol) and np.all(d_b[last + 1:] <= tol) and h.min() >= -tol
                and np.all(h[first:last + 1] >= 1.0 - tol)
                and np.all(h[np.minimum(d_a, d_b) > 2.0 + tol] >= 5.0 - tol))


def preset(robot: str):
    from planning.kinematics import Kinematics, load_robot

    model = load_robot(robot)
    return model, Kinematics(model), model.default_work_plane


def legs_to_the_clearance_only(monkeypatch, kin, plane, limits) -> TransitPlanner:
    """The planner with no leg top below the clearance (as for any move longer than three
    radii before)."""
    import planning.trajectory.transitions as transitions

    monkeypatch.setattr(transitions, "_low_tops", lambda rule: ())
    planner = TransitPlanner(kin, plane, limits, PARAMS)
    monkeypatch.undo()
    return planner


@pytest.mark.parametrize("robot", ["jaka-zu7", "paper-arm"])
@pytest.mark.parametrize("length_mm", [4.5, 8.0, 16.0])
def test_moves_longer_than_two_radii_are_tried_low_and_keep_the_rule(monkeypatch, robot, length_mm) -> None:
    """Beyond twice the clearance radius, legs below the clearance are tried too: the move kept
    is clear (checked by hand from FK), within the joint limits at every sample (finite
    differences, at rest before and after), and never slower than the one with legs to the
    clearance; on the jaka-zu7, whose travel rises fast off 1 mm legs, most are faster."""
    from planning.trajectory.differences import limit_ratios

    model, kin, plane = preset(robot)
    lim = model.limits
    full_planner = legs_to_the_clearance_only(monkeypatch, kin, plane, lim)
    planner = TransitPlanner(kin, plane, lim, PARAMS)
    faster = low = 0
    for angle in np.linspace(0.0, 2.0 * np.pi, 6, endpoint=False):
        a = np.array([10.0, -20.0])
        b = a + length_mm * np.array([np.cos(angle), np.sin(angle)])
        qa, qb = (kin.ik(plane.tool_poses(p[None], 0.0)[0], model.home_q).q[0] for p in (a, b))
        move = planner.plan(qa, qb, a, b)
        full = full_planner.plan(qa, qb, a, b)
        q = np.vstack([qa, move.q])
        local = plane.to_plane(kin.fk(q)[:, :3, 3])
        assert keeps_rule_by_hand(local, a, b)
        assert np.linalg.norm(local[-1, :2] - b) < 1e-6 and abs(local[-1, 2]) < 1e-6
        padded = np.vstack([q[:1], q[:1], q, q[-1:], q[-1:]])
        assert np.all(limit_ratios(padded, PARAMS.period_s, lim.v_max, lim.a_max, lim.j_max) <= 1.0)
        assert move.duration_s <= full.duration_s
        faster += move.duration_s < full.duration_s
        low += move.extra_lift_mm < 0.0
    if robot == "jaka-zu7":
        assert faster >= 4 and low >= 4


@pytest.mark.parametrize("robot", ["jaka-zu7", "paper-arm"])
def test_hops_on_the_presets_stay_below_the_clearance_and_keep_the_rule(robot) -> None:
    """A hop inside the two discs takes the lowest clear legs: of the leg height, or a leg
    height or more higher where the travel between 1 mm legs sags below 1 mm (the jaka-zu7's
    joint-space travel can): never the legs to the clearance, clear by hand, faster than those."""
    model, kin, plane = preset(robot)
    for angle, length_mm in zip(np.linspace(0.0, 2.0 * np.pi, 5, endpoint=False), (0.7, 1.5, 2.5, 3.3, 3.9)):
        a = np.array([-15.0, 12.0])
        b = a + length_mm * np.array([np.cos(angle), np.sin(angle)])
        qa, qb = (kin.ik(plane.tool_poses(p[None], 0.0)[0], model.home_q).q[0] for p in (a, b))
        move = TransitPlanner(kin, plane, model.limits, PARAMS).plan(qa, qb, a, b)
        full = TransitPlanner(kin, plane, model.limits, PARAMS.with_(clearance_radius_mm=0.0)).plan(qa, qb, a, b)
        local = plane.to_plane(kin.fk(np.vstack([qa, move.q]))[:, :3, 3])
        assert keeps_rule_by_hand(local, a, b)
        assert local[:, 2].max() < PARAMS.clearance_mm - 0.5
        assert move.duration_s < full.duration_s
