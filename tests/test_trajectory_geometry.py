"""Cartesian spline (method step 4) and the arc-length parameterisation."""

from __future__ import annotations

import numpy as np
import pytest

from planning.trajectory.cartesian import ContourPath, PolylineDistance, corner_indices
from planning.validation import point_polyline_distance


def circle(r: float = 10.0, n: int = 400) -> np.ndarray:
    th = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    pts = np.column_stack([r * np.cos(th), r * np.sin(th)])
    return np.vstack([pts, pts[:1]])


def pixel_square(side_px: int = 60, px: float = 0.2) -> np.ndarray:
    """Boundary pixel centres of a square, in drawing order, closed (first point repeated)."""
    s = np.arange(side_px)
    edges = [np.column_stack([s, np.zeros_like(s)]), np.column_stack([np.full_like(s, side_px), s]),
             np.column_stack([side_px - s, np.full_like(s, side_px)]), np.column_stack([np.zeros_like(s), side_px - s])]
    pts = np.vstack(edges).astype(float) * px
    return np.vstack([pts, pts[:1]])


def pixel_circle(r_mm: float = 8.0, px: float = 0.2) -> np.ndarray:
    """A staircase: the circle's points snapped to a pixel grid (duplicates removed)."""
    pts = np.round(circle(r_mm, 2000)[:-1] / px) * px
    keep = np.r_[True, np.any(np.diff(pts, axis=0) != 0, axis=1)]
    pts = pts[keep]
    return np.vstack([pts, pts[:1]])


def make(points: np.ndarray, **kw) -> ContourPath:
    opts = dict(smoothing_mm=0.3, spacing_mm=0.3, corner_scale_mm=0.6, corner_angle_deg=40.0, deviation_budget_mm=0.08)
    opts.update(kw)
    return ContourPath(points, True, **opts)


def test_spline_derivatives_match_finite_differences() -> None:
    path = make(circle())
    u = np.linspace(1.0, path.chord[-1] - 1.0, 500)
    h = 1e-4
    p_plus, p_minus, p0 = path.at_parameter(u + h), path.at_parameter(u - h), path.at_parameter(u)
    np.testing.assert_allclose(path.at_parameter(u, 1), (p_plus - p_minus) / (2 * h), atol=1e-6)
    np.testing.assert_allclose(path.at_parameter(u, 2), (p_plus - 2 * p0 + p_minus) / h**2, atol=1e-3)


def test_spline_passes_through_knots_and_is_natural() -> None:
    path = make(circle())
    np.testing.assert_allclose(path.at_parameter(path.chord), path.knots, atol=1e-9)
    np.testing.assert_allclose(path.at_parameter(path.chord[[0, -1]], 2), 0.0, atol=1e-9)


def test_arc_length_reparameterisation_has_unit_speed() -> None:
    path = make(circle(10.0))
    assert path.length_mm == pytest.approx(2 * np.pi * 10.0, rel=2e-3)
    s = np.linspace(0.0, path.length_mm, 20001)
    step = np.linalg.norm(np.diff(path.position(s), axis=0), axis=1) / np.diff(s)
    np.testing.assert_allclose(step, 1.0, atol=2e-4)
    np.testing.assert_allclose(path.position(np.array([0.0, path.length_mm])), circle()[[0, -1]], atol=1e-9)


def test_pixel_staircase_is_smoothed_within_the_budget() -> None:
    pts = pixel_circle()
    path = make(pts)
    x = path.position(np.linspace(0.0, path.length_mm, 5000))
    assert point_polyline_distance(x, pts).max() <= 0.08 + 1e-3
    # much smoother than a spline through every pixel: curvature stays near 1/R
    raw = make(pts, smoothing_mm=0.0, spacing_mm=0.01)
    def max_curv(p: ContourPath) -> float:
        u = np.linspace(0.5, p.chord[-1] - 0.5, 20000)
        d1, d2 = p.at_parameter(u, 1), p.at_parameter(u, 2)
        return float(np.max(np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / np.linalg.norm(d1, axis=1) ** 3))
    assert max_curv(path) < 0.3 * max_curv(raw)
    assert path.smoothing_mm > 0


def test_corners_are_found_and_rounded_within_the_budget() -> None:
    pts = pixel_square()
    corners = corner_indices(pts[:-1], True, 0.6, 40.0)
    np.testing.assert_allclose(np.sort(pts[corners], axis=0), np.sort(np.array([[0, 0], [12, 0], [12, 12], [0, 12]], float), axis=0))
    path = make(pts)
    x = path.position(np.linspace(0.0, path.length_mm, 8000))
    assert point_polyline_distance(x, pts).max() <= 0.08 + 1e-3
    curvature_radius = []
    for c in pts[corners]:
        if np.allclose(c, pts[0]):  # the entry (first = last point) stays exact
            assert np.min(np.linalg.norm(path.knots - c, axis=1)) < 1e-12
            continue
        gap = np.min(np.linalg.norm(x - c, axis=1))
        assert 0.01 < gap < 0.08 / np.sin(np.pi / 4) + 1e-3  # cut, but no further than the budget allows
        u = np.linspace(0.0, path.chord[-1], 20000)
        near = np.linalg.norm(path.at_parameter(u) - c, axis=1) < 0.5
        d1, d2 = path.at_parameter(u[near], 1), path.at_parameter(u[near], 2)
        curv = np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / np.linalg.norm(d1, axis=1) ** 3
        curvature_radius.append(1.0 / curv.max())
    assert min(curvature_radius) > 0.05  # a real blend, not a kink the tool must stop at



