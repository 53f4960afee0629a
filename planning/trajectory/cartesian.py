"""Cartesian geometry of one contour: natural cubic spline, arc-length parameterisation.

Method step 4. The spline runs in the work-plane frame (x, y mm) through knots taken from the
contour's points in drawing order, parameterised by accumulated chord length u (mm) between
knots; the arc length s (mm) along the spline is tabled against u so the tool can be placed at
any arc length (speed |dP/ds| = 1 mm/mm).

Knots. A picture contour is a chain of pixel centres: a staircase whose every step is a corner.
A spline through all of them wiggles at pixel frequency, and every wiggle is joint jerk (~ v^3
dkappa/ds). So:

1. Corners: a turn of more than ``corner_angle_deg`` between the chords to the points
   ``corner_scale_mm`` before and after a point (a local maximum) marks a real corner. The
   runs between corners are smoothed apart (step 2), and each corner is rounded by a quadratic
   Bezier blend: the runs are cut back by T from the corner and joined by the Bezier with the
   corner as control point, whose largest distance from the two legs (at its middle) is
   T sin(turn) / 4 = the blend's share of the budget (``_BLEND_SHARE`` x ``deviation_budget_mm``,
   halved corner by corner where step 3 needs it), T at most ``_BLEND_MAX_FRACTION`` of either
   run and ``corner_scale_mm``. An exact corner would make the tool all but stop there; the
   blend lets it turn at a finite speed.
2. Between corners (the contour's first = last point counts as one) the points are smoothed
   along the chain, each run apart with its ends pinned by point reflection (straight runs stay
   straight right up to the corner), by a bias-corrected Gaussian ("twicing", 2 G - G G: it
   damps the pixel staircase like a Gaussian but hardly shrinks curves). The width is LOCAL:
   the chain is smoothed at a ladder of widths (``smoothing_mm`` halved down to
   ``_MIN_SMOOTHING_MM``, and none), each point gets a continuous level in that ladder, and its
   smoothed point is interpolated between the two neighbouring widths. A point's level starts
   at the widest width whose smoothed point (and every narrower one's) keeps within
   ``_PRECHECK_SHARE`` of the budget; the level field is then made smooth along the chain (a
   minimum over +-``_LEVEL_RADIUS_MM``, then a Gaussian truncated there, so it never exceeds
   any point's allowance) - wide on straight and gentle runs, narrow only where a corner or a
   tight curve needs it. The blended chain is resampled every ``knot_spacing_mm`` of arc length
   per run and joined by the blends.
3. The natural cubic spline through those knots must stay within ``deviation_budget_mm`` of
   the ORIGINAL polyline (dense check, refined around its peaks). Where it does not, the levels
   within ``_VIOLATION_RADIUS_MM`` of the offending points drop by one width (elsewhere the
   contour keeps its smoothing), and once they are (nearly) unsmoothed the blends of the nearby
   corners are halved; the knots are rebuilt, at most ``_MAX_REFINEMENTS`` fits, the one with
   the smallest deviation wins.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.ndimage import gaussian_filter1d, maximum_filter1d, minimum_filter1d
from scipy.spatial import cKDTree

_TABLE_SUBDIVISIONS = 8
"""Arc-length table points per knot interval (Simpson's rule on each sub-interval)."""
_CHECK_STEP_MM = 0.1
"""Spacing of the dense spline samples checked against the deviation budget, mm."""
_CHECK_REFINE = 5
"""Around each peak of the dense check, samples this many times denser (twice)."""
_MIN_SMOOTHING_MM = 0.02
"""Below this Gaussian width the points are used unsmoothed (and corners kept exactly), mm."""
_BLEND_SHARE = 0.8
"""Share of the deviation budget a corner blend may use (before step 3 halves it)."""
_BLEND_MAX_FRACTION = 0.4
"""Largest cut-back of a corner blend as a fraction of either adjacent run's length."""
_LADDER_RATIO = 0.5
"""Ratio of consecutive widths of the smoothing ladder (widest = ``smoothing_mm``)."""
_PRECHECK_SHARE = 1.0
"""Share of the deviation budget a point smoothed at a width may use for that width to be
allowed there at first (the spline check decides)."""
_LEVEL_RADIUS_MM = 0.5
"""Reach of the level field's minimum filter (and of its Gaussian's truncation), mm."""
_VIOLATION_RADIUS_MM = 0.25
"""The smoothing is narrowed within this arc length of a point where the spline is too far, mm."""
_MAX_REFINEMENTS = 12
"""Most spline fits per contour."""


def _dedupe(points: np.ndarray) -> np.ndarray:
    keep = np.r_[True, np.linalg.norm(np.diff(points, axis=0), axis=1) > 1e-9]
    return points[keep]


def turn_angles(points: np.ndarray, closed: bool, scale_mm: float) -> np.ndarray:
    """(n,) turn (degrees, 0..180) at each point of ``points`` (n, 2) mm between the chords to the
    points ``scale_mm`` of arc length before and after it (0 within ``scale_mm`` of an open end)."""
    n = len(points)
    ring = np.vstack([points, points[:1]]) if closed else points
    d = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(ring, axis=0), axis=1))]
    total = d[-1]
    at = d[:n]
    def point_at(x: np.ndarray) -> np.ndarray:
        x = np.mod(x, total) if closed else np.clip(x, 0.0, total)
        return np.column_stack([np.interp(x, d, ring[:, 0]), np.interp(x, d, ring[:, 1])])
    before = points - point_at(at - scale_mm)
    after = point_at(at + scale_mm) - points
    turn = np.degrees(np.abs(np.arctan2(before[:, 0] * after[:, 1] - before[:, 1] * after[:, 0],
                                        (before * after).sum(axis=1))))
    if not closed:
        turn[(at < scale_mm) | (at > total - scale_mm)] = 0.0
    return turn


