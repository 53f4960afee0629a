"""Each step of the Cartesian stage (planning/trajectory/cartesian.py) alone, against its
docstring's guarantee, checked with independent references (brute-force distances from
planning.validation, closed-form Bezier geometry, finite differences)."""

from __future__ import annotations

import numpy as np
import pytest

from planning.errors import TrajectoryError
from planning.trajectory import cartesian as C
from planning.validation import point_polyline_distance

BUDGET = 0.08


def staircase_circle(r_mm: float = 6.0, px: float = 0.25) -> np.ndarray:
    """A circle snapped to a pixel grid, consecutive repeats removed, closed (first repeated)."""
    th = np.linspace(0.0, 2 * np.pi, 3000, endpoint=False)
    pts = np.round(np.column_stack([r_mm * np.cos(th), r_mm * np.sin(th)]) / px) * px
    pts = pts[np.r_[True, np.any(np.diff(pts, axis=0) != 0, axis=1)]]
    if (pts[-1] == pts[0]).all():
        pts = pts[:-1]
    return np.vstack([pts, pts[:1]])


def square(side: float = 10.0, step: float = 0.25) -> np.ndarray:
    """A square traced every ``step`` mm from its corner (0, 0), closed."""
    s = np.arange(0.0, side, step)
    z = np.zeros_like(s)
    pts = np.vstack([np.column_stack([s, z]), np.column_stack([z + side, s]),
                     np.column_stack([side - s, z + side]), np.column_stack([z, side - s])])
    return np.vstack([pts, pts[:1]])


def test_clean_points_drops_coincident_steps_only() -> None:
    pts = np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [1.0, 1e-12], [1.0, 1.0], [0.0, 0.0]])
    out = C.clean_points(pts)
    np.testing.assert_array_equal(out, pts[[0, 2, 4, 5]])
    assert (np.linalg.norm(np.diff(out, axis=0), axis=1) > C.MIN_POINT_STEP_MM).all()
    with pytest.raises(TrajectoryError, match="nothing to draw"):
        C.clean_points(np.zeros((4, 2)))


def test_find_corners_finds_the_square_corners_inside_the_chain() -> None:
    pts = square()
    corners = C.find_corners(pts, True, 0.6, 40.0)
    # the corner at the start/end is the chain's cut, not an interior corner
    np.testing.assert_allclose(pts[corners.indices], [[10, 0], [10, 10], [0, 10]])
    np.testing.assert_allclose(np.degrees(corners.turns_rad), 90.0, atol=1e-6)
    assert corners.cuts[0] == 0 and corners.cuts[-1] == len(pts) - 1
    assert (np.diff(corners.cuts) > 0).all()
    assert C.find_corners(staircase_circle(8.0, 0.1), True, 0.6, 40.0).indices.size == 0  # jaggies are not corners


def test_smoothing_ladder_halves_down_to_the_floor() -> None:
    np.testing.assert_allclose(C.smoothing_ladder(0.6), [0.0, 0.0375, 0.075, 0.15, 0.3, 0.6])
    assert C.smoothing_ladder(0.01).tolist() == [0.0]
    widths = C.smoothing_ladder(0.33)
    assert widths[0] == 0 and (np.diff(widths) > 0).all() and widths[1] >= C.MIN_SMOOTHING_MM


def test_smoothed_chains_keep_straight_runs_and_allow_only_what_stays_in_budget() -> None:
    pts = staircase_circle()
    corners = C.find_corners(pts, True, 0.6, 40.0)
    widths = C.smoothing_ladder(0.6)
    smoothed = C.smoothed_chains(pts, corners.cuts, widths, C.PolylineDistance(pts), BUDGET)
    assert smoothed.chains.shape == (len(widths), len(pts), 2) and smoothed.top == len(widths) - 1
    np.testing.assert_array_equal(smoothed.chains[0], pts)
    # guarantee: at its allowed level and every narrower one, each point is within the budget
    # (reference: brute-force point-to-polyline distance)
    for k in range(1, smoothed.top + 1):
        where = smoothed.allowed >= k
        d = point_polyline_distance(smoothed.chains[k][where], pts)
        assert d.max() <= BUDGET + 1e-9
    assert smoothed.allowed.mean() > 2  # the staircase is smoothed, not left alone
    # a straight run stays straight with pinned ends (point reflection)
    line = np.column_stack([np.linspace(0, 10, 41), np.linspace(0, 5, 41)])
    flat = C.smoothed_chains(line, np.array([0, 40]), widths, C.PolylineDistance(line), BUDGET)
    np.testing.assert_allclose(flat.chains, np.broadcast_to(line, flat.chains.shape), atol=1e-9)