def test_fast_polyline_distance_matches_brute_force() -> None:
    rng = np.random.default_rng(1)
    poly = pixel_square()
    near = poly[rng.integers(0, len(poly), 400)] + rng.normal(0, 0.05, (400, 2))
    np.testing.assert_allclose(PolylineDistance(poly)(near), point_polyline_distance(near, poly), atol=1e-12)


def pixel_line(length_mm: float = 30.0, slope: float = 0.1, px: float = 0.2) -> np.ndarray:
    """A shallow straight line snapped to a pixel grid, there and back (a closed sliver)."""
    x = np.arange(0.0, length_mm, px / 4)
    pts = np.round(np.column_stack([x, slope * x]) / px) * px
    keep = np.r_[True, np.any(np.diff(pts, axis=0) != 0, axis=1)]
    return pts[keep]


def curvature_derivative_rms(p: ContourPath, margin_mm: float = 1.5) -> float:
    """RMS of dkappa/ds (1/mm^2) along the path, ``margin_mm`` from both ends, by differences."""
    s = np.linspace(margin_mm, p.length_mm - margin_mm, 20000)
    u = p.parameter(s)
    d1, d2 = p.at_parameter(u, 1), p.at_parameter(u, 2)
    kappa = (d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / np.linalg.norm(d1, axis=1) ** 3
    return float(np.sqrt(np.mean((np.diff(kappa) / np.diff(s)) ** 2)))


@pytest.mark.parametrize("width", [0.3, 1.2])
def test_staircase_circle_is_within_budget_with_exact_ends(width: float) -> None:
    pts = pixel_circle(6.0, 0.167)
    path = make(pts, smoothing_mm=width)
    x = path.position(np.linspace(0.0, path.length_mm, 20000))
    assert point_polyline_distance(x, pts).max() <= 0.08 + 1e-3
    assert path.deviation_mm <= 0.08
    np.testing.assert_array_equal(path.knots[0], pts[0])
    np.testing.assert_array_equal(path.knots[-1], pts[-1])  # closed: ends on its first point
    assert 0 < len(path.smoothing_profile_mm) <= len(pts)
    assert np.all((path.smoothing_profile_mm >= 0) & (path.smoothing_profile_mm <= width + 1e-12))


def test_open_staircase_line_ends_exact_and_within_budget() -> None:
    pts = pixel_line(px=0.1)  # half a pixel below the budget: the staircase can be ironed out
    path = ContourPath(pts, False, smoothing_mm=1.2, spacing_mm=0.3, corner_scale_mm=0.6,
                       corner_angle_deg=40.0, deviation_budget_mm=0.08)
    np.testing.assert_allclose(path.position(np.array([0.0, path.length_mm])), pts[[0, -1]], atol=1e-9)
    x = path.position(np.linspace(0.0, path.length_mm, 20000))
    assert point_polyline_distance(x, pts).max() <= 0.08 + 1e-3
    # the staircase is gone: the line is nearly straight everywhere away from its ends
    assert curvature_derivative_rms(path) < 0.5


def test_local_smoothing_is_wide_on_runs_and_keeps_corners_within_budget() -> None:
    pts = pixel_square(60, 0.167)
    path = make(pts, smoothing_mm=1.2)
    x = path.position(np.linspace(0.0, path.length_mm, 20000))
    assert point_polyline_distance(x, pts).max() <= 0.08 + 1e-3
    # wide in the middle of the straight sides (not halved for the whole contour)
    assert np.median(path.smoothing_profile_mm) >= 0.6
    corners = corner_indices(pts[:-1], True, 0.6, 40.0)
    assert len(corners) == 4
    for c in pts[corners]:
        gap = np.min(np.linalg.norm(x - c, axis=1))
        assert gap < 0.08 / np.sin(np.pi / 4) + 1e-3


def test_pixel_circle_is_smoother_than_a_single_narrow_width() -> None:
    # dkappa/ds (what joint jerk grows with, ~ v^3 dkappa/ds) on a pixelated circle: the local,
    # bias-corrected smoothing at a wide width beats the narrow width everywhere, by far
    pts = pixel_circle(10.0, 0.167)
    narrow = make(pts, smoothing_mm=0.15)
    wide = make(pts, smoothing_mm=1.2)
    assert curvature_derivative_rms(wide) < 0.5 * curvature_derivative_rms(narrow)
    for p in (narrow, wide):
        x = p.position(np.linspace(0.0, p.length_mm, 20000))
        assert point_polyline_distance(x, pts).max() <= 0.08 + 1e-3