def corner_indices(points: np.ndarray, closed: bool, scale_mm: float, angle_deg: float) -> np.ndarray:
    """Indices (sorted) of the points of ``points`` (n, 2) mm that are real corners.

    The turn at a point is :func:`turn_angles` at ``scale_mm``, so pixel jaggies (shorter than the
    scale) do not count; a corner is a local maximum of the turn above ``angle_deg`` (one per
    ``scale_mm`` at most).
    """
    n = len(points)
    if n < 3:
        return np.zeros(0, dtype=np.intp)
    turn = turn_angles(points, closed, scale_mm)
    total = float(np.sum(np.linalg.norm(np.diff(np.vstack([points, points[:1]]) if closed else points, axis=0), axis=1)))
    window = max(int(round(scale_mm / max(total / n, 1e-9))), 1)
    padded = np.r_[turn[-window:], turn, turn[:window]] if closed else np.r_[np.zeros(window), turn, np.zeros(window)]
    local_max = turn >= np.max(np.lib.stride_tricks.sliding_window_view(padded, 2 * window + 1), axis=1)
    return np.flatnonzero(local_max & (turn > angle_deg))


def _smooth_runs(points: np.ndarray, cuts: np.ndarray, sigma_pts: float) -> np.ndarray:
    """Gaussian smoothing (``sigma_pts`` in points) of every run ``points[cuts[r]:cuts[r+1] + 1]``
    of the chain ``points`` (n, 2) apart, each run's ends pinned by point reflection (the run is
    extended past both ends by its odd reflection, repeated as often as the kernel needs, so a
    straight run stays straight up to its ends). All runs in one filter call."""
    if sigma_pts <= 0:
        return points.copy()
    pad = 2 * (int(4.0 * sigma_pts + 0.5) + 1)  # two passes of a kernel truncated at 4 sigma
    starts, ends = cuts[:-1], cuts[1:]
    m = ends - starts
    size = m + 1 + 2 * pad
    offset = np.r_[0, np.cumsum(size)[:-1]]
    run = np.repeat(np.arange(len(m)), size)
    t = np.arange(size.sum()) - offset[run] - pad  # index within the run, -pad .. m + pad
    mr = m[run]
    q = np.floor_divide(t, 2 * mr)
    r = t - 2 * mr * q
    back = r > mr
    x0, xm = points[starts][run], points[ends][run]
    val = points[starts[run] + np.where(back, 2 * mr - r, r)]
    val = np.where(back[:, None], 2 * xm - val, val) + (2 * q)[:, None] * (xm - x0)
    once = gaussian_filter1d(val, sigma_pts, axis=0, mode="nearest")
    out = 2.0 * once - gaussian_filter1d(once, sigma_pts, axis=0, mode="nearest")  # twicing
    inside = (t >= 0) & (t <= mr)
    smoothed = np.empty_like(points)
    smoothed[starts[run[inside]] + t[inside]] = out[inside]
    smoothed[cuts] = points[cuts]
    return smoothed


