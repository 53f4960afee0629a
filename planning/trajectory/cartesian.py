"""Cartesian geometry of one contour: natural cubic spline, arc-length parameterisation.

Method step 4. The spline runs in the work-plane frame (x, y mm) through knots taken from the
contour's points in drawing order, parameterised by accumulated chord length u (mm) between
knots; the arc length s (mm) along the spline is tabled against u so the tool can be placed at
any arc length (speed |dP/ds| = 1 mm/mm).

Knots. A picture contour is a chain of pixel centres: a staircase whose every step is a corner.
A spline through all of them wiggles at pixel frequency, and every wiggle is joint jerk (~ v^3
dkappa/ds). So (the steps are numbered as the functions below):

- Corners (step 2; their blends are step 4): a turn of more than ``corner_angle_deg`` between
  the chords to the points ``corner_scale_mm`` before and after a point (a local maximum) marks
  a real corner. The runs between corners are smoothed apart (step 3), and each corner is
  rounded by a quadratic Bezier blend: the runs are cut back by T from the corner and joined by
  the Bezier with the corner as control point, whose largest distance from the two legs (at its
  middle) is T sin(turn) / 4 = the blend's share of the budget (``BLEND_SHARE`` x
  ``deviation_budget_mm``, halved corner by corner where step 6 needs it), T at most
  ``BLEND_MAX_FRACTION`` of either run and ``corner_scale_mm``. An exact corner would make the
  tool all but stop there; the blend lets it turn at a finite speed.
- Smoothing level (step 3): between corners (the contour's first = last point counts as one) the
  points are smoothed along the chain, each run apart with its ends pinned by point reflection
  (straight runs stay straight right up to the corner), by a bias-corrected Gaussian ("twicing",
  2 G - G G: it damps the pixel staircase like a Gaussian but hardly shrinks curves). The width
  is LOCAL: the chain is smoothed at a ladder of widths (``smoothing_mm`` halved down to
  ``MIN_SMOOTHING_MM``, and none), each point gets a continuous level in that ladder, and its
  smoothed point is interpolated between the two neighbouring widths. A point's level starts at
  the widest width whose smoothed point (and every narrower one's) keeps within
  ``PRECHECK_SHARE`` of the budget; the level field is then made smooth along the chain (a
  minimum over +-``LEVEL_RADIUS_MM``, then a Gaussian truncated there, so it never exceeds any
  point's allowance) - wide on straight and gentle runs, narrow only where a corner or a tight
  curve needs it. Knots (step 4): the blended chain is resampled every ``knot_spacing_mm`` of
  arc length per run and joined by the blends.
- Spline and deviation refinement (steps 5, 6): the natural cubic spline through those knots
  must stay within ``deviation_budget_mm`` of the ORIGINAL polyline (dense check, refined around
  its peaks). Where it does not, the levels within ``VIOLATION_RADIUS_MM`` of the offending
  points drop by one width (elsewhere the contour keeps its smoothing), and once they are
  (nearly) unsmoothed the blends of the nearby corners are halved; the knots are rebuilt, at
  most ``MAX_REFINEMENTS`` fits, the one with the smallest deviation wins.

The steps, each a function with its guarantee in its docstring (tests/test_cartesian_steps.py
tests each alone): 1 :func:`clean_points` -> 2 :func:`find_corners` -> 3 smoothing level
(:func:`smoothing_ladder`, :func:`smoothed_chains`, :func:`level_field`, :func:`blended_chain`)
-> 4 knots (:func:`corner_cut_backs`, :func:`contour_knots`, :func:`spaced_knots`) -> 5
:func:`natural_spline` -> 6 deviation refinement (:func:`fit_once`, :func:`narrow_at_violations`,
:func:`uniform_fallback`, driven by :func:`fit_contour`). The contour arrives cleaned of spurs,
out-and-back retraces and tiny loops (:mod:`planning.cleaning`); every knot set handed to
``CubicSpline`` has a strictly increasing chord with steps >= ``MIN_KNOT_STEP_MM``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.ndimage import gaussian_filter1d, maximum_filter1d, minimum_filter1d
from scipy.spatial import cKDTree

from planning.errors import TrajectoryError

# The tuned constants of the stage, in one place (unit, and why this value).
TABLE_SUBDIVISIONS = 8
"""Arc-length table points per knot interval (Simpson's rule on each sub-interval): the table's
error stays far below what the Newton step in :meth:`ContourPath.parameter` corrects."""
CHECK_STEP_MM = 0.1
"""Spacing of the dense spline samples checked against the deviation budget, mm (a third of
the knot spacing: the spline cannot turn away from the polyline unseen between samples)."""
CHECK_REFINE = 5
"""Around each peak of the dense check, samples this many times denser (twice): the distance to
a polyline peaks sharply where the spline passes a corner's bisector."""
CHECK_FLOOR_SHARE = 0.5
"""Share of the budget above which a peak of the dense check is refined (lower peaks cannot
exceed the budget between samples)."""
MIN_POINT_STEP_MM = 1e-9
"""Consecutive contour points closer than this are one point (rounded to the same value), mm."""
MIN_KNOT_STEP_MM = 0.01
"""Least distance between consecutive spline knots, mm: keeps the chord parameter strictly
increasing (``CubicSpline``'s precondition) and the natural spline's second derivative bounded;
dropping a knot this close to its neighbour moves the spline by far less than the budget."""
MIN_SMOOTHING_MM = 0.02
"""Below this Gaussian width the points are used unsmoothed (and corners kept exactly), mm: a
tenth of a pixel at 0.2 mm/px, where smoothing no longer changes anything visible."""
LADDER_RATIO = 0.5
"""Ratio of consecutive widths of the smoothing ladder (widest = ``smoothing_mm``): each level
halves the width, so a few fits reach the narrowest."""
PRECHECK_SHARE = 1.0
"""Share of the deviation budget a point smoothed at a width may use for that width to be
allowed there at first (the spline check of step 6 decides)."""
LEVEL_RADIUS_MM = 0.5
"""Reach of the level field's minimum filter (and of its Gaussian's truncation), mm: the
smoothing width changes over about a millimetre, slower than the pixel staircase."""
BLEND_SHARE = 0.8
"""Share of the deviation budget a corner blend may use (before step 6 halves it); the rest is
left to the spline between knots."""
BLEND_MAX_FRACTION = 0.4
"""Largest cut-back of a corner blend as a fraction of either adjacent run's length (the two
blends of one run never overlap)."""
BLEND_DROP_SHARE = 0.1
"""Step 6 removes a corner blend smaller than this share of the budget instead of halving it."""
VIOLATION_RADIUS_MM = 0.25
"""The smoothing is narrowed within this arc length of a point where the spline is too far, mm
(about one knot spacing each side: the knots that shape the spline there)."""
MAX_REFINEMENTS = 12
"""Most spline fits per contour in step 6's local narrowing (then the uniform fallback)."""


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


def _smooth_runs(points: np.ndarray, cuts: np.ndarray, sigmas_pts: np.ndarray) -> np.ndarray:
    """Gaussian smoothing of every run ``points[cuts[r]:cuts[r+1] + 1]`` of the chain ``points``
    (n, 2) apart, at each width of ``sigmas_pts`` (K,) (sigma in points; <= 0: unsmoothed), each
    run's ends pinned by point reflection (the run is extended past both ends by its odd
    reflection, repeated as often as the kernel needs, so a straight run stays straight up to
    its ends): (K, n, 2). All runs of one width in one filter call; the extension is built once,
    as long as the widest kernel needs (a narrower one sees the same values within its reach)."""
    out = np.repeat(points[None], len(sigmas_pts), axis=0)
    if not np.any(sigmas_pts > 0):
        return out
    pad = 2 * (int(4.0 * float(np.max(sigmas_pts)) + 0.5) + 1)  # two passes of a kernel truncated at 4 sigma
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
    inside = (t >= 0) & (t <= mr)
    target = starts[run[inside]] + t[inside]
    for k, sigma in enumerate(sigmas_pts):
        if sigma > 0:
            once = gaussian_filter1d(val, sigma, axis=0, mode="nearest")
            out[k, target] = (2.0 * once - gaussian_filter1d(once, sigma, axis=0, mode="nearest"))[inside]  # twicing
            out[k, cuts] = points[cuts]
    return out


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
        frac = (np.arange(len(seg)) - np.repeat(np.cumsum(n) - n, n)) / n[seg]  # k / n_i, k = 0 .. n_i - 1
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
    and their nearest segments: every ``CHECK_STEP_MM``, then around each local maximum above
    ``floor_mm`` ``CHECK_REFINE`` times denser, twice (the distance to a polyline peaks sharply
    where the spline passes a corner's bisector)."""
    u = np.linspace(0.0, end, int(end / CHECK_STEP_MM) + 2)
    dev, seg = distance.nearest(spline(u), k=4)
    h = u[1] - u[0]
    offsets = np.linspace(-1.0, 1.0, 2 * CHECK_REFINE + 1)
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
        h /= CHECK_REFINE
    return np.concatenate(out_dev), np.concatenate(out_seg)


@dataclass(frozen=True)
class Corners:
    """The real corners of a contour's chain and the runs between them.

    Attributes:
        indices: (c,) indices of the corner points, sorted, strictly inside (0, n - 1).
        turns_rad: (c,) turn at each corner (between the chords ``corner_scale_mm`` away), rad.
        cuts: (c + 2,) 0, the corner indices, n - 1: run r is ``points[cuts[r]:cuts[r + 1] + 1]``.
    """

    indices: np.ndarray
    turns_rad: np.ndarray
    cuts: np.ndarray


@dataclass(frozen=True)
class SmoothedChains:
    """The chain smoothed at every width of the ladder (step 3's raw material).

    Attributes:
        widths: (K + 1,) mm: 0 (level 0, unsmoothed), then increasing to the widest.
        chains: (K + 1, n, 2) mm: the chain smoothed at each width (runs apart, ends pinned).
        allowed: (n,) the highest level each point may start at (0 .. K), float.
    """

    widths: np.ndarray
    chains: np.ndarray
    allowed: np.ndarray

    @property
    def top(self) -> int:
        """The highest level K (0 = no smoothing at all)."""
        return len(self.widths) - 1


@dataclass(frozen=True)
class KnotFit:
    """One fit of the spline: its knots and how far it strays from the polyline.

    Attributes:
        knots: (m, 2) mm, consecutive knots at least ``MIN_KNOT_STEP_MM`` apart.
        level: (n,) the smoothing level used at each point.
        cut_back: (c,) corner blends' cut-back along each run, mm (0 = exact corner).
        deviation: (N,) distances of the dense spline samples to the polyline, mm.
        segment: (N,) the polyline segment nearest each sample.
        spline: :func:`natural_spline` of ``knots`` as the check used it (chord (m,) mm and the
            spline), or None (then it is built again from the knots when needed).
    """

    knots: np.ndarray
    level: np.ndarray
    cut_back: np.ndarray
    deviation: np.ndarray
    segment: np.ndarray
    spline: tuple[np.ndarray, CubicSpline] | None = None

    @property
    def worst_mm(self) -> float:
        """The largest deviation, mm."""
        return float(self.deviation.max())


def clean_points(drawn_points: np.ndarray) -> np.ndarray:
    """Step 1. Guarantee: (n, 2) float64 mm, consecutive points more than ``MIN_POINT_STEP_MM``
    apart, n >= 2 (the contour arrives cleaned of spurs, retraces and tiny loops by
    :mod:`planning.cleaning`; this only drops what rounding made coincide)."""
    pts = np.asarray(drawn_points, dtype=np.float64)
    keep = np.r_[True, np.linalg.norm(np.diff(pts, axis=0), axis=1) > MIN_POINT_STEP_MM]
    pts = pts[keep]
    if len(pts) < 2:
        raise TrajectoryError(
            f"a contour of {len(drawn_points)} points spans less than {MIN_POINT_STEP_MM:g} mm: "
            "nothing to draw (it should have been dropped when the contours were extracted)")
    return pts


def find_corners(points: np.ndarray, closed: bool, scale_mm: float, angle_deg: float) -> Corners:
    """Step 2. Guarantee: corner indices sorted, unique and strictly inside (0, n - 1), so the
    cuts 0 < corners < n - 1 are strictly increasing and every run has at least one step."""
    n = len(points)
    chain = points[:-1] if closed else points
    corners = corner_indices(chain, closed, scale_mm, angle_deg)
    turns = turn_angles(chain, closed, scale_mm)[corners] if corners.size else np.zeros(0)
    inner = (corners > 0) & (corners < n - 1)
    corners = corners[inner]
    return Corners(corners, np.radians(turns[inner]), np.r_[0, corners, n - 1])


def smoothing_ladder(smoothing_mm: float) -> np.ndarray:
    """Step 3a. Guarantee: (K + 1,) widths, mm: 0 first, then ``smoothing_mm`` halved
    (``LADDER_RATIO``) down to no less than ``MIN_SMOOTHING_MM``, increasing (K = 0 when
    ``smoothing_mm`` < ``MIN_SMOOTHING_MM``)."""
    ladder = []
    w = smoothing_mm
    while w >= MIN_SMOOTHING_MM:
        ladder.append(w)
        w *= LADDER_RATIO
    return np.array([0.0, *ladder[::-1]])


def smoothed_chains(points: np.ndarray, cuts: np.ndarray, widths: np.ndarray,
                    distance: PolylineDistance, budget_mm: float) -> SmoothedChains:
    """Step 3b. Guarantee: the chain smoothed at each width (each run apart, its ends pinned),
    and for each point the highest level whose smoothed point, and every narrower one's, lies
    within ``PRECHECK_SHARE`` x ``budget_mm`` of the polyline (level 0 always does)."""
    n = len(points)
    step = float(np.mean(np.linalg.norm(np.diff(points, axis=0), axis=1)))
    chains = _smooth_runs(points, cuts, np.asarray(widths, dtype=np.float64) / step)  # (K + 1, n, 2)
    top = len(widths) - 1
    if top > 0:
        d = distance(chains[1:].reshape(-1, 2), k=4).reshape(top, n)
        ok = np.vstack([np.ones((1, n), bool), d <= PRECHECK_SHARE * budget_mm])
        allowed = np.where(ok.all(axis=0), top, np.argmin(ok, axis=0) - 1).astype(np.float64)
    else:
        allowed = np.zeros(n)
    return SmoothedChains(widths, chains, allowed)


def level_field(allowed: np.ndarray, closed: bool, radius: int) -> np.ndarray:
    """Step 3c. Guarantee: (n,) levels never above ``allowed`` (n,), smooth along the chain:
    the minimum over +-``radius`` points, then a Gaussian truncated at that radius (a closed
    chain's first and last values are equal)."""
    a = allowed[:-1] if closed else allowed
    mode = "wrap" if closed else "nearest"
    low = minimum_filter1d(a, 2 * radius + 1, mode=mode)
    sigma = radius / 3.0
    out = gaussian_filter1d(low, sigma, mode=mode, truncate=radius / sigma * 0.999) if sigma > 0.3 else low
    out = np.minimum(out, a)
    return np.r_[out, out[:1]] if closed else out


def blended_chain(smoothed: SmoothedChains, level: np.ndarray) -> np.ndarray:
    """Step 3d. Guarantee: (n, 2) mm, each point interpolated between its two neighbouring
    smoothed widths at its (fractional) level; level 0 = the point itself."""
    top, n = smoothed.top, len(level)
    if top == 0:
        return smoothed.chains[0].copy()
    k0 = np.minimum(np.floor(level).astype(np.intp), top - 1)
    f = (level - k0)[:, None]
    idx = np.arange(n)
    return smoothed.chains[k0, idx] * (1 - f) + smoothed.chains[np.minimum(k0 + 1, top), idx] * f


def corner_cut_backs(chain: np.ndarray, corners: Corners, blend_mm: np.ndarray,
                     corner_scale_mm: float) -> np.ndarray:
    """Step 4a. Guarantee: (c,) cut-back of each corner's blend along its runs, mm: the
    Bezier's middle lies ``blend_mm`` from the corner's legs (T sin(turn) / 4), and it is at
    most ``BLEND_MAX_FRACTION`` of either adjacent run and ``corner_scale_mm`` (0 = exact)."""
    arc = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(chain, axis=0), axis=1))]
    length = np.diff(arc[corners.cuts])
    reach = np.minimum(BLEND_MAX_FRACTION * np.minimum(length[:-1], length[1:]), corner_scale_mm)
    return np.minimum(4.0 * blend_mm / np.maximum(np.sin(corners.turns_rad), 1e-9), reach)


