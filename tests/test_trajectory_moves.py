"""Lift / travel / lower moves: boundary states, clearance, dips fixed, blending, legs at the joint
limits and the per-leg limit fit."""

from __future__ import annotations

import numpy as np
import pytest

from planning.trajectory import TrajectoryParams
from planning.trajectory import transitions
from planning.trajectory.differences import limit_ratios
from planning.trajectory.profiles import plan_segment
from planning.trajectory.transitions import TransitPlanner
from test_trajectory_support import SCALE_MM, GantryKinematics, flat_plane

DT = 0.008


def setup(sag: float = 0.0, **kw):
    kin = GantryKinematics(sag=sag)
    plane = flat_plane()
    params = TrajectoryParams(**kw)
    return kin, plane, params, TransitPlanner(kin, plane, kin.model.limits, params)


def q_at(kin, plane, xy, h=0.0) -> np.ndarray:
    return kin.ik(plane.tool_poses(np.array([xy], float), h)[0]).q[0]


def heights(kin, plane, q) -> np.ndarray:
    return plane.to_plane(kin.fk(q)[:, :3, 3])[:, 2]


def plan_between(kin, plane, planner, a, b):
    """The move from rest on plane point ``a`` to rest on ``b`` (mm): the two joint states, the
    Transit, and its samples with the start state first."""
    qa, qb = q_at(kin, plane, a), q_at(kin, plane, b)
    move = planner.plan(qa, qb, np.array(a), np.array(b))
    return qa, qb, move, np.vstack([qa, move.q])


class BentGantry(GantryKinematics):
    """The gantry with a curved vertical axis: z = u + bend u^2 (u = 100 q3 mm), so the joint path
    of a leg along the normal is curved (q'' != 0) and its gain changes with the height."""

    def __init__(self, bend: float) -> None:
        super().__init__()
        self.bend = bend

    def fk(self, q: np.ndarray) -> np.ndarray:
        out = super().fk(q)
        u = np.atleast_2d(q)[:, 2] * SCALE_MM
        out[:, 2, 3] = u + self.bend * u * u
        return out

    def ik_path(self, poses: np.ndarray, q_seed=None, max_step_rad=None):
        res = super().ik_path(poses)
        z = poses[:, 2, 3]
        res.q[:, 2] = (np.sqrt(1.0 + 4.0 * self.bend * z) - 1.0) / (2.0 * self.bend) / SCALE_MM
        return res


def ratios(kin, q) -> np.ndarray:
    """(3,) worst finite-difference v, a, j usage over samples ``q`` at rest before and after."""
    lim = kin.model.limits
    padded = np.vstack([q[:1], q[:1], q, q[-1:], q[-1:]])
    return limit_ratios(padded, DT, lim.v_max, lim.a_max, lim.j_max).max(axis=1)


def assert_clear(kin, plane, params, q) -> np.ndarray:
    """Clearance rule over ``q`` (first = start state); returns the heights, mm."""
    h = heights(kin, plane, q)
    top = np.flatnonzero(h >= params.clearance_mm - 1e-3)
    assert top.size and np.all(h[top[0]: top[-1] + 1] >= params.clearance_mm - 1e-3)
    assert h.min() >= params.draw_height_mm - 1e-6
    return h


def assert_rule(kin, plane, params, q, a, b, tol: float = 1e-3) -> np.ndarray:
    """The move rule over ``q`` (first = the start state on plane point ``a``, last on ``b``),
    checked here from FK: straight along the normal up to the leg height above ``a`` and from it
    down onto ``b``, at or above the leg height in between, at or above the clearance farther
    than the radius from both ends, never below the contact; returns the heights, mm."""
    local = plane.to_plane(kin.fk(q)[:, :3, 3])
    h, xy = local[:, 2], local[:, :2]
    d_a, d_b = np.linalg.norm(xy - a, axis=1), np.linalg.norm(xy - b, axis=1)
    up = np.flatnonzero(h >= params.draw_height_mm + params.leg_height_mm - tol)
    assert up.size
    assert np.all(d_a[: up[0]] <= tol) and np.all(d_b[up[-1] + 1:] <= tol)
    assert np.all(h[up[0]: up[-1] + 1] >= params.draw_height_mm + params.leg_height_mm - tol)
    assert np.all(h[np.minimum(d_a, d_b) > params.clearance_radius_mm + tol] >= params.clearance_mm - tol)
    assert h.min() >= params.draw_height_mm - 1e-6
    return h