def _assemble_knots(chain: np.ndarray, cuts: np.ndarray, corner_points: np.ndarray,
                    cut_back: np.ndarray, spacing_mm: float) -> np.ndarray:
    """Knots from the smoothed chain (n, 2) whose runs meet at ``cuts`` (0, corners.., n - 1):
    each run, cut back by ``cut_back`` (one per interior cut) at its corner ends, resampled every
    ~``spacing_mm`` of arc length; a quadratic Bezier with the corner as control point (from
    ``corner_points``) joins the cut ends where the cut-back is positive."""
    arc = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(chain, axis=0), axis=1))]
    lo = arc[cuts[:-1]] + np.r_[0.0, cut_back]
    hi = arc[cuts[1:]] - np.r_[cut_back, 0.0]
    n = np.maximum(np.ceil((hi - lo) / spacing_mm), 1).astype(np.intp)
    run = np.repeat(np.arange(len(n)), n + 1)
    j = np.arange(run.size) - np.repeat(np.r_[0, np.cumsum(n + 1)[:-1]], n + 1)
    at = lo[run] + (hi - lo)[run] * (j / n[run])
    keep = (j > 0) | (run == 0) | (np.r_[1.0, cut_back][run] > 0)  # exact corner: shared point
    at, run, j = at[keep], run[keep], j[keep]
    parts_x = [np.interp(at, arc, chain[:, 0])]
    parts_y = [np.interp(at, arc, chain[:, 1])]
    key = [2 * run * 1.0 + j / (n[run] + 1.0)]
    blend = np.flatnonzero(cut_back > 0)
    if blend.size:
        a = np.column_stack([np.interp(hi[blend], arc, chain[:, 0]), np.interp(hi[blend], arc, chain[:, 1])])
        b = np.column_stack([np.interp(lo[blend + 1], arc, chain[:, 0]), np.interp(lo[blend + 1], arc, chain[:, 1])])
        c = corner_points[blend]
        nb = np.maximum(np.ceil((np.linalg.norm(c - a, axis=1) + np.linalg.norm(b - c, axis=1)) / spacing_mm), 2).astype(np.intp)
        which = np.repeat(np.arange(blend.size), nb - 1)
        k = np.arange(which.size) - np.repeat(np.r_[0, np.cumsum(nb - 1)[:-1]], nb - 1) + 1
        u = (k / nb[which])[:, None]
        pts = (1 - u) ** 2 * a[which] + 2 * u * (1 - u) * c[which] + u**2 * b[which]
        parts_x.append(pts[:, 0])
        parts_y.append(pts[:, 1])
        key.append(2 * blend[which] + 1.0 + u[:, 0] * 0.5)
    order = np.argsort(np.concatenate(key), kind="stable")
    return np.column_stack([np.concatenate(parts_x), np.concatenate(parts_y)])[order]