def spaced_knots(knots: np.ndarray) -> np.ndarray:
    """Step 4c. Guarantee: the first and last knot kept exactly, and every two consecutive
    knots at least ``MIN_KNOT_STEP_MM`` apart, so the chord parameter is strictly increasing
    with steps >= ``MIN_KNOT_STEP_MM`` (what ``CubicSpline`` needs): an interior knot closer
    than that to the last kept one or to the end is dropped.

    Raises:
        TrajectoryError: the whole contour spans less than ``MIN_KNOT_STEP_MM``.
    """
    if (np.linalg.norm(np.diff(knots, axis=0), axis=1) >= MIN_KNOT_STEP_MM).all():
        return knots
    last = len(knots) - 1
    keep = [0]
    for i in range(1, last):
        if (math.dist(knots[i], knots[keep[-1]]) >= MIN_KNOT_STEP_MM
                and math.dist(knots[i], knots[last]) >= MIN_KNOT_STEP_MM):
            keep.append(i)
    if math.dist(knots[keep[-1]], knots[last]) < MIN_KNOT_STEP_MM:
        raise TrajectoryError(
            f"a contour spans less than {MIN_KNOT_STEP_MM:g} mm: it is below the smallest drawable "
            "feature; give it larger or leave it out")
    return knots[np.asarray(keep + [last], dtype=np.intp)]


