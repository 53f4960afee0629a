"""Cartesian geometry of one contour: natural cubic spline, arc-length parameterisation.

Method step 4. The spline runs in the work-plane frame (x, y mm) through knots taken from the
contour's points in drawing order, parameterised by accumulated chord length u (mm) between
knots; the arc length s (mm) along the spline is tabled against u so the tool can be placed at
any arc length (speed |dP/ds| = 1 mm/mm).

Knots. A picture contour is a chain of pixel centres: a staircase whose every step is a corner.
A spline through all of them wiggles at pixel frequency, and every wiggle is joint jerk. So:

1. Corners: a turn of more than ``corner_angle_deg`` between the chords to the points
   ``corner_scale_mm`` before and after a point (a local maximum) marks a real corner. The
   runs between corners are smoothed apart (step 2), and each corner is rounded by a quadratic
   Bezier blend: the runs are cut back by T from the corner and joined by the Bezier with the
   corner as control point, whose largest distance from the two legs (at its middle) is
   T sin(turn) / 4 = the blend's share of the budget (``_BLEND_SHARE`` x ``deviation_budget_mm``
   x width / ``smoothing_mm``), T at most ``_BLEND_MAX_FRACTION`` of either run and
   ``corner_scale_mm``. An exact corner would make the tool all but stop there; the blend lets it
   turn at a finite speed.
2. Between corners (or round a corner-free closed contour) the points are smoothed with a
   Gaussian along the chain (width ``smoothing_mm``; the run's ends pinned by point reflection,
   so straight runs stay straight and corners stay put) to undo the pixel quantisation, then
   resampled every ``knot_spacing_mm`` of arc length.
3. The spline through those knots must stay within ``deviation_budget_mm`` of the ORIGINAL
   polyline (checked on a dense sampling); if it does not, the smoothing width (and with it the
   corner blends) is halved and the knots rebuilt, down to no smoothing and exact corners; the
   width with the smallest deviation wins.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.ndimage import gaussian_filter1d
from scipy.spatial import cKDTree

_TABLE_SUBDIVISIONS = 8
"""Arc-length table points per knot interval (Simpson's rule on each sub-interval)."""
_CHECK_STEP_MM = 0.05
"""Spacing of the dense spline samples checked against the deviation budget, mm."""
_MIN_SMOOTHING_MM = 0.02
"""Below this Gaussian width the points are used unsmoothed (and corners kept exactly), mm."""
_BLEND_SHARE = 0.8
"""Share of the deviation budget a corner blend may use at the full smoothing width."""
_BLEND_MAX_FRACTION = 0.4
"""Largest cut-back of a corner blend as a fraction of either adjacent run's length."""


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


def _cut(run: np.ndarray, head_mm: float, tail_mm: float) -> np.ndarray:
    """The part of polyline ``run`` from ``head_mm`` after its start to ``tail_mm`` before its end."""
    d = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(run, axis=0), axis=1))]
    lo, hi = head_mm, d[-1] - tail_mm
    inner = run[(d > lo) & (d < hi)]
    ends = [np.column_stack([np.interp([x], d, run[:, 0]), np.interp([x], d, run[:, 1])]) for x in (lo, hi)]
    return np.vstack([ends[0], inner, ends[1]])


def _bezier(a: np.ndarray, corner: np.ndarray, b: np.ndarray, spacing_mm: float) -> np.ndarray:
    """Interior points (ends excluded) of the quadratic Bezier a -> b with control ``corner``,
    about every ``spacing_mm``."""
    n = max(int(np.ceil((np.linalg.norm(corner - a) + np.linalg.norm(b - corner)) / spacing_mm)), 2)
    u = np.linspace(0.0, 1.0, n + 1)[1:-1, None]
    return (1 - u) ** 2 * a + 2 * u * (1 - u) * corner + u**2 * b


def _resample(run: np.ndarray, spacing_mm: float) -> np.ndarray:
    """Points every ~``spacing_mm`` of arc length along polyline ``run``, both ends kept."""
    d = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(run, axis=0), axis=1))]
    n = max(int(np.ceil(d[-1] / spacing_mm)), 1)
    at = np.linspace(0.0, d[-1], n + 1)
    return np.column_stack([np.interp(at, d, run[:, 0]), np.interp(at, d, run[:, 1])])


def _smooth_run(run: np.ndarray, sigma_pts: float) -> np.ndarray:
    """Gaussian-smoothed open run with both ends pinned (point-reflection padding)."""
    k = min(int(4 * sigma_pts) + 1, len(run) - 1)
    if k < 1:
        return run
    padded = np.vstack([2 * run[0] - run[1:k + 1][::-1], run, 2 * run[-1] - run[-k - 1:-1][::-1]])
    out = gaussian_filter1d(padded, sigma_pts, axis=0, mode="nearest")[k:k + len(run)]
    out[0], out[-1] = run[0], run[-1]
    return out