def test_level_field_never_exceeds_allowed_and_spreads_a_dip() -> None:
    allowed = np.full(201, 5.0)
    allowed[100] = 1.0
    field = C.level_field(allowed, False, radius=10)
    assert (field <= allowed + 1e-12).all()
    assert field[100] == pytest.approx(1.0)
    assert (field[91:110] < 5.0 - 1.0).all()  # the minimum reaches +-radius, then the Gaussian
    assert (np.diff(field[100:125]) >= -1e-12).all() and (np.diff(field[76:101]) <= 1e-12).all()
    assert (field[:80] == 5.0).all() and (field[121:] == 5.0).all()  # ... and no farther
    ring = C.level_field(np.r_[allowed[:-1], allowed[:1]], True, radius=10)
    assert ring[0] == ring[-1]


def test_blended_chain_interpolates_between_neighbouring_widths() -> None:
    pts = staircase_circle()
    widths = C.smoothing_ladder(0.6)
    smoothed = C.smoothed_chains(pts, np.array([0, len(pts) - 1]), widths, C.PolylineDistance(pts), BUDGET)
    n = len(pts)
    np.testing.assert_allclose(C.blended_chain(smoothed, np.full(n, 2.0)), smoothed.chains[2])
    np.testing.assert_allclose(C.blended_chain(smoothed, np.full(n, float(smoothed.top))), smoothed.chains[-1])
    np.testing.assert_allclose(C.blended_chain(smoothed, np.full(n, 2.5)),
                               0.5 * (smoothed.chains[2] + smoothed.chains[3]))
    np.testing.assert_array_equal(C.blended_chain(smoothed, np.zeros(n)), pts)


def test_corner_cut_back_puts_the_bezier_middle_at_the_blend_distance() -> None:
    pts = square()
    corners = C.find_corners(pts, True, 0.6, 40.0)
    blend = np.full(3, 0.05)
    cut = C.corner_cut_backs(pts, corners, blend, 0.6)
    np.testing.assert_allclose(cut, 4 * 0.05 / np.sin(np.pi / 2))
    # reference: the quadratic Bezier a -> corner -> b at u = 1/2, distance to the corner's legs
    c = np.array([10.0, 0.0])
    a, b = c - [cut[0], 0.0], c + [0.0, cut[0]]
    mid = 0.25 * a + 0.5 * c + 0.25 * b
    assert min(abs(mid[1]), abs(mid[0] - 10.0)) == pytest.approx(0.05)
    # never more than the reach: the runs' fraction and the corner scale
    assert (C.corner_cut_backs(pts, corners, np.full(3, 10.0), 0.6) <= 0.6 + 1e-12).all()


def test_spaced_knots_guarantee_the_minimum_step_and_exact_ends() -> None:
    rng = np.random.default_rng(3)
    knots = np.cumsum(rng.normal(0, 0.2, (400, 2)), axis=0)
    knots[50] = knots[49]                      # coincident
    knots[120] = knots[119] + 1e-6             # nearly coincident
    knots[200:205] = knots[199]                # a run of repeats
    knots[-2] = knots[-1] + 1e-4               # next to the end
    out = C.spaced_knots(knots)
    assert (np.linalg.norm(np.diff(out, axis=0), axis=1) >= C.MIN_KNOT_STEP_MM).all()
    np.testing.assert_array_equal(out[[0, -1]], knots[[0, -1]])
    # a subsequence in order
    idx = [int(np.flatnonzero((knots == k).all(axis=1))[0]) for k in out]
    assert idx == sorted(idx)
    good = np.column_stack([np.arange(10.0), np.zeros(10)])
    assert C.spaced_knots(good) is good
    with pytest.raises(TrajectoryError, match="smallest drawable feature"):
        C.spaced_knots(np.array([[0.0, 0.0], [1e-3, 0.0], [0.0, 1e-3], [0.0, 0.0]]))


def test_contour_knots_end_exactly_and_follow_the_spacing() -> None:
    pts = square()
    corners = C.find_corners(pts, True, 0.6, 40.0)
    cut = C.corner_cut_backs(pts, corners, np.full(3, 0.05), 0.6)
    knots = C.contour_knots(pts, pts, corners, cut, 0.3)
    np.testing.assert_array_equal(knots[0], pts[0])
    np.testing.assert_array_equal(knots[-1], pts[-1])
    step = np.linalg.norm(np.diff(knots, axis=0), axis=1)
    assert step.min() >= C.MIN_KNOT_STEP_MM and step.max() <= 0.3 + 1e-9
    # the blends stay within their distance of the square (reference: brute force)
    assert point_polyline_distance(knots, pts).max() <= 0.05 + 1e-9