def contour_knots(chain: np.ndarray, points: np.ndarray, corners: Corners, cut_back: np.ndarray,
                  spacing_mm: float) -> np.ndarray:
    """Step 4b. Guarantee: knots (m, 2) mm along the blended ``chain``, about ``spacing_mm``
    apart between corners, a quadratic Bezier round each blended corner, exactly the first
    and last of ``points`` at the ends (the closure of a closed contour), consecutive knots
    at least ``MIN_KNOT_STEP_MM`` apart (:func:`spaced_knots`)."""
    knots = _assemble_knots(chain, corners.cuts, points[corners.indices], cut_back, spacing_mm)
    knots[0], knots[-1] = points[0], points[-1]
    return spaced_knots(knots)


def natural_spline(knots: np.ndarray) -> tuple[np.ndarray, CubicSpline]:
    """Step 5. Guarantee: the chord parameter (m,) mm (0 first, strictly increasing: the
    knots come from :func:`spaced_knots`) and the natural cubic spline through the knots."""
    chord = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(knots, axis=0), axis=1))]
    return chord, CubicSpline(chord, knots, bc_type="natural")


@dataclass
class _Refinement:
    """What step 6 changes between fits: the allowed levels and the corner blends (mm)."""

    allowed: np.ndarray
    blend_mm: np.ndarray