def spline_knots(points: np.ndarray, closed: bool, smoothing_mm: float, spacing_mm: float,
                 corners: np.ndarray, corner_turn_deg: np.ndarray, blend_mm: float, blend_reach_mm: float) -> np.ndarray:
    """Knots for one smoothing width (steps 1-2 of the module docstring).

    Args:
        points: (n, 2) mm in drawing order; a closed contour repeats its first point at the end.
        closed: whether it does.
        smoothing_mm: Gaussian width along the chain, mm (< ``_MIN_SMOOTHING_MM``: none).
        spacing_mm: knot spacing along each run, mm.
        corners: indices into ``points`` of the corners (from :func:`corner_indices`).
        corner_turn_deg: (len(corners),) turn at each corner, degrees.
        blend_mm: largest distance of a corner blend from the two legs, mm (0: exact corners;
            the contour's first and last point are always kept exactly).
        blend_reach_mm: longest cut-back of a blend along either leg, mm.

    Returns:
        (m, 2) mm; starts at ``points[0]`` and ends at ``points[-1]``.
    """
    step = float(np.mean(np.linalg.norm(np.diff(points, axis=0), axis=1)))
    sigma = smoothing_mm / step if smoothing_mm >= _MIN_SMOOTHING_MM else 0.0
    if closed and corners.size == 0:
        ring = points[:-1]
        if sigma > 0:
            reps = int(np.ceil(4 * sigma / len(ring))) + 1
            ring = gaussian_filter1d(np.tile(ring, (2 * reps + 1, 1)), sigma, axis=0, mode="wrap")[reps * len(ring):(reps + 1) * len(ring)]
        # keep the entry point exact: the contour starts and ends there
        ring = np.vstack([points[:1], ring[1:], points[:1]])
        return _resample(ring, spacing_mm)
    inner = (corners > 0) & (corners < len(points) - 1)
    corners, turns = corners[inner], np.radians(corner_turn_deg[inner])
    cuts = np.r_[0, corners, len(points) - 1]
    runs = [_smooth_run(points[a:b + 1], sigma) if sigma > 0 else points[a:b + 1] for a, b in zip(cuts[:-1], cuts[1:])]
    length = np.array([np.sum(np.linalg.norm(np.diff(r, axis=0), axis=1)) for r in runs])
    # cut-back T of each corner's blend: T sin(turn) / 4 = blend_mm, within both runs and the reach
    reach = np.minimum(_BLEND_MAX_FRACTION * np.minimum(length[:-1], length[1:]), blend_reach_mm)
    cut_back = np.minimum(4.0 * blend_mm / np.maximum(np.sin(turns), 1e-9), reach) if blend_mm > 0 else np.zeros(len(corners))
    trimmed = [_cut(r, h, t) for r, h, t in zip(runs, np.r_[0.0, cut_back], np.r_[cut_back, 0.0])]
    out = [_resample(trimmed[0], spacing_mm)]
    for k, c in enumerate(corners):
        if cut_back[k] > 0:
            out.append(_bezier(trimmed[k][-1], points[c], trimmed[k + 1][0], spacing_mm))
        out.append(_resample(trimmed[k + 1], spacing_mm)[0 if cut_back[k] > 0 else 1:])
    return np.vstack(out)


class PolylineDistance:
    """Fast distance from points to a fixed polyline: nearest segments via a k-d tree over points
    inserted every ``probe_mm`` along it (each tagged with its segment)."""

    def __init__(self, polyline: np.ndarray, probe_mm: float = 0.25) -> None:
        self.a = polyline[:-1]
        self.ab = np.diff(polyline, axis=0)
        self.ab2 = np.maximum((self.ab**2).sum(axis=1), 1e-300)
        lengths = np.sqrt(self.ab2)
        n = np.maximum(np.ceil(lengths / probe_mm), 1).astype(int)
        seg = np.repeat(np.arange(len(self.a)), n)
        frac = np.concatenate([np.arange(k) / k for k in n])
        self.seg = seg
        self.tree = cKDTree(self.a[seg] + self.ab[seg] * frac[:, None])

    def __call__(self, points: np.ndarray, k: int = 8) -> np.ndarray:
        """(N,) distance of each point (N, 2) to the polyline, mm."""
        _, nearest = self.tree.query(points, k=min(k, len(self.seg)))
        cand = self.seg[np.atleast_2d(nearest.T).T]
        a, ab, ab2 = self.a[cand], self.ab[cand], self.ab2[cand]
        w = np.clip(((points[:, None, :] - a) * ab).sum(axis=2) / ab2, 0.0, 1.0)
        return np.linalg.norm(points[:, None, :] - a - w[..., None] * ab, axis=2).min(axis=1)


class ContourPath:
    """Natural cubic spline through a contour's knots, placed by arc length.

    Attributes:
        knots: (m, 2) mm, the points the spline passes through (work-plane frame).
        chord: (m,) mm, accumulated chord length at each knot (the spline parameter u).
        length_mm: arc length of the whole spline, mm.
        smoothing_mm: the Gaussian width finally used, mm (0 = none).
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
        chain = pts[:-1] if closed else pts
        corners = corner_indices(chain, closed, corner_scale_mm, corner_angle_deg)
        turns = turn_angles(chain, closed, corner_scale_mm)[corners] if corners.size else np.zeros(0)
        distance = PolylineDistance(pts)
        best: tuple[float, float, np.ndarray] | None = None  # (deviation, width, knots)
        width = smoothing_mm
        while True:
            share = width / smoothing_mm if width >= _MIN_SMOOTHING_MM else 0.0
            knots = spline_knots(pts, closed, width, spacing_mm, corners, turns,
                                 _BLEND_SHARE * deviation_budget_mm * share, corner_scale_mm)
            self._fit(knots)
            u = np.linspace(0.0, self.chord[-1], int(self.chord[-1] / _CHECK_STEP_MM) + 2)
            dev = float(distance(self._spline(u)).max())
            if best is None or dev < best[0]:
                best = (dev, width if width >= _MIN_SMOOTHING_MM else 0.0, knots)
            if dev <= deviation_budget_mm or width < _MIN_SMOOTHING_MM:
                break
            width /= 2.0
        self.deviation_mm, self.smoothing_mm, knots = best
        if knots is not self.knots:
            self._fit(knots)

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
