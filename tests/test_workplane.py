"""WorkPlane: frame round trips, tool orientation, validation, dict round trip."""

from __future__ import annotations

import numpy as np
import pytest

from planning.errors import InvalidPlacementError
from planning.workplane import WorkPlane


def _tilted() -> WorkPlane:
    return WorkPlane.from_axes([400.0, -50.0, 120.0], [1.0, 0.2, 0.1], [0.3, -0.2, 1.0])


def test_axes_are_orthonormal_and_right_handed():
    r = _tilted().rotation
    assert np.allclose(r.T @ r, np.eye(3), atol=1e-12)
    assert np.isclose(np.linalg.det(r), 1.0)
    assert np.allclose(r[:, 2], np.array([0.3, -0.2, 1.0]) / np.linalg.norm([0.3, -0.2, 1.0]))


def test_to_base_and_back():
    wp = _tilted()
    rng = np.random.default_rng(0)
    xy = rng.uniform(-100, 100, (50, 2))
    h = rng.uniform(0, 30, 50)
    p = wp.to_base(xy, h)
    back = wp.to_plane(p)
    assert np.allclose(back[:, :2], xy, atol=1e-9) and np.allclose(back[:, 2], h, atol=1e-9)
    # independent: origin + x * X + y * Y + h * N
    want = wp.origin_mm + xy[:, :1] * wp.rotation[:, 0] + xy[:, 1:] * wp.rotation[:, 1] + h[:, None] * wp.rotation[:, 2]
    assert np.allclose(p, want, atol=1e-9)
    # distances on the plane are preserved
    assert np.isclose(np.linalg.norm(p[0] - p[1]) ** 2, np.sum((xy[0] - xy[1]) ** 2) + (h[0] - h[1]) ** 2)


def test_tool_points_into_the_plane():
    wp = _tilted()
    poses = wp.tool_poses(np.array([[10.0, 20.0], [0.0, 0.0]]), 5.0)
    assert poses.shape == (2, 4, 4)
    for t in poses:
        r = t[:3, :3]
        assert np.allclose(r[:, 2], -wp.normal) and np.allclose(r[:, 0], wp.rotation[:, 0])
        assert np.isclose(np.linalg.det(r), 1.0) and np.allclose(t[3], [0, 0, 0, 1])
    assert np.allclose(wp.to_plane(poses[:, :3, 3]), [[10, 20, 5], [0, 0, 5]])


def test_dict_round_trip():
    wp = _tilted()
    again = WorkPlane.from_dict(wp.to_dict())
    assert np.allclose(again.rotation, wp.rotation) and np.allclose(again.origin_mm, wp.origin_mm)
    axes = WorkPlane.from_dict({"origin_mm": [0, 0, 0], "x_axis": [0, 1, 0], "normal": [0, 0, 1]})
    assert np.allclose(axes.rotation[:, 1], [-1, 0, 0])


@pytest.mark.parametrize(
    "origin, rotation",
    [
        ([0, 0, 0], np.diag([1.0, 1.0, -1.0])),  # left-handed
        ([0, 0, 0], np.diag([1.0, 2.0, 1.0])),  # not orthonormal
        ([0, 0, np.nan], np.eye(3)),
        ([0, 0], np.eye(3)),
    ],
)
def test_invalid_planes_are_rejected(origin, rotation):
    with pytest.raises(InvalidPlacementError):
        WorkPlane(np.asarray(origin, float), rotation)


def test_degenerate_axes_are_rejected():
    with pytest.raises(InvalidPlacementError):
        WorkPlane.from_axes([0, 0, 0], [0, 0, 1], [0, 0, 2])
    with pytest.raises(InvalidPlacementError):
        WorkPlane.from_axes([0, 0, 0], [1, 0, 0], [0, 0, 0])
    with pytest.raises(InvalidPlacementError):
        WorkPlane.from_dict({"origin_mm": [0, 0, 0]})