def narrow_at_violations(state: _Refinement, fit: KnotFit, corners: Corners, closed: bool,
                         arc_pts: np.ndarray, near: int, budget_mm: float) -> bool:
    """Step 6a. Guarantee: the allowed levels within ``near`` points of each point where the
    spline strays beyond ``budget_mm`` drop one width below the level used there, and the
    blends of corners next to a violation whose smoothing is (nearly) none are halved (or
    removed below a tenth of the budget); returns whether anything changed (if not, refining
    further cannot help)."""
    n, level = len(state.allowed), fit.level
    bad = np.zeros(n, bool)
    bad[np.unique(fit.segment[fit.deviation > budget_mm])] = True
    if closed:
        bad[0] |= bad[-1]
    zone = maximum_filter1d(bad[:-1] if closed else bad, 2 * near + 1, mode="wrap" if closed else "nearest")
    zone = np.r_[zone, zone[:1]] if closed else zone
    narrowed = np.minimum(state.allowed, np.maximum(np.floor(level) - 1.0, 0.0))
    changed = zone & (narrowed < state.allowed)
    state.allowed = np.where(zone, narrowed, state.allowed)
    bad_arc = arc_pts[bad]
    blended = np.flatnonzero(state.blend_mm > 0)
    shrink = np.zeros(len(corners.indices), bool)
    if blended.size and bad_arc.size:
        gap = np.abs(arc_pts[corners.indices[blended]][:, None] - bad_arc[None, :])
        if closed:
            gap = np.minimum(gap, arc_pts[-1] - gap)
        hit = (gap <= fit.cut_back[blended, None] + VIOLATION_RADIUS_MM) & (level[bad][None, :] < 1.0)
        shrink[blended[hit.any(axis=1)]] = True
        state.blend_mm = np.where(shrink, np.where(state.blend_mm > BLEND_DROP_SHARE * budget_mm, 0.5 * state.blend_mm, 0.0),
                                  state.blend_mm)
    return bool(changed.any() or shrink.any())