class PolylineDistance:
    """Fast distance from points to a fixed polyline: nearest segments via a k-d tree over points
    inserted every ``probe_mm`` along it (each tagged with its segment)."""

    def __init__(self, polyline: np.ndarray, probe_mm: float = 0.25) -> None:
        a = polyline[:-1]
        ab = np.diff(polyline, axis=0)
        ab2 = np.maximum((ab**2).sum(axis=1), 1e-300)
        self.ax, self.ay = a[:, 0].copy(), a[:, 1].copy()
        self.bx, self.by = ab[:, 0].copy(), ab[:, 1].copy()
        self.inv_ab2 = 1.0 / ab2
        n = np.maximum(np.ceil(np.sqrt(ab2) / probe_mm), 1).astype(int)
        seg = np.repeat(np.arange(len(a)), n)
        frac = np.concatenate([np.arange(k) / k for k in n])
        self.seg = seg
        self.tree = cKDTree(a[seg] + ab[seg] * frac[:, None])

    def __call__(self, points: np.ndarray, k: int = 8) -> np.ndarray:
        """(N,) distance of each point (N, 2) to the polyline, mm."""
        return self.nearest(points, k)[0]

    def nearest(self, points: np.ndarray, k: int = 8) -> tuple[np.ndarray, np.ndarray]:
        """(N,) distance of each point (N, 2) to the polyline (mm) and (N,) index of the nearest
        segment (segment i runs from polyline point i to i + 1)."""
        _, nearest = self.tree.query(points, k=min(k, len(self.seg)))
        cand = self.seg[np.atleast_2d(nearest.T).T]
        # per coordinate on (N, k) arrays: no (N, k, 2) temporaries
        px = points[:, :1] - self.ax[cand]
        py = points[:, 1:] - self.ay[cand]
        bx, by = self.bx[cand], self.by[cand]
        w = np.clip((px * bx + py * by) * self.inv_ab2[cand], 0.0, 1.0)
        px -= w * bx
        py -= w * by
        d2 = px * px + py * py
        best = np.argmin(d2, axis=1)
        rows = np.arange(len(points))
        return np.sqrt(d2[rows, best]), cand[rows, best]


def _spline_deviation(spline: CubicSpline, end: float, distance: PolylineDistance,
                      floor_mm: float) -> tuple[np.ndarray, np.ndarray]:
    """Distances (mm) of dense samples of ``spline`` (parameter 0 .. ``end``) to the polyline
    and their nearest segments: every ``_CHECK_STEP_MM``, then around each local maximum above
    ``floor_mm`` ``_CHECK_REFINE`` times denser, twice (the distance to a polyline peaks sharply
    where the spline passes a corner's bisector)."""
    u = np.linspace(0.0, end, int(end / _CHECK_STEP_MM) + 2)
    dev, seg = distance.nearest(spline(u), k=4)
    h = u[1] - u[0]
    offsets = np.linspace(-1.0, 1.0, 2 * _CHECK_REFINE + 1)
    peak_u = u[1:-1][(dev[1:-1] > floor_mm) & (dev[1:-1] >= dev[:-2]) & (dev[1:-1] >= dev[2:])]
    out_dev, out_seg = [dev], [seg]
    for _ in range(2):
        if peak_u.size == 0:
            break
        fine = np.clip(peak_u[:, None] + h * offsets[None, :], 0.0, end)
        d2, s2 = distance.nearest(spline(fine.ravel()), k=4)
        out_dev.append(d2)
        out_seg.append(s2)
        peak_u = fine[np.arange(len(fine)), np.argmax(d2.reshape(fine.shape), axis=1)]
        h /= _CHECK_REFINE
    return np.concatenate(out_dev), np.concatenate(out_seg)