@pytest.mark.parametrize("radius_mm", [0.0, 2.0])
def test_transit_meets_its_boundary_states_and_keeps_the_rule(radius_mm: float) -> None:
    # radius 0: legs straight up to the clearance; 2 mm (default): legs of 1 mm, the travel's
    # own rise reaching the clearance within 2 mm of the ends
    kin, plane, params, planner = setup(clearance_radius_mm=radius_mm)
    a, b = (0.0, 0.0), (40.0, 25.0)
    qa, qb, move, q = plan_between(kin, plane, planner, a, b)
    np.testing.assert_allclose(q[-1], qb, atol=1e-9)
    assert move.duration_s == pytest.approx(len(move.q) * DT)
    # at rest at both ends: first and last differences vanish
    assert np.abs(q[1] - q[0]).max() < 1e-4 and np.abs(q[-1] - q[-2]).max() < 1e-4
    h = assert_rule(kin, plane, params, q, a, b)
    if radius_mm == 0.0:
        assert_clear(kin, plane, params, q)
    else:
        assert move.extra_lift_mm < 0.0  # legs below the clearance
        assert h.max() >= params.clearance_mm
    assert np.all(limit_ratios(q, DT, kin.model.limits.v_max, kin.model.limits.a_max, kin.model.limits.j_max) <= 1.0)


def test_blending_through_the_lifted_points_is_faster_than_stopping() -> None:
    kin, plane, _, blended = setup()
    *_, stopping = setup(blend_factors=(0.0,))
    a, b = (0.0, 0.0), (60.0, 0.0)
    qa, qb = q_at(kin, plane, a), q_at(kin, plane, b)
    fast = blended.plan(qa, qb, np.array(a), np.array(b))
    slow = stopping.plan(qa, qb, np.array(a), np.array(b))
    assert fast.blend > 0 and fast.duration_s < slow.duration_s


def test_a_dipping_travel_is_lifted_higher_never_accepted() -> None:
    # stopping at the lifted points, the travel is a straight joint line: from x=-30 to 30 it sags 9 mm
    kin, plane, params, planner = setup(sag=0.01, blend_factors=(0.0,))
    a, b = (-30.0, 0.0), (30.0, 0.0)
    qa, qb = q_at(kin, plane, a), q_at(kin, plane, b)
    move = planner.plan(qa, qb, np.array(a), np.array(b))
    assert move.extra_lift_mm >= 9.0 - params.clearance_step_mm
    h = heights(kin, plane, np.vstack([qa, move.q]))
    top = np.flatnonzero(h >= params.clearance_mm - 1e-3)
    assert np.all(h[top[0]: top[-1] + 1] >= params.clearance_mm - 1e-3)


def test_approach_from_home_and_return_to_home() -> None:
    kin, plane, params, planner = setup()
    home = kin.model.home_q  # 100 mm above the plane origin
    b = np.array([20.0, -10.0])
    qb = q_at(kin, plane, b)
    approach = planner.plan(home, qb, None, b)
    back = planner.plan(qb, home, b, None)
    np.testing.assert_allclose(approach.q[-1], qb, atol=1e-9)
    np.testing.assert_allclose(back.q[-1], home, atol=1e-9)
    for start, move in ((home, approach), (qb, back)):
        assert_clear(kin, plane, params, np.vstack([start, move.q]))


def test_legs_run_at_the_joint_limits_and_arrive_decelerating() -> None:
    # the gantry's legs are straight in joint space: no limit fit is needed, the vertical axis
    # is driven to its jerk limit, and the lift arrives at the top still rising, slowing down
    # (radius 0: this 1 mm hop would otherwise stay below the clearance, tests/test_move_rule.py)
    kin, plane, params, planner = setup(clearance_radius_mm=0.0)
    a, b = (0.0, 0.0), (1.0, 0.0)
    qa, qb, move, q = plan_between(kin, plane, planner, a, b)
    assert move.margins == (transitions._LEG_MARGIN, transitions._LEG_MARGIN)
    usage = ratios(kin, q)
    assert np.all(usage <= 1.0) and usage[2] > 0.99
    (up_blend, up_decel), _ = move.tops
    assert up_blend > 0 and up_decel > 0
    h = assert_clear(kin, plane, params, q)
    top = int(np.flatnonzero(h >= params.clearance_mm - 1e-3)[0])
    assert h[top] - h[top - 1] > 0 and h[top + 1] - 2 * h[top] + h[top - 1] < 0
    np.testing.assert_allclose(q[-1], qb, atol=1e-9)


def test_the_limit_fit_lowers_an_overshooting_leg(monkeypatch) -> None:
    # legs first planned 30 % over the joint limits: the fit must bring them back within
    monkeypatch.setattr(transitions, "_LEG_MARGIN", 1.3)
    kin, plane, params, planner = setup()
    a, b = (0.0, 0.0), (40.0, 25.0)
    qa, qb, move, q = plan_between(kin, plane, planner, a, b)
    assert max(move.margins) < 1.0
    assert np.all(ratios(kin, q) <= 1.0)
    assert_clear(kin, plane, params, q)
    np.testing.assert_allclose(q[-1], qb, atol=1e-9)
    assert np.abs(q[1] - q[0]).max() < 1e-4 and np.abs(q[-1] - q[-2]).max() < 1e-4