def fit_once(points: np.ndarray, corners: Corners, smoothed: SmoothedChains, level: np.ndarray,
             blend_mm: np.ndarray, distance: PolylineDistance, *, spacing_mm: float,
             corner_scale_mm: float, budget_mm: float) -> KnotFit:
    """Steps 3d-5 and the check. Guarantee: the knots of the chain blended at ``level`` with
    corner blends of ``blend_mm``, and the dense distances of their spline to the polyline."""
    chain = blended_chain(smoothed, level)
    cut_back = corner_cut_backs(chain, corners, blend_mm, corner_scale_mm)
    knots = contour_knots(chain, points, corners, cut_back, spacing_mm)
    chord, spline = natural_spline(knots)
    dev, seg = _spline_deviation(spline, chord[-1], distance, CHECK_FLOOR_SHARE * budget_mm)
    return KnotFit(knots, level, cut_back, dev, seg, (chord, spline))


def uniform_fallback(best: KnotFit, points: np.ndarray, corners: Corners, smoothed: SmoothedChains,
                     distance: PolylineDistance, *, smoothing_mm: float, spacing_mm: float,
                     corner_scale_mm: float, budget_mm: float) -> KnotFit:
    """Step 6b. Guarantee: a fit no worse than ``best``: one width for the whole contour,
    widest first, blends scaled with it, the first within ``budget_mm`` (or the closest)."""
    n, c = len(points), len(corners.indices)
    for k in range(smoothed.top, -1, -1):
        share = smoothed.widths[k] / smoothing_mm if k > 0 else 0.0
        fit = fit_once(points, corners, smoothed, np.full(n, float(k)), np.full(c, BLEND_SHARE * budget_mm * share),
                       distance, spacing_mm=spacing_mm, corner_scale_mm=corner_scale_mm, budget_mm=budget_mm)
        if fit.worst_mm < best.worst_mm:
            best = fit
        if fit.worst_mm <= budget_mm:
            break
    return best


