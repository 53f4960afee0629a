"""Lift / travel / lower moves: boundary states, clearance, dips fixed, blending."""

from __future__ import annotations

import numpy as np
import pytest

from planning.trajectory import TrajectoryParams
from planning.trajectory.differences import limit_ratios
from planning.trajectory.transitions import TransitPlanner
from test_trajectory_support import GantryKinematics, flat_plane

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


def test_transit_meets_its_boundary_states_and_keeps_clearance() -> None:
    kin, plane, params, planner = setup()
    a, b = (0.0, 0.0), (40.0, 25.0)
    qa, qb = q_at(kin, plane, a), q_at(kin, plane, b)
    move = planner.plan(qa, qb, np.array(a), np.array(b))
    q = np.vstack([qa, move.q])
    np.testing.assert_allclose(q[-1], qb, atol=1e-9)
    assert move.duration_s == pytest.approx(len(move.q) * DT)
    # at rest at both ends: first and last differences vanish
    assert np.abs(q[1] - q[0]).max() < 1e-4 and np.abs(q[-1] - q[-2]).max() < 1e-4
    h = heights(kin, plane, q)
    top = np.flatnonzero(h >= params.clearance_mm - 1e-3)
    assert top.size and np.all(h[top[0]: top[-1] + 1] >= params.clearance_mm - 1e-3)
    assert h.min() >= -1e-6
    # lift and lower legs are straight along the normal above the exit / entry
    xy = plane.to_plane(kin.fk(q)[:, :3, 3])[:, :2]
    np.testing.assert_allclose(xy[: top[0]], np.broadcast_to(a, (top[0], 2)), atol=1e-6)
    np.testing.assert_allclose(xy[top[-1] + 1:], np.broadcast_to(b, (len(q) - top[-1] - 1, 2)), atol=1e-6)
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
        h = heights(kin, plane, np.vstack([start, move.q]))
        top = np.flatnonzero(h >= params.clearance_mm - 1e-3)
        assert np.all(h[top[0]: top[-1] + 1] >= params.clearance_mm - 1e-3)
