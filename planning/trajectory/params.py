"""Parameters of the trajectory stage (units: mm, rad, s), as one validated pydantic model.

The defaults here are the only ones: ``tracecell plan``, :class:`planning.pipeline.PlanRequest`
and the cell (``config/cell.toml`` ``[planning.trajectory]``, passed through as this model) all
start from them. Every constraint is a field constraint (or the one cross-field check below), so
the cell's settings file and a direct construction refuse the same values with a message naming
the key.
"""

from __future__ import annotations

import math
from typing import Annotated, ClassVar, Literal

from pydantic import Field, model_validator

from planning.errors import PlanningError, TrajectoryError
from planning.options_model import SettingsModel

_Fraction = Annotated[float, Field(ge=0, le=1)]

DRAW_LAW_TOPP = "topp"
"""Drawing time law: time-optimal path parameterisation under the joint limits, then a
jerk-limited pass (:mod:`.topp`)."""
DRAW_LAW_WINDOWS = "windows"
"""Drawing time law of earlier releases: the requested speed capped window by window from the
speed-limit curve (:mod:`.speed_limits`, :mod:`.timing`); kept as the benchmark's baseline."""


class TrajectoryParams(SettingsModel):
    """Everything the trajectory stage can be told; defaults suit a pen on the paper arm.

    Validated as every planner settings model (:mod:`planning.options_model`); :meth:`checked`
    and :meth:`with_` raise :class:`~planning.errors.TrajectoryError` (``trajectory_error``).

    Attributes:
        period_s: servo period; every sample and every segment duration is a whole number of
            periods, s.
        draw_speed_mm_s: the job's drawing speed along the contour, mm/s.
        draw_accel_mm_s2: limit on the tangential (arc-length) acceleration of the drawing time
            law, mm/s^2, for a process that needs one (e.g. an even spray deposit); None (the
            default): none, the joint limits alone bound how fast the tool speeds up and slows
            down (:meth:`tangential_limits`).
        draw_jerk_mm_s3: limit on the tangential jerk of the drawing law's starts and stops
            (its rest envelope), mm/s^3; None (the default): none, the joint jerk limits alone.
            The acceleration limit is checked on the samples by the limit fit; along the contour
            the joint jerk limits bound the jerk.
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
            Most of it: the cap is an estimate, and the limit fit slows what the 8 ms samples
            show over a limit; the tenth left keeps long constant-speed curves (a spiral) from
            the fit's many rounds (0.7 / 0.8 / 0.9 / 0.95 measured on the logo, a spiral and a
            zig-zag star on both presets: 0.8 and 0.9 best overall, 0.95 best on the logo alone).
        topp_ramp_share: the ``topp`` law's jerk-limited pass filters over windows of this
            fraction of the slowest joint's acceleration ramp time a_max / j_max (at least one
            servo period), s/s; longer: gentler acceleration ramps, slower corners; 0 < share.
        fit_window_mm: length of the windows the ``topp`` law's limit fit slows down, mm; short
            (one grid step): a slow-down stays where the samples need it.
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
            the joint-space travel takes over without stopping (decelerating; for legs below
            the clearance, at the highest factor also at zero acceleration or still
            accelerating upwards); the fastest that
            keeps the move rule wins, then each leg's own is searched among its neighbours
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
            in a forked process, where that is safe, each process taking over the other's
            remaining contours when it runs out; the plan is the same, see :mod:`.contour_batch`).
    """

    invalid: ClassVar[type[PlanningError]] = TrajectoryError

    period_s: float = Field(default=0.008, gt=0, description="servo period, s")
    draw_speed_mm_s: float = Field(default=50.0, gt=0, description="drawing speed along the contour, mm/s")
    draw_accel_mm_s2: float | None = Field(
        default=None, gt=0, description="tangential acceleration limit of drawing, mm/s^2 (none: the joint limits alone)")
    draw_jerk_mm_s3: float | None = Field(
        default=None, gt=0, description="tangential jerk limit of drawing, mm/s^3 (none: the joint limits alone)")
    draw_height_mm: float = Field(default=0.0, ge=0, description="tool contact height above the plane, mm")
    clearance_mm: float = Field(default=5.0, ge=0, description="travel height above the plane, mm (> draw_height_mm)")
    smoothing_mm: float = Field(default=0.6, ge=0, description="widest contour smoothing, mm")
    knot_spacing_mm: float = Field(default=0.3, gt=0, description="spline knot spacing, mm")
    corner_scale_mm: float = Field(default=0.6, ge=0, description="corner detection chord length, mm")
    corner_angle_deg: float = Field(default=40.0, ge=0, description="corner detection turn angle, deg")
    deviation_budget_mm: float = Field(default=0.08, ge=0, description="largest spline-to-contour distance, mm")
    ik_spacing_mm: float = Field(default=0.3, gt=0, description="largest spacing of the IK samples, mm")
    curve_margin: float = Field(default=0.5, gt=0, lt=1, description="share of joint a/j limits for path curvature")
    window_mm: float = Field(default=1.0, gt=0, description="length of the drawing law's speed-cap windows, mm")
    draw_law: Literal["topp", "windows"] = Field(default=DRAW_LAW_TOPP, description="drawing time law")
    topp_grid_mm: float = Field(default=0.05, gt=0, description="grid of the topp law's path profile, mm")
    topp_accel_share: float = Field(default=0.8, gt=0, le=1, description="share of the joint acceleration the topp profile uses")
    topp_jerk_share: float = Field(default=0.9, gt=0, le=1, description="share of the joint jerk the topp profile uses")
    topp_ramp_share: float = Field(default=1.0, gt=0, description="jerk pass filter length, as a share of a/j")
    fit_window_mm: float = Field(default=0.05, gt=0, description="window of the limit fit's local slow-down, mm")
    limit_margin: float = Field(default=0.98, gt=0, le=1, description="fraction of each joint limit a contour may use")
    min_speed_factor: float = Field(default=0.005, gt=0, le=1, description="slowest fraction of the requested speed")
    max_fit_iterations: int = Field(default=30, ge=1, description="most slow-down iterations per contour")
    lift_speed_mm_s: float = Field(default=250.0, gt=0, description="lift/lower speed limit, mm/s")
    lift_accel_mm_s2: float = Field(default=10000.0, gt=0, description="lift/lower acceleration limit, mm/s^2")
    lift_jerk_mm_s3: float = Field(default=500000.0, gt=0, description="lift/lower jerk limit, mm/s^3")
    blend_factors: tuple[_Fraction, ...] = Field(
        default=(1.0, 0.8, 0.6, 0.5, 0.4, 0.3, 0.2, 0.1, 0.0), min_length=1,
        description="fractions of the top lift/lower speed tried as the blend speed, each in [0, 1]",
    )
    leg_height_mm: float = Field(default=1.0, gt=0, description="straight leg off / onto the surface, mm")
    clearance_radius_mm: float = Field(
        default=2.0, ge=0, description="no clearance needed this close (in the plane) to a move's ends, mm"
    )
    clearance_step_mm: float = Field(default=5.0, gt=0, description="extra lift per retry, mm")
    max_extra_lift_mm: float = Field(default=60.0, ge=0, description="most extra lift, mm")
    height_tol_mm: float = Field(default=1e-3, gt=0, description="tolerance of the height checks, mm")
    workers: Literal[1, 2] = Field(default=2, description="processes the contours are drawn on")

    @model_validator(mode="after")
    def _clearance_above_drawing(self) -> TrajectoryParams:
        if not self.clearance_mm > self.draw_height_mm:
            raise ValueError(
                f"clearance_mm ({self.clearance_mm}) must be above draw_height_mm ({self.draw_height_mm})"
            )
        return self

    def tangential_limits(self) -> tuple[float, float]:
        """The drawing law's tangential (acceleration mm/s^2, jerk mm/s^3) limits: the job's, or
        ``math.inf`` for one it does not set (the joint limits alone bound it)."""
        return (math.inf if self.draw_accel_mm_s2 is None else self.draw_accel_mm_s2,
                math.inf if self.draw_jerk_mm_s3 is None else self.draw_jerk_mm_s3)