def fit_contour(points: np.ndarray, closed: bool, corners: Corners, smoothed: SmoothedChains,
                distance: PolylineDistance, *, smoothing_mm: float, spacing_mm: float,
                corner_scale_mm: float, budget_mm: float) -> KnotFit:
    """Step 6. Guarantee: the fit with the smallest deviation among at most ``MAX_REFINEMENTS``
    local narrowings (:func:`narrow_at_violations`) and, if none kept ``budget_mm``, the
    uniform widths (:func:`uniform_fallback`); the first within the budget ends the search."""
    step = float(np.mean(np.linalg.norm(np.diff(points, axis=0), axis=1)))
    radius = max(int(round(LEVEL_RADIUS_MM / step)), 1)
    near = max(int(round(VIOLATION_RADIUS_MM / step)), 1)
    arc_pts = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))]
    state = _Refinement(smoothed.allowed,
                        np.full(len(corners.indices), BLEND_SHARE * budget_mm if smoothed.top > 0 else 0.0))
    kw = dict(spacing_mm=spacing_mm, corner_scale_mm=corner_scale_mm, budget_mm=budget_mm)
    best = None
    for _ in range(MAX_REFINEMENTS):
        fit = fit_once(points, corners, smoothed, level_field(state.allowed, closed, radius), state.blend_mm,
                       distance, **kw)
        if best is None or fit.worst_mm < best.worst_mm:
            best = fit
        if fit.worst_mm <= budget_mm:
            break
        if not narrow_at_violations(state, fit, corners, closed, arc_pts, near, budget_mm):
            break
    if best.worst_mm > budget_mm:
        best = uniform_fallback(best, points, corners, smoothed, distance, smoothing_mm=smoothing_mm, **kw)
    return best