class ContourPath:
    """Natural cubic spline through a contour's knots, placed by arc length.

    Attributes:
        knots: (m, 2) mm, the points the spline passes through (work-plane frame).
        chord: (m,) mm, accumulated chord length at each knot (the spline parameter u).
        length_mm: arc length of the whole spline, mm.
        smoothing_mm: the widest smoothing width finally used anywhere along the contour, mm
            (0 = none).
        smoothing_profile_mm: (n,) the width used at each of the contour's points (consecutive
            repeats dropped), mm.
        deviation_mm: the spline's largest distance from the original polyline (dense check), mm.
    """

    def __init__(
        self,
        drawn_points: np.ndarray,
        closed: bool,
        *,
        smoothing_mm: float,
        spacing_mm: float,
        corner_scale_mm: float,
        corner_angle_deg: float,
        deviation_budget_mm: float,
    ) -> None:
        """Fit the spline to ``drawn_points`` ((n, 2) mm, drawing order; closed ones end on
        their first point). See the module docstring for the keyword parameters."""
        pts = _dedupe(np.asarray(drawn_points, dtype=np.float64))
        n = len(pts)
        chain = pts[:-1] if closed else pts
        corners = corner_indices(chain, closed, corner_scale_mm, corner_angle_deg)
        turns = turn_angles(chain, closed, corner_scale_mm)[corners] if corners.size else np.zeros(0)
        inner = (corners > 0) & (corners < n - 1)
        corners, turns = corners[inner], np.radians(turns[inner])
        cuts = np.r_[0, corners, n - 1]
        distance = PolylineDistance(pts)
        step = float(np.mean(np.linalg.norm(np.diff(pts, axis=0), axis=1)))

        # The ladder of widths, widest first halved down to _MIN_SMOOTHING_MM, then none (level 0).
        widths = [0.0]
        w = smoothing_mm
        ladder = []
        while w >= _MIN_SMOOTHING_MM:
            ladder.append(w)
            w *= _LADDER_RATIO
        widths += ladder[::-1]
        widths = np.array(widths)
        top = len(widths) - 1
        levels = np.stack([_smooth_runs(pts, cuts, wk / step) for wk in widths])  # (K + 1, n, 2)
        # Largest level at each point whose smoothed point (and every narrower one's) keeps the
        # pre-check share of the budget.
        if top > 0:
            d = distance(levels[1:].reshape(-1, 2), k=4).reshape(top, n)
            ok = np.vstack([np.ones((1, n), bool), d <= _PRECHECK_SHARE * deviation_budget_mm])
            allowed = np.where(ok.all(axis=0), top, np.argmin(ok, axis=0) - 1).astype(np.float64)
        else:
            allowed = np.zeros(n)
        blend_mm = np.full(len(corners), _BLEND_SHARE * deviation_budget_mm if top > 0 else 0.0)
        arc_pts = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))]
        radius = max(int(round(_LEVEL_RADIUS_MM / step)), 1)
        near = max(int(round(_VIOLATION_RADIUS_MM / step)), 1)
        def build(level: np.ndarray, blend_mm: np.ndarray):
            k0 = np.minimum(np.floor(level).astype(np.intp), max(top - 1, 0))
            f = (level - k0)[:, None] if top > 0 else np.zeros((n, 1))
            idx = np.arange(n)
            blended = levels[k0, idx] * (1 - f) + levels[np.minimum(k0 + 1, top), idx] * f
            arc = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(blended, axis=0), axis=1))]
            length = np.diff(arc[cuts])
            reach = np.minimum(_BLEND_MAX_FRACTION * np.minimum(length[:-1], length[1:]), corner_scale_mm)
            cut_back = np.minimum(4.0 * blend_mm / np.maximum(np.sin(turns), 1e-9), reach)
            knots = _assemble_knots(blended, cuts, pts[corners], cut_back, spacing_mm)
            knots[0], knots[-1] = pts[0], pts[-1]  # exact ends (and closure)
            chord = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(knots, axis=0), axis=1))]
            spline = CubicSpline(chord, knots, bc_type="natural")
            dev, seg = _spline_deviation(spline, chord[-1], distance, 0.5 * deviation_budget_mm)
            return knots, cut_back, dev, seg

        best = None  # (deviation, knots, level field)
        for _ in range(_MAX_REFINEMENTS):
            level = self._level_field(allowed, closed, radius)
            knots, cut_back, dev, seg = build(level, blend_mm)
            worst = float(dev.max())
            if best is None or worst < best[0]:
                best = (worst, knots, level)
            if worst <= deviation_budget_mm:
                break
            # Narrow the smoothing around the violations; where it is already (nearly) none,
            # shrink the blends of the corners they are next to.
            bad = np.zeros(n, bool)
            bad[np.unique(seg[dev > deviation_budget_mm])] = True
            if closed:
                bad[0] |= bad[-1]
            zone = maximum_filter1d(bad[:-1] if closed else bad, 2 * near + 1, mode="wrap" if closed else "nearest")
            zone = np.r_[zone, zone[:1]] if closed else zone
            narrowed = np.minimum(allowed, np.maximum(np.floor(level) - 1.0, 0.0))
            changed = zone & (narrowed < allowed)
            allowed = np.where(zone, narrowed, allowed)
            bad_arc = arc_pts[bad]
            lo_blend = np.flatnonzero(blend_mm > 0)
            shrink = np.zeros(len(corners), bool)
            if lo_blend.size and bad_arc.size:
                gap = np.abs(arc_pts[corners[lo_blend]][:, None] - bad_arc[None, :])
                if closed:
                    gap = np.minimum(gap, arc_pts[-1] - gap)
                hit = (gap <= cut_back[lo_blend, None] + _VIOLATION_RADIUS_MM) & (level[bad][None, :] < 1.0)
                shrink[lo_blend[hit.any(axis=1)]] = True
                blend_mm = np.where(shrink, np.where(blend_mm > 0.1 * deviation_budget_mm, 0.5 * blend_mm, 0.0), blend_mm)
            if not changed.any() and not shrink.any():
                break
        if best[0] > deviation_budget_mm:
            # Local narrowing did not converge: one width for the whole contour, widest first,
            # blends scaled with it (never worse than a global halving).
            for k in range(top, -1, -1):
                level = np.full(n, float(k))
                share = widths[k] / smoothing_mm if k > 0 else 0.0
                knots, _, dev, _ = build(level, np.full(len(corners), _BLEND_SHARE * deviation_budget_mm * share))
                worst = float(dev.max())
                if worst < best[0]:
                    best = (worst, knots, level)
                if worst <= deviation_budget_mm:
                    break
        self.deviation_mm, knots, level = best
        used = np.interp(level, np.arange(top + 1), widths) if top > 0 else np.zeros(n)
        self.smoothing_profile_mm = used
        self.smoothing_mm = float(used.max())
        self._fit(knots)

    @staticmethod
    def _level_field(allowed: np.ndarray, closed: bool, radius: int) -> np.ndarray:
        """Smooth level field (n,) never above ``allowed`` (n,): the minimum over +-``radius``
        points, then a Gaussian truncated at that radius."""
        a = allowed[:-1] if closed else allowed
        mode = "wrap" if closed else "nearest"
        low = minimum_filter1d(a, 2 * radius + 1, mode=mode)
        sigma = radius / 3.0
        out = gaussian_filter1d(low, sigma, mode=mode, truncate=radius / sigma * 0.999) if sigma > 0.3 else low
        out = np.minimum(out, a)
        return np.r_[out, out[:1]] if closed else out

    def _fit(self, knots: np.ndarray) -> None:
        self.knots = knots
        self.chord = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(knots, axis=0), axis=1))]
        self._spline = CubicSpline(self.chord, knots, bc_type="natural")
        sub = _TABLE_SUBDIVISIONS
        h = np.diff(self.chord)
        frac = np.arange(sub) / sub
        u_grid = np.r_[(self.chord[:-1, None] + h[:, None] * frac[None, :]).ravel(), self.chord[-1]]
        self._u_table = u_grid
        self._s_table = np.r_[0.0, np.cumsum(self._segment_length(u_grid[:-1], u_grid[1:]))]
        self.length_mm = float(self._s_table[-1])

    def _speed(self, u: np.ndarray) -> np.ndarray:
        """|dP/du| at ``u`` (mm/mm)."""
        return np.linalg.norm(self._spline(u, 1), axis=1)

    def _segment_length(self, u0: np.ndarray, u1: np.ndarray) -> np.ndarray:
        """Arc length between u0 and u1 (short spans) by Simpson's rule, mm."""
        return (u1 - u0) / 6.0 * (self._speed(u0) + 4 * self._speed(0.5 * (u0 + u1)) + self._speed(u1))

    def parameter(self, s: np.ndarray) -> np.ndarray:
        """Spline parameter u (mm of chord) at arc lengths ``s`` (mm, clipped to [0, length])."""
        s = np.clip(np.asarray(s, dtype=np.float64), 0.0, self.length_mm)
        u = np.interp(s, self._s_table, self._u_table)
        # One Newton step on s(u) = s, measuring s(u) from the table node below u.
        i = np.clip(np.searchsorted(self._u_table, u, side="right") - 1, 0, len(self._u_table) - 2)
        s_u = self._s_table[i] + self._segment_length(self._u_table[i], u)
        return np.clip(u - (s_u - s) / self._speed(u), 0.0, self.chord[-1])

    def position(self, s: np.ndarray) -> np.ndarray:
        """(N, 2) points at arc lengths ``s`` (mm), work-plane frame, mm."""
        return self._spline(self.parameter(s))

    def at_parameter(self, u: np.ndarray, order: int = 0) -> np.ndarray:
        """(N, 2) spline value (order 0, mm) or its ``order``-th derivative in u (mm/mm^order)."""
        return self._spline(np.asarray(u, dtype=np.float64), order)