def test_natural_spline_interpolates_with_zero_end_curvature() -> None:
    knots = np.column_stack([np.linspace(0, 10, 30), np.sin(np.linspace(0, 3, 30))])
    chord, spline = C.natural_spline(knots)
    assert chord[0] == 0 and (np.diff(chord) > 0).all()
    np.testing.assert_allclose(spline(chord), knots, atol=1e-12)
    np.testing.assert_allclose(spline(chord[[0, -1]], 2), 0.0, atol=1e-9)


def test_narrow_at_violations_lowers_levels_only_near_the_violation() -> None:
    pts = square()
    n = len(pts)
    corners = C.find_corners(pts, True, 0.6, 40.0)
    state = C._Refinement(np.full(n, 4.0), np.full(3, 0.064))
    level = np.full(n, 3.0)
    dev = np.array([0.01, 0.2, 0.01])
    seg = np.array([5, 20, 100])  # the violation is at segment 20 (x = 5 mm on the first side)
    fit = C.KnotFit(pts, level, np.zeros(3), dev, seg)
    arc = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))]
    assert C.narrow_at_violations(state, fit, corners, True, arc, near=2, budget_mm=BUDGET)
    assert (state.allowed[18:23] == 2.0).all()
    assert (np.delete(state.allowed, range(18, 23)) == 4.0).all()
    np.testing.assert_array_equal(state.blend_mm, 0.064)  # smoothing still wide: blends kept
    # nothing left to narrow and no blend: refining cannot help
    stuck = C._Refinement(np.zeros(n), np.zeros(3))
    assert not C.narrow_at_violations(stuck, C.KnotFit(pts, np.zeros(n), np.zeros(3), dev, seg),
                                      corners, True, arc, near=2, budget_mm=BUDGET)


def test_fit_contour_and_uniform_fallback_keep_the_budget() -> None:
    pts = staircase_circle()
    corners = C.find_corners(pts, True, 0.6, 40.0)
    distance = C.PolylineDistance(pts)
    smoothed = C.smoothed_chains(pts, corners.cuts, C.smoothing_ladder(0.6), distance, BUDGET)
    kw = dict(smoothing_mm=0.6, spacing_mm=0.3, corner_scale_mm=0.6, budget_mm=BUDGET)
    best = C.fit_contour(pts, True, corners, smoothed, distance, **kw)
    assert best.worst_mm <= BUDGET
    # reference: dense brute-force distance of the final spline to the polyline
    chord, spline = C.natural_spline(best.knots)
    dense = spline(np.linspace(0, chord[-1], 20000))
    assert point_polyline_distance(dense, pts).max() <= BUDGET + 2e-3
    # the fallback never returns a worse fit than it is given
    bad = C.KnotFit(best.knots, best.level, best.cut_back, np.array([1.0]), np.array([0]))
    out = C.uniform_fallback(bad, pts, corners, smoothed, distance, **kw)
    assert out is not bad and out.worst_mm < 0.1
    assert C.uniform_fallback(best, pts, corners, smoothed, distance, **kw).worst_mm <= best.worst_mm


def test_contour_path_survives_spurs_and_retraces_uncleaned() -> None:
    """The knot step alone (without planning.cleaning) keeps CubicSpline's precondition: a
    pixel square with a one-pixel spur and a two-pixel out-and-back hair used to crash with
    "`x` must be strictly increasing"."""
    px = 0.375
    side = [(i, 0) for i in range(20)] + [(20, j) for j in range(20)]
    side += [(20 - i, 20) for i in range(20)] + [(0, 20 - j) for j in range(20)]
    chain = side[:10] + [(10, -1), (10, 0)] + side[10:30] + [(21, 10), (22, 10), (21, 10), (20, 10)] + side[31:]
    pts = np.array(chain, dtype=float) * px
    pts = np.vstack([pts, pts[:1]])
    path = C.ContourPath(pts, True, smoothing_mm=0.6, spacing_mm=0.3, corner_scale_mm=0.6,
                         corner_angle_deg=40.0, deviation_budget_mm=BUDGET)
    assert (np.diff(path.chord) >= C.MIN_KNOT_STEP_MM).all()
    assert np.isfinite(path.length_mm) and path.length_mm > 0