class ContourPath:
    """Natural cubic spline through a contour's knots, placed by arc length.

    Attributes:
        knots: (m, 2) mm, the points the spline passes through (work-plane frame).
        chord: (m,) mm, accumulated chord length at each knot (the spline parameter u).
        length_mm: arc length of the whole spline, mm.
        smoothing_mm: the widest smoothing width finally used anywhere along the contour, mm
            (0 = none).
        smoothing_profile_mm: (n,) the width used at each of the contour's points, mm.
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
        their first point): steps 1-6 of the module docstring, whose keyword parameters these
        are."""
        points = clean_points(drawn_points)
        corners = find_corners(points, closed, corner_scale_mm, corner_angle_deg)
        distance = PolylineDistance(points)
        smoothed = smoothed_chains(points, corners.cuts, smoothing_ladder(smoothing_mm), distance,
                                   deviation_budget_mm)
        best = fit_contour(points, closed, corners, smoothed, distance, smoothing_mm=smoothing_mm,
                           spacing_mm=spacing_mm, corner_scale_mm=corner_scale_mm,
                           budget_mm=deviation_budget_mm)
        self.deviation_mm = best.worst_mm
        top = smoothed.top
        used = np.interp(best.level, np.arange(top + 1), smoothed.widths) if top > 0 else np.zeros(len(points))
        self.smoothing_profile_mm = used
        self.smoothing_mm = float(used.max())
        self._fit(best.knots, *(best.spline or natural_spline(best.knots)))

    def _fit(self, knots: np.ndarray, chord: np.ndarray, spline: CubicSpline) -> None:
        """The spline through ``knots`` (from :func:`contour_knots`), their chord parameter and
        spline (:func:`natural_spline`), and its arc-length table."""
        self.knots = knots
        self.chord, self._spline = chord, spline
        sub = TABLE_SUBDIVISIONS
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
