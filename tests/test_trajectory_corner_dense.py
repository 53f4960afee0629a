"""The ``topp`` law and its limit fit on short, corner-dense contours (where the rest ramps at
both ends and the corners take most of the time) on both presets: inside the limits at every
sample (finite differences computed here, rest before and after) and within the deviation
budget."""

from __future__ import annotations

import numpy as np
import pytest

from planning.kinematics import Kinematics, load_robot
from planning.trajectory.drawing import ContourDrawer
from planning.trajectory.limits_fit import fit_contour
from planning.trajectory.params import TrajectoryParams
from test_trajectory_topp import distance_to_polyline, fd_usage



def star(cx: float, cy: float, arms: int, inner: float, outer: float) -> np.ndarray:
    """A closed star of ``arms`` points (2 ``arms`` sharp corners), mm, first point repeated."""
    ang = np.linspace(0.0, 2 * np.pi, 2 * arms, endpoint=False)
    r = np.where(np.arange(2 * arms) % 2 == 0, outer, inner)
    pts = np.column_stack([cx + r * np.cos(ang), cy + r * np.sin(ang)])
    return np.vstack([pts, pts[:1]])


@pytest.mark.parametrize("robot", ["paper-arm", "jaka-zu7"])
@pytest.mark.parametrize("size", [3.0, 8.0])
def test_a_corner_dense_contour_fits_at_every_sample(robot: str, size: float) -> None:
    """Stars of 16 corners a few mm across (the short, corner-dense contours the fit works on
    most): every sample's v, a and j inside the limits, rest before and after, and the drawn
    path within the deviation budget of the polyline."""
    model = load_robot(robot)
    kin = Kinematics(model)
    plane = model.default_work_plane
    params = TrajectoryParams()
    points = star(-5.0, 8.0, 8, 0.45 * size, size)
    drawer = ContourDrawer(kin, plane, model.limits, params)
    fitted = fit_contour(drawer, drawer.prepare(points, True, model.home_q), model.limits, params, "star")
    usage = fd_usage(fitted.sampled.q, model.limits)
    assert np.all(usage <= 1.0 + 1e-9), usage
    assert usage[2] > 0.9  # the corners' jerk binds: not slow by a margin
    xy = plane.to_plane(kin.fk(fitted.sampled.q)[:, :3, 3])[:, :2]
    assert distance_to_polyline(xy, points).max() <= 0.1