@pytest.mark.parametrize("bend", [0.01, -0.03])
def test_curved_leg_lines_keep_the_joint_limits(monkeypatch, bend: float) -> None:
    # a curved joint path adds q'' hdot^2 and 3 q'' hdot hddot to a leg's joint acceleration
    # and jerk: at the full margin that would overshoot, so the fit lowers the legs' margins
    # (legs arriving decelerating only: one arriving at zero acceleration may need no fit)
    monkeypatch.setattr(transitions, "_FAST_TOP_DECELERATIONS", ())
    kin = BentGantry(bend)
    plane = flat_plane()
    params = TrajectoryParams(clearance_radius_mm=0.0)  # legs to the clearance: long enough to bend
    planner = TransitPlanner(kin, plane, kin.model.limits, params)
    a, b = (0.0, 0.0), (30.0, -10.0)
    qa, qb, move, q = plan_between(kin, plane, planner, a, b)
    assert min(move.margins) < transitions._LEG_MARGIN
    assert np.all(ratios(kin, q) <= 1.0)
    h = assert_clear(kin, plane, params, q)
    top = np.flatnonzero(h >= params.clearance_mm - 1e-3)
    xy = plane.to_plane(kin.fk(q)[:, :3, 3])[:, :2]
    np.testing.assert_allclose(xy[: top[0]], np.broadcast_to(a, (top[0], 2)), atol=1e-6)
    np.testing.assert_allclose(xy[top[-1] + 1:], np.broadcast_to(b, (len(q) - top[-1] - 1, 2)), atol=1e-6)
    np.testing.assert_allclose(q[-1], qb, atol=1e-9)


def test_mirrored_tops_are_planned() -> None:
    # both legs on the gantry have the same joint gain: equal top states would hand ruckig a
    # vertical axis that ends in the mirror image of its start, which it cannot plan (radius 0:
    # legs to the clearance, as this 2 mm hop would otherwise stay below it)
    kin, plane, params, planner = setup(clearance_radius_mm=0.0)
    a, b = (0.0, 0.0), (2.0, 0.0)
    qa, qb = q_at(kin, plane, a), q_at(kin, plane, b)
    up = planner.line(np.array(a), qa, params.clearance_mm).leg(0.4, transitions._TOP_DECELERATION, 1.0)
    down = planner.line(np.array(b), qb, params.clearance_mm).leg(0.4, transitions._TOP_DECELERATION, 1.0)
    assert transitions._mirrored(up, down)
    move = planner.plan(qa, qb, np.array(a), np.array(b))
    assert move.blend > 0
    assert_clear(kin, plane, params, np.vstack([qa, move.q]))


@pytest.mark.parametrize("b", [(3.0, 1.0), (12.0, -7.0), (40.0, 25.0)])
def test_a_move_rounds_its_legs_and_travel_once(b) -> None:
    # legs and travel keep their time-optimal durations T1, T2, T3; the move is the one
    # rounding ceil((T1 + T2 + T3) / period), its first samples the lift leg's own, its last
    # the lower leg's own reversed (each on its grid from its bottom), the travel in between
    # stretched to fill the rest; within the limits at every sample and never slower than
    # rounding each part on its own
    kin, plane, params, planner = setup()
    a = (0.0, 0.0)
    qa, qb, move, q = plan_between(kin, plane, planner, a, b)
    top = params.clearance_mm + move.extra_lift_mm
    up = planner.line(np.array(a), qa, top).leg(*move.tops[0], move.margins[0])
    down = planner.line(np.array(b), qb, top).leg(*move.tops[1], move.margins[1])
    if transitions._mirrored(up, down):  # the gantry's legs have the same joint gain
        down = planner.line(np.array(b), qb, top).leg(move.tops[1][0], move.tops[1][1] + transitions._MIRROR_NUDGE,
                                                      move.margins[1])
    lim = kin.model.limits
    travel = plan_segment(up.top_position, down.top_position, lim.v_max * transitions._HEADROOM,
                          lim.a_max * transitions._HEADROOM, lim.j_max * transitions._HEADROOM, DT,
                          up.top_velocity, -down.top_velocity, up.top_acceleration, down.top_acceleration,
                          discrete=False)
    total = up.duration_s + travel.duration_s + down.duration_s
    assert len(move.q) == int(np.ceil(total / DT - 1e-9))
    assert len(move.q) <= sum(int(np.ceil(t / DT - 1e-9)) for t in (up.duration_s, travel.duration_s, down.duration_s))
    np.testing.assert_allclose(q[: len(up.q)], up.q, atol=1e-12)
    np.testing.assert_allclose(q[len(q) - len(down.q):], down.q[::-1], atol=1e-12)
    padded = np.vstack([q[:1], q[:1], q, q[-1:], q[-1:]])
    assert np.all(limit_ratios(padded, DT, lim.v_max, lim.a_max, lim.j_max) <= 1.0)
    assert_rule(kin, plane, params, q, np.array(a), np.array(b))
