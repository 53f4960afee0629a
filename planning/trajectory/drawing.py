"""Drawing one contour: Cartesian spline -> raw IK samples -> joint path q(s) -> timed samples.

- Cartesian: natural cubic spline through the contour (:mod:`.cartesian`), placed by arc length.
- Raw IK samples every ``ik_spacing_mm`` of arc length, closer where the path turns (corner
  blends) and at both ends (:func:`raw_arc_lengths`), IK once per
  contour in the configuration carried on from the previous contour; the same IK call also
  solves the contour's own points (Table 4's raw motion), walked backwards after the samples.
- Joint path: the clamped quintic q(s) through them (:mod:`.joint_smoothing`).
- Time law s(t), one of two (``TrajectoryParams.draw_law``):
  ``topp`` (default, :mod:`.topp`): the time-optimal profile under the joint velocity and
  acceleration limits, the tool speed, the job's tangential acceleration and the joint jerk's
  curvature term, on a grid of arc length, then a jerk-limited pass; ``windows`` (the earlier
  law, :mod:`.timing`): the requested speed, capped window by window where the speed-limit
  curve of :mod:`.speed_limits` (corners) asks for less, with per-window tangential limits.
  Either way :mod:`.limits_fit` scales windows' speed caps down where the samples need it.
  Samples q(s(t_k)) every period. Only the law is recomputed when the scales change.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import BSpline, make_interp_spline
from scipy.ndimage import minimum_filter1d

from planning.errors import UnreachableError
from planning.kinematics import JointLimits, Kinematics
from planning.trajectory.cartesian import ContourPath
from planning.trajectory.joint_smoothing import clamped_quintic
from planning.trajectory.params import DRAW_LAW_TOPP, TrajectoryParams
from planning.trajectory.speed_limits import path_derivatives, path_speed_limit, tangential_limits, window_maxima
from planning.trajectory.timing import TimeLaw, capped_law, nominal_duration_s, sample_times, window_caps
from planning.trajectory.topp import (
    PathLaw, curvature_jerk_cap, max_velocity_curve, ramp_path_jerk, rest_envelope, smooth_in_time, topp_passes,
)
from planning.workplane import WorkPlane

_START_JERK_SHARE = 1.0
"""Share of each joint's jerk limit the rest envelope's path jerk may use at a contour's start
(the joint moving fastest per mm along the start's ramp binds, :func:`.topp.ramp_path_jerk`):
all of it, since the limit fit checks the stencils across the start on the move's own samples
(:func:`.limits_fit.fit_contour`)."""
_END_JERK_SHARE = 0.5
"""The same at a contour's end: half, the other half left to the stencils across the end that
the lift after it adds (the lift is fitted with rest before it, and the jerk of a lift from rest
starts at its full value; checking that junction on both sides' samples made some lifts unable
to fit at all)."""
_END_REFINE = 3
"""Spacings at each end of a contour sampled ten times denser (the clamped ends bend the
quintic most there)."""
_TURN_PER_SAMPLE_RAD = 0.15
"""Most tangent turn between consecutive raw IK samples (~8.6 deg), rad."""
_TURN_GRID_MM = 0.02
"""Arc-length step on which the path's curvature is integrated to place the raw samples, mm."""
_JERK_REFINE = 4
"""The ``topp`` law's curvature jerk cap averages q''' on a grid this many times finer than
its own (a servo period at a corner's speed spans only a few of its steps)."""
MIN_SAMPLE_STEP_MM = 1e-3
"""Least arc-length step between raw IK samples, mm: the quintic interpolating spline
(``make_interp_spline``) needs strictly increasing parameters, and two samples closer than this
(a thirtieth of the finest end spacing) would only make its system ill-conditioned."""


@dataclass(frozen=True)
class PreparedContour:
    """Geometry, raw IK, joint path and speed caps of one contour.

    Attributes:
        path: the Cartesian spline.
        s_raw: (N,) arc lengths of the raw IK samples, 0 .. length, mm.
        q_raw: (N, 6) IK at those points (tool at the contact height), rad.
        joint_path: the clamped quintic q(s) through them (rad; s in mm).
        s_points, q_points: the contour's own points (consecutive repeats dropped): their arc
            length along the polyline scaled to the spline's length (M,) mm, and their IK (M, 6)
            rad (Table 4's raw motion, see :meth:`ContourDrawer.raw_motion`).
        edges, caps: the law's windows (W + 1,) mm and their speed caps (W,) mm/s from the
            speed-limit curve.
        g1, g2: (W, 6) per-window max |q'| and |q''| (rad/mm, rad/mm^2), which bound the
            tangential acceleration and jerk of each window (:mod:`.speed_limits`; ``windows``
            law only, else empty).
        grid: the ``topp`` law's constraints (None for ``windows``).
    """

    path: ContourPath
    s_raw: np.ndarray
    q_raw: np.ndarray
    joint_path: BSpline
    s_points: np.ndarray
    q_points: np.ndarray
    edges: np.ndarray
    caps: np.ndarray
    g1: np.ndarray
    g2: np.ndarray
    grid: ToppGrid | None = None


@dataclass(frozen=True)
class ToppGrid:
    """Constraints of the ``topp`` law on its uniform arc-length grid (:mod:`.topp`).

    Attributes:
        s: (N,) grid, 0 .. L, mm.
        x_max: (N,) largest sdot^2 there (joint velocity, acceleration, curvature jerk, tool
            speed), mm^2/s^2.
        alpha, beta: (N, 6) acceleration bound coefficients (:func:`.topp.max_velocity_curve`).
        window: (N,) index of the fit window each grid point falls in.
    """

    s: np.ndarray
    x_max: np.ndarray
    alpha: np.ndarray
    beta: np.ndarray
    window: np.ndarray


@dataclass(frozen=True)
class SampledContour:
    """One contour drawn under one set of window caps.

    Attributes:
        law: the time law (:class:`.timing.TimeLaw` or :class:`.topp.PathLaw`).
        caps: (W,) window speed caps used, mm/s.
        s: (M,) arc length at each final sample, mm.
        q: (M, 6) final samples every period from t = 0 (rest) to the end (rest), rad.
    """

    law: TimeLaw | PathLaw
    caps: np.ndarray
    s: np.ndarray
    q: np.ndarray

    @property
    def duration_s(self) -> float:
        """Drawing time, s (whole periods)."""
        return self.law.duration_s


def raw_arc_lengths(path: ContourPath, spacing_mm: float) -> np.ndarray:
    """Arc lengths (mm) of the raw IK samples along ``path``: every ``spacing_mm`` or less, closer
    where the path turns (at most ``_TURN_PER_SAMPLE_RAD`` of tangent turn between samples, so a
    corner blend of a fraction of a millimetre gets several samples and the quintic through them
    follows it), and ten times denser within ``_END_REFINE`` spacings of both ends.

    Guarantee: from 0 to ``path.length_mm`` exactly, strictly increasing by at least
    ``MIN_SAMPLE_STEP_MM``, at least 5 values (a quintic through them is well posed)."""
    length_mm = path.length_mm
    grid = np.linspace(0.0, length_mm, max(int(np.ceil(length_mm / _TURN_GRID_MM)), 4) + 1)
    u = path.parameter(grid)
    d1, d2 = path.at_parameter(u, 1), path.at_parameter(u, 2)
    curvature = np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / np.maximum(np.linalg.norm(d1, axis=1), 1e-12) ** 3
    turn = np.r_[0.0, np.cumsum(0.5 * (curvature[1:] + curvature[:-1]) * np.diff(grid))]
    measure = grid / spacing_mm + turn / _TURN_PER_SAMPLE_RAD  # samples "owed" up to each grid point
    n = max(int(np.ceil(measure[-1])), 4)
    base = np.interp(np.linspace(0.0, measure[-1], n + 1), measure, grid)
    reach = min(_END_REFINE * spacing_mm, length_mm / 4)
    fine = np.linspace(0.0, reach, int(np.ceil(10 * reach / spacing_mm)) + 1)
    s = np.unique(np.r_[base, fine, length_mm - fine, length_mm])
    keep = np.r_[True, np.diff(s) >= MIN_SAMPLE_STEP_MM]
    s = s[keep]
    s[-1] = length_mm  # (the end replaces a sample just before it, keeping the step)
    return s


class ContourDrawer:
    """Builds drawing samples for one job's robot, plane, limits and parameters."""

    def __init__(self, kinematics: Kinematics, work_plane: WorkPlane, limits: JointLimits, params: TrajectoryParams) -> None:
        self.kin = kinematics
        self.plane = work_plane
        self.limits = limits
        self.params = params

    def prepare(self, drawn_points: np.ndarray, closed: bool, q_seed: np.ndarray) -> PreparedContour:
        """Spline, IK, joint path and caps for points (n, 2) mm in drawing order (a closed
        contour ends on its first point), configuration from ``q_seed``.

        Raises:
            UnreachableError: a raw sample has no IK solution in the configuration.
        """
        p = self.params
        path = ContourPath(
            drawn_points, closed, smoothing_mm=p.smoothing_mm, spacing_mm=p.knot_spacing_mm,
            corner_scale_mm=p.corner_scale_mm, corner_angle_deg=p.corner_angle_deg,
            deviation_budget_mm=p.deviation_budget_mm,
        )
        s_raw = raw_arc_lengths(path, p.ik_spacing_mm)
        pts = np.asarray(drawn_points, dtype=np.float64)
        step = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        keep = np.r_[True, step > 1e-9]
        s_points = np.r_[0.0, np.cumsum(step[keep[1:]])]
        s_points *= path.length_mm / s_points[-1]
        # One IK path: the spline samples, then the contour's own points backwards (the spline
        # ends where the points end, so the path is continuous and in one configuration).
        poses = self.plane.tool_poses(np.vstack([path.position(s_raw), pts[keep][::-1]]), p.draw_height_mm)
        res = self.kin.ik_path(poses, q_seed)
        bad = res.first_failure()
        if bad is not None:
            what = "drawing sample" if bad < len(s_raw) else "contour point"
            raise UnreachableError(bad, poses[bad, :3, 3], f"{what} has no IK solution in the chosen configuration")
        q_raw, q_points = res.q[: len(s_raw)], res.q[len(s_raw):][::-1]
        joint_path = clamped_quintic(s_raw, q_raw)
        # The clamped ends (q' = q'' = 0 in s) are a parameterisation artefact that the law's
        # rest start hides (s ~ t^3 there): the constraints come from the same samples'
        # unclamped (not-a-knot) quintic; limits_fit checks what the clamped path really does.
        free = make_interp_spline(s_raw, q_raw, k=5)
        if p.draw_law == DRAW_LAW_TOPP:
            edges, caps, grid = self._topp_grid(path.length_mm, free)
            empty = np.zeros((len(caps), q_raw.shape[1]))
            return PreparedContour(path, s_raw, q_raw, joint_path, s_points, q_points, edges, caps, empty, empty, grid)
        derivs = path_derivatives(s_raw, free, p.period_s * p.draw_speed_mm_s)
        v_limit = path_speed_limit(derivs, self.limits, p.curve_margin)
        edges, caps = window_caps(s_raw, v_limit, path.length_mm, p.window_mm, p.draw_speed_mm_s)
        g1, g2 = (window_maxima(s_raw, d, edges) for d in derivs[:2])
        return PreparedContour(path, s_raw, q_raw, joint_path, s_points, q_points, edges, caps, g1, g2)

    def _topp_grid(self, length_mm: float, free: BSpline) -> tuple[np.ndarray, np.ndarray, ToppGrid]:
        """Fit windows (W + 1,) mm, their caps (W,) mm/s (largest sqrt(x_max) inside) and the
        ``topp`` law's grid constraints along the unclamped joint path ``free`` (q(s), rad)."""
        p, lim = self.params, self.limits
        s = np.linspace(0.0, length_mm, max(int(np.ceil(length_mm / p.topp_grid_mm)), 8) + 1)
        d1, d2 = free(s, 1), free(s, 2)
        a_tan, j_tan = p.tangential_limits()
        x_max, alpha, beta = max_velocity_curve(d1, d2, lim.v_max, p.topp_accel_share * lim.a_max,
                                                p.draw_speed_mm_s, a_tan)
        x_jerk = self._jerk_cap(s, free) ** 2
        v = p.draw_speed_mm_s
        start_jerk = ramp_path_jerk(s, d1, _START_JERK_SHARE * lim.j_max, v, a_tan, j_tan)
        end_jerk = ramp_path_jerk(length_mm - s[::-1], d1[::-1], _END_JERK_SHARE * lim.j_max, v, a_tan, j_tan)
        envelope = rest_envelope(s, length_mm, start_jerk, a_tan, end_jerk)
        x_max = np.minimum(np.minimum(x_max, x_jerk), envelope**2)
        edges = np.linspace(0.0, length_mm, max(int(np.ceil(length_mm / p.fit_window_mm)), 1) + 1)
        window = np.clip(np.searchsorted(edges, s, side="right") - 1, 0, len(edges) - 2)
        caps = np.zeros(len(edges) - 1)
        np.maximum.at(caps, window, np.sqrt(x_max))
        return edges, caps, ToppGrid(s, x_max, alpha, beta, window)

    def _jerk_cap(self, s: np.ndarray, free: BSpline) -> np.ndarray:
        """(N,) curvature jerk speed cap (mm/s) at the ``topp`` grid ``s`` (mm) along the joint
        path ``free``: :func:`.topp.curvature_jerk_cap` of its q''' on a grid ``_JERK_REFINE``
        times finer, each grid point taking the least cap within half a grid step."""
        p = self.params
        fine = np.linspace(0.0, float(s[-1]), (len(s) - 1) * _JERK_REFINE + 1)
        cap = curvature_jerk_cap(free(fine, 3), float(fine[1]), p.topp_jerk_share * self.limits.j_max, p.period_s,
                                 p.draw_speed_mm_s)
        return minimum_filter1d(cap, _JERK_REFINE + 1, mode="nearest")[::_JERK_REFINE]

    def raw_motion(self, prepared: PreparedContour, sampled: SampledContour) -> tuple[np.ndarray, np.ndarray]:
        """Table 4's "raw" joint motion: IK of the contour's own points (as extracted, in drawing
        order, before any Cartesian smoothing), each at the time the contour's law reaches its
        arc length along the polyline (scaled to the spline's length).

        Returns:
            times (M,) s, strictly increasing from 0 to the law's duration, and joint angles
            (M, 6) rad.
        """
        t, rising = self._rising_times(prepared.s_points, sampled)
        return t, prepared.q_points[rising]

    def spline_motion(self, prepared: PreparedContour, sampled: SampledContour) -> tuple[np.ndarray, np.ndarray]:
        """The paper's "raw IK samples": the IK of the Cartesian spline samples (``q_raw`` at
        ``s_raw``), each at the time the contour's law reaches it; times (M,) s, angles (M, 6) rad."""
        t, rising = self._rising_times(prepared.s_raw, sampled)
        return t, prepared.q_raw[rising]

    def _rising_times(self, s: np.ndarray, sampled: SampledContour) -> tuple[np.ndarray, np.ndarray]:
        """Times (s) at which the law reaches arc lengths ``s`` (mm, non-decreasing, 0 .. length),
        ends pinned to 0 and the duration, and the mask of the strictly rising ones."""
        t = sampled.law.times_at(s, self.params.period_s)
        t[0], t[-1] = 0.0, sampled.duration_s
        rising = np.r_[True, np.diff(t) > 0]
        return t[rising], rising

    def nominal_duration(self, prepared: PreparedContour) -> float:
        """Rest-to-rest time over the contour at the requested speed and the job's tangential
        limits, no caps (the lower bound the benchmark uses), s."""
        p = self.params
        return nominal_duration_s(prepared.path.length_mm, p.draw_speed_mm_s, *p.tangential_limits(), p.period_s)

    def sample(self, prepared: PreparedContour, scale: np.ndarray, accel_scale: np.ndarray | None = None) -> SampledContour:
        """Samples q(s(t_k)) every period, each window's speed cap and tangential limits
        multiplied by ``scale`` (W,) (1 = as prepared); the ``topp`` law scales each window's
        joint acceleration budget by ``accel_scale`` (W,) too (default ``scale``)."""
        p = self.params
        length = prepared.path.length_mm
        caps = prepared.caps * scale
        if prepared.grid is not None:
            law = self._topp_law(prepared.grid, scale, scale if accel_scale is None else accel_scale)
            s = np.clip(law.arc_length(sample_times(law.duration_s, p.period_s)), 0.0, length)
            s = np.maximum.accumulate(s)
            s[-1] = length
            return SampledContour(law, caps, s, prepared.joint_path(s))
        accel, jerk = tangential_limits(prepared.g1, prepared.g2, caps, self.limits, p.curve_margin,
                                        *p.tangential_limits())
        accel, jerk = accel * scale, jerk * scale
        law = capped_law(prepared.edges, caps, accel, jerk, p.period_s)
        s = np.clip(law.arc_length(sample_times(law.duration_s, p.period_s)), 0.0, length)
        s[-1] = length
        return SampledContour(law, caps, s, prepared.joint_path(s))

    def _topp_law(self, grid: ToppGrid, scale: np.ndarray, accel_scale: np.ndarray) -> PathLaw:
        """The ``topp`` law (:mod:`.topp`) with each fit window's x_max scaled by ``scale`` (W,)^2
        and its joint acceleration budget by min(``scale``, ``accel_scale``)."""
        p = self.params
        step = float(grid.s[1] - grid.s[0])
        f, fa = scale[grid.window], np.minimum(scale, accel_scale)[grid.window]
        # a window's joint acceleration budget scales with fa (a jerk from an acceleration
        # reversal scales with the acceleration, not the speed); x_max min(f^2, fa) stays
        # feasible under it (every acceleration bound on x is linear in alpha)
        x_scale = np.minimum(f**2, fa)
        sdot = topp_passes(grid.x_max * x_scale, grid.alpha * fa[:, None], grid.beta, step, p.tangential_limits()[0])
        width = max(p.period_s, p.topp_ramp_share * float(np.max(self.limits.a_max / self.limits.j_max)))
        smooth = smooth_in_time(sdot, step, width)
        return PathLaw(grid.s, smooth, p.period_s)
