"""Parameters of the trajectory stage (units: mm, rad, s)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from planning.errors import TrajectoryError

DRAW_LAW_TOPP = "topp"
"""Drawing time law: time-optimal path parameterisation under the joint limits, then a
jerk-limited pass (:mod:`.topp`)."""
DRAW_LAW_WINDOWS = "windows"
"""Drawing time law of earlier releases: the requested speed capped window by window from the
speed-limit curve (:mod:`.speed_limits`, :mod:`.timing`); kept as the benchmark's baseline."""


@dataclass(frozen=True)
class TrajectoryParams:
    """Everything the trajectory stage can be told; defaults suit a pen on the paper arm.

    Attributes:
        period_s: servo period; every sample and every segment duration is a whole number of
            periods, s.
        draw_speed_mm_s: the job's drawing speed along the contour, mm/s.
        draw_accel_mm_s2: limit on the tangential (arc-length) acceleration of the drawing time
            law, mm/s^2. 2000 mm/s^2 (0.2 g) with ``draw_jerk_mm_s3`` 100000 mm/s^3 reaches
            50 mm/s in 45 ms: every start, stop and corner slow-down costs several times less
            than at 500 / 5000 (the bench logo draws in 80 s instead of 99 s); the joint limits
            still cap both wherever the arm cannot follow (:mod:`.speed_limits`).
        draw_jerk_mm_s3: limit on the tangential jerk of the drawing time law, mm/s^3.
        draw_height_mm: tool contact height above the work plane while drawing, mm.
        clearance_mm: height above the plane the tool keeps while travelling between contours
            (only the lift and lower legs are below it), mm. 5 mm by default: a pen lifted 5 mm
            clears the paper, wet ink and paper cockle (<= ~2 mm) with margin, and each move's
            lift and lower cost grows with sqrt(clearance); a job that needs more asks for it.
        smoothing_mm: largest width of the local, bias-corrected Gaussian smoothing along the
            contour that undoes pixel quantisation before the spline; narrower only where the
            deviation budget needs it, mm. See :mod:`.cartesian`.
        knot_spacing_mm: arc-length spacing of the spline knots between corners, mm.
        corner_scale_mm, corner_angle_deg: a point where the chords to the points this far
            before and after it turn by more than this angle is a corner, kept exactly as a
            knot; mm, degrees.
        deviation_budget_mm: largest distance the Cartesian spline may keep from the contour
            polyline (the validator's tolerance is 0.1 mm; the rest is left to IK/sampling), mm.
        ik_spacing_mm: largest arc-length spacing of the raw IK samples along the Cartesian
            spline (the paper's "Cartesian samples" fed to IK and then to the quintic B-spline;
            closer in corner blends, see :func:`.drawing.raw_arc_lengths`), mm.
        curve_margin: fraction of each joint's acceleration and jerk limit the corner speed
            limit (:mod:`.speed_limits`) may spend on path curvature; the rest bounds the
            tangential acceleration and jerk of the drawing law, 0 < margin < 1.
        window_mm: length of the ``windows`` law's speed-cap windows (:mod:`.timing`), mm.
        draw_law: ``"topp"`` (default; :mod:`.topp`) or ``"windows"`` (the earlier law).
        topp_grid_mm: arc-length step of the ``topp`` law's grid, mm.
        topp_accel_share: fraction of each joint's acceleration limit the ``topp`` passes may
            use (the rest absorbs the jerk-limited pass and the 8 ms sampling), 0 < share <= 1.
        topp_jerk_share: fraction of each joint's jerk limit the ``topp`` law's speed cap gives
            the path curvature term |q'''| sdot^3 (the rest is for speed changes), 0 < share <= 1.
        topp_ramp_share: the ``topp`` law's jerk-limited pass filters over windows of this
            fraction of the slowest joint's acceleration ramp time a_max / j_max (at least one
            servo period), s/s; longer: gentler acceleration ramps, slower corners; 0 < share.
        fit_window_mm: length of the windows the ``topp`` law's limit fit slows down, mm.
        limit_margin: a contour is slowed until every joint's finite-difference v, a and j stay
            within this fraction of its limit (leaves room for rounding), 0 < margin <= 1.
        min_speed_factor: slowest fraction of the requested speed a window of a contour may be
            slowed to; below it the plan is rejected with :class:`~planning.errors.TrajectoryError`.
        max_fit_iterations: most slow-down iterations per contour.
        lift_speed_mm_s, lift_accel_mm_s2, lift_jerk_mm_s3: Cartesian limits of the lift and
            lower legs (straight along the plane normal), mm/s, mm/s^2, mm/s^3. Upper bounds
            only: each leg also stays within every joint limit (:mod:`.transitions`), which is
            what binds on the presets (250 mm/s, 1 g, 500000 mm/s^3 let the jaka-zu7's legs
            reach its joint limits: the bench logo's moves take 22.7 s instead of 39.8 s at
            100 / 5000 / 100000; a job that must lift gently asks for less).
        blend_factors: fractions of the highest speed a lift / lower leg can reach within its
            length (under the ``lift_*`` and joint limits) tried as the speed at its top, where
            the joint-space travel takes over without stopping; the fastest that keeps the tool
            above the clearance wins, then each leg's own is searched among its neighbours
            (0 = stop at the lifted points; see :mod:`.transitions`).
        leg_height_mm: a move leaves a contour exit and meets an entry straight along the plane
            normal for this height above the contact height (at most up to the clearance), mm
            (:mod:`.clearance`).
        clearance_radius_mm: farther than this in the plane from a move's start and end points
            the tool is at or above ``clearance_mm``; closer, it only has to stay above the leg
            height, mm (:mod:`.clearance`).
        clearance_step_mm: if no blend keeps a travel above the clearance, the lifted points are
            raised by this much and the transit is planned again, mm.
        max_extra_lift_mm: most extra lift added that way before the plan is rejected, mm.
        height_tol_mm: numerical tolerance of the height checks, mm.
        workers: processes the contours are drawn on, 1 or 2 (2: the second half of the tour
            in a forked process, where that is safe; the plan is the same, see
            :mod:`.contour_batch`).
    """

    period_s: float = 0.008
    draw_speed_mm_s: float = 50.0
    draw_accel_mm_s2: float = 2000.0
    draw_jerk_mm_s3: float = 100000.0
    draw_height_mm: float = 0.0
    clearance_mm: float = 5.0
    smoothing_mm: float = 0.6
    knot_spacing_mm: float = 0.3
    corner_scale_mm: float = 0.6
    corner_angle_deg: float = 40.0
    deviation_budget_mm: float = 0.08
    ik_spacing_mm: float = 0.3
    curve_margin: float = 0.5
    window_mm: float = 1.0
    draw_law: str = DRAW_LAW_TOPP
    topp_grid_mm: float = 0.2
    topp_accel_share: float = 0.8
    topp_jerk_share: float = 0.7
    topp_ramp_share: float = 0.5
    fit_window_mm: float = 0.25
    limit_margin: float = 0.98
    min_speed_factor: float = 0.005
    max_fit_iterations: int = 20
    lift_speed_mm_s: float = 250.0
    lift_accel_mm_s2: float = 10000.0
    lift_jerk_mm_s3: float = 500000.0
    blend_factors: tuple[float, ...] = (1.0, 0.8, 0.6, 0.5, 0.4, 0.3, 0.2, 0.1, 0.0)
    leg_height_mm: float = 1.0
    clearance_radius_mm: float = 2.0
    clearance_step_mm: float = 5.0
    max_extra_lift_mm: float = 60.0
    height_tol_mm: float = 1e-3
    workers: int = 2

    def __post_init__(self) -> None:
        positive = (
            "period_s", "draw_speed_mm_s", "draw_accel_mm_s2", "draw_jerk_mm_s3",
            "knot_spacing_mm", "ik_spacing_mm", "window_mm", "topp_grid_mm", "topp_ramp_share",
            "fit_window_mm", "clearance_step_mm", "lift_speed_mm_s",
            "lift_accel_mm_s2", "lift_jerk_mm_s3", "leg_height_mm",
            "height_tol_mm",
        )
        for name in positive:
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
                raise TrajectoryError(f"{name} must be a finite number > 0, got {value!r}")
        for name in ("smoothing_mm", "max_extra_lift_mm", "clearance_radius_mm", "draw_height_mm", "corner_scale_mm",
                     "corner_angle_deg", "deviation_budget_mm"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
                raise TrajectoryError(f"{name} must be a finite number >= 0, got {value!r}")
        if not self.clearance_mm > self.draw_height_mm:
            raise TrajectoryError(
                f"clearance_mm ({self.clearance_mm}) must be above draw_height_mm "
                f"({self.draw_height_mm})"
            )
        if not all(0 < x <= 1 for x in (self.limit_margin, self.min_speed_factor)) or not 0 < self.curve_margin < 1:
            raise TrajectoryError("limit_margin and min_speed_factor must lie in (0, 1], curve_margin in (0, 1)")
        if self.draw_law not in (DRAW_LAW_TOPP, DRAW_LAW_WINDOWS):
            raise TrajectoryError(f"draw_law must be {DRAW_LAW_TOPP!r} or {DRAW_LAW_WINDOWS!r}, got {self.draw_law!r}")
        if not (0 < self.topp_accel_share <= 1 and 0 < self.topp_jerk_share <= 1):
            raise TrajectoryError("topp_accel_share and topp_jerk_share must lie in (0, 1]")
        if self.workers not in (1, 2):
            raise TrajectoryError(f"workers must be 1 or 2, got {self.workers!r}")
        if self.max_fit_iterations < 1 or not self.blend_factors:
            raise TrajectoryError("max_fit_iterations must be >= 1 and blend_factors non-empty")
        if any(not 0 <= b <= 1 for b in self.blend_factors):
            raise TrajectoryError(f"blend_factors must lie in [0, 1], got {self.blend_factors}")
