"""The junction from a move onto a contour is checked as it will be streamed: the contour's limit
fit runs its stencils over the last samples of the move that lowers onto it (bench contours on
both presets, the finite differences computed here), and a split tour is the plan of one
process."""

from __future__ import annotations

import numpy as np
import pytest

from planning.kinematics import Kinematics, load_robot
from planning.contour import Contour
from planning.trajectory import build_trajectory
from planning.trajectory.drawing import ContourDrawer
from planning.trajectory.limits_fit import fit_contour
from planning.trajectory.params import TrajectoryParams
from planning.trajectory.transitions import TransitPlanner
from test_trajectory_support import in_order
from test_trajectory_topp import square, zigzag

DT = 0.008


def worst(q: np.ndarray, limits) -> float:
    """Worst |v|/v_max, |a|/a_max, |j|/j_max over uniform samples q, by plain differences."""
    out = 0.0
    for order, lim in ((1, limits.v_max), (2, limits.a_max), (3, limits.j_max)):
        out = max(out, float((np.abs(np.diff(q, order, axis=0)) / DT**order / lim).max()))
    return out


@pytest.mark.parametrize("robot", ["paper-arm", "jaka-zu7"])
def test_a_contour_fits_on_the_samples_of_the_move_onto_it(robot: str) -> None:
    model = load_robot(robot)
    kin = Kinematics(model)
    plane = model.default_work_plane
    params = TrajectoryParams()
    drawer = ContourDrawer(kin, plane, model.limits, params)
    mover = TransitPlanner(kin, plane, model.limits, params)
    first, second = zigzag(5.0, -10.0), square(-10.0, 5.0, 3.0)
    # the first contour as the planner draws it, then the move off it onto the second
    prep1 = drawer.prepare(first, False, model.home_q)
    drawn1 = fit_contour(drawer, prep1, model.limits, params, "first")
    prep2 = drawer.prepare(second, True, prep1.q_raw[-1])
    move = mover.plan(prep1.q_raw[-1], prep2.q_raw[0], first[-1], second[0])
    lead_in = np.vstack([np.repeat(prep1.q_raw[-1][None], 3, axis=0), move.q[:-1]])[-3:]
    fitted = fit_contour(drawer, prep2, model.limits, params, "second", lead_in=lead_in)
    stream = np.vstack([np.repeat(drawn1.sampled.q[:1], 3, axis=0), drawn1.sampled.q, move.q, fitted.sampled.q[1:],
                        np.repeat(fitted.sampled.q[-1:], 3, axis=0)])
    assert worst(stream, model.limits) <= 1.0 + 1e-9
    # the contour's fit saw the move: its stencils over the move's tail are inside the limits
    head = np.vstack([lead_in, fitted.sampled.q[:4]])
    assert worst(head, model.limits) <= 1.0 + 1e-9


@pytest.mark.parametrize("robot", ["paper-arm", "jaka-zu7"])
def test_a_split_tour_is_the_plan_of_one_process(robot: str) -> None:
    """The second half's first move is planned in the forked process from rest; the seam check
    makes the joined plan the one a single process makes, sample for sample."""
    model = load_robot(robot)
    kin = Kinematics(model)
    plane = model.default_work_plane
    shapes = [(square(-40.0 + 14.0 * k, 8.0 * (k % 2), 4.0), True) if k % 2 else (zigzag(-40.0 + 14.0 * k, -10.0), False)
              for k in range(7)]
    contours = [Contour(pts[:-1] if closed else pts, closed) for pts, closed in shapes]
    plans = [build_trajectory(contours, in_order(len(contours)), kin, plane, TrajectoryParams(workers=w), model.home_q)
             for w in (1, 2)]
    assert np.array_equal(plans[0].q, plans[1].q)
