"""Moves between contours: lift along the normal, travel, lower onto the next entry.

Also the approach from home (travel, lower) and the return to home (lift, travel).

- Lift / lower legs are straight lines along the plane normal above the exit / entry point: a
  1-DOF ruckig profile in height from rest at the contact height to the top (the leg height
  and up, the clearance, or the clearance + any extra lift), where it arrives moving up at
  ``v_top`` with acceleration ``-a_top``, mapped through the leg's joint path q(h) (IK on a
  fine height grid up to the clearance, quintic interpolation: :class:`LegLine`; lower tops
  share it). The lower leg is the time reverse of a lift leg. Straight legs never drag the
  tool sideways over the work. A leg's Cartesian limits are ``margin`` x each joint limit /
  max |dq/dh| along its line (at most the ``lift_*`` parameters; rounded down to a 0.5 %
  ladder so that the height profiles of the job's legs are a few memoised ones).
- The travel is one 6-DOF joint-space ruckig segment, at the joint limits, from the joint state
  at the top of the lift leg (q, qdot = q' v_top, qddot = q'' v_top^2 - q' a_top) to the joint
  state at the top of the lower leg, so the motion does not stop at the lifted points and the
  vertical turn-around continues through the travel (intermediate waypoints are not available
  offline). A joint whose end state would mirror its start exactly (ruckig cannot plan that)
  gets a lower leg decelerating a little harder (:func:`_mirrored`). Legs and travel keep
  their time-optimal durations; only the move's total is rounded up to whole periods, the
  travel stretched to fill it and sampled off its own start (:class:`_Candidate`).
- Candidates: each leg's top state is (blend, deceleration): v_top = ``blend`` x the highest
  speed the leg can reach within its length, a_top = ``_TOP_DECELERATION`` x its acceleration
  limit (0 when v_top = 0: the tool must not start falling at the top), for each blend factor;
  for legs below the clearance also each of ``_FAST_TOP_DECELERATIONS`` (zero, or still
  accelerating upwards) at the highest blend factor. A candidate is accepted only if FK of its samples keeps the move rule
  of :mod:`.clearance` (straight legs of ``leg_height_mm``, at or above it in between, at or
  above the clearance farther than ``clearance_radius_mm`` from both ends, never below the
  contact height). The fastest clear one with the same top state at both legs is taken, then
  each leg's top state alone is searched among the ``_NEIGHBOURS`` nearest top states (the two
  ends of a move differ). If no candidate is clear, the tops are raised by
  ``clearance_step_mm`` and all are tried again, up to ``max_extra_lift_mm``; a dip is never
  accepted. Between two contour points the legs may end below the clearance, the travel's own
  rise carrying the tool over it away from the ends: a hop between points at most 2
  ``clearance_radius_mm`` apart (every point between them can lie within a radius of one end)
  takes the first clear move with legs of 1, 2, ... leg heights below the clearance (on the
  jaka-zu7 the joint-space travel between 1 mm legs can sag below 1 mm), before legs to the
  clearance; a longer move takes legs of ``_LONG_LOW_LEGS`` leg heights or fewer where they
  keep the rule and are faster than the legs to the clearance.
- Limit fit: legs start at ``_LEG_MARGIN`` of the joint limits. The leg path's curvature terms
  (q'' hdot^2, 3 q'' hdot hddot, ...) and the 8 ms sampling are not in that bound, so the
  chosen candidate's finite-difference v, a, j (the validator's definition, with the rest states
  before and after the move included so the stencils across its ends are checked) are measured;
  a leg whose stencils exceed a limit (by the ratio r; the lift owns the stencils up to the
  middle of the travel, the lower leg the rest) gets its margin divided by r (the Cartesian
  limits scale each joint derivative at least linearly) and the move is searched again.
"""

from __future__ import annotations

import copy
import logging
import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from scipy.interpolate import make_interp_spline

from planning.errors import TrajectoryError, UnreachableError
from planning.kinematics import JointLimits, Kinematics
from planning.trajectory.clearance import MoveRule, job_rule, move_violations
from planning.trajectory.differences import STENCIL_PAD, sample_ratios
from planning.trajectory.params import TrajectoryParams
from planning.trajectory.profiles import Segment, plan_segment, segment_duration
from planning.trajectory.timing import reachable_speed
from planning.workplane import WorkPlane

log = logging.getLogger(__name__)

_HEADROOM = 1.0 - 1e-6
"""Joint segments are planned at this fraction of the limits: ruckig runs at its limits exactly,
and the validator's finite differences must not see rounding above them."""
_LEG_MARGIN = 1.0 - 1e-6
"""Share of each joint limit a straight lift / lower leg is first planned at (lowered per leg by
the limit fit where its samples need it)."""
_TOP_DECELERATION = 0.7
"""Deceleration at the top of a leg that arrives moving, as a fraction of its acceleration
limit: the vertical turn-around starts in the leg, so the travel need not first ramp its
acceleration up (on the benchmark 0.7 and 0.9 are as fast, 0.5 and 0 slower for legs to the
clearance)."""
_FAST_TOP_DECELERATIONS = (-1.0, -0.5, 0.0)
"""Decelerations (fractions of the acceleration limit; negative: still accelerating upwards)
also tried at the top of a leg below the clearance arriving at the highest blend factor (legs
to the clearance gain nothing from them on the bench's logo). A leg of the leg height is
over before its acceleration could ramp down: handing the travel a tool still accelerating
upwards lets the travel's own rise carry it over the clearance (on the bench's jaka-zu7 logo
nearly every move takes one of these at both ends)."""
_NEIGHBOURS = 2
"""A leg's own top state is searched among this many blend factors either side of the best
common one."""
_MIRROR_NUDGE = 1e-3
"""Added to the lower leg's deceleration fraction when its top state would mirror the lift's
(see :func:`_mirrored`)."""
_FIT_SLACK = 0.995
"""A lowered leg margin is set this much below the margin / overshoot ratio."""
_MAX_FITS = 6
"""Most margin-lowering rounds per move before it is rejected."""
_LIMIT_LADDER = 1.005
"""A leg's Cartesian limits are rounded down to powers of this ratio, so that the height
profiles of most legs of a job are the same few (memoised)."""
_LEG_GRID_MM = 0.5
"""Height step of the IK grid a leg's joint path q(h) interpolates, mm."""
_GRID_TOL = 1e-9
"""Durations within this many periods of a whole number of periods count as whole."""
_HEIGHT_TOL_MM = 1e-6
"""How far a leg's height profile may leave [bottom, top] or turn back (rounding), mm."""
_LONG_LOW_LEGS = 2
"""A move longer than two clearance radii tries legs of at most this many leg heights below the
clearance (2 mm by default: on the bench's logo legs of 3 and 4 mm too win nothing on the
jaka-zu7 and 0.4 s of 32 s on the paper arm, for 20 to 50 % more move-planning CPU)."""
_LONG_LOW_TRIES = 5
"""A longer move's search with legs below the clearance FK-checks at most this many of its
fastest candidates per top state phase, and gives up that leg height if none keeps the rule
(there the travel usually cannot rise to the clearance in time: on the bench's logo 5 loses no
move on either preset and halves the failed checks on the paper arm; 2 loses 0.3 s of moves)."""


Top = tuple[float, float]
"""A leg's top state: (blend, deceleration): v_top / the highest speed the leg can reach within
its length, a_top / its acceleration limit."""


@dataclass(frozen=True)
class Transit:
    """A planned move.

    Attributes:
        q: (n, 6) samples after the start state, every period, rad; the last is the target.
        duration_s: n periods, s.
        tops: (lift, lower) top states chosen (:data:`Top`; (0, 0) for a missing leg).
        margins: (lift, lower) share of the joint limits the legs were planned at
            (``_LEG_MARGIN`` unless the limit fit lowered it).
        extra_lift_mm: lift added above the clearance to keep the travel above it, mm; negative
            for a hop between close points (legs of ``leg_height_mm`` only: the leg top minus
            the clearance).
    """

    q: np.ndarray
    duration_s: float
    tops: tuple[Top, Top]
    margins: tuple[float, float]
    extra_lift_mm: float

    @property
    def blend(self) -> float:
        """The larger blend factor of the two legs (0 = the move stops at the lifted points)."""
        return max(top[0] for top in self.tops)


@dataclass(frozen=True)
class Leg:
    """A straight lift leg above a plane point, from rest at the contact height to the top.

    Attributes:
        q: (m + 1, 6) samples every period from the bottom (rest), rad: the last at or before
            the top (m = floor(duration / period)).
        duration_s: time from the bottom to the top, s (not a whole number of periods).
        top_position, top_velocity, top_acceleration: (6,) joint state at the top, rad, rad/s,
            rad/s^2 (moving up).
    """

    q: np.ndarray
    duration_s: float
    top_position: np.ndarray
    top_velocity: np.ndarray
    top_acceleration: np.ndarray


class LegLine:
    """The joint path q(h) along the normal above one plane point: IK once on a fine height grid
    (every ``_LEG_GRID_MM``), a quintic interpolating spline through it, and the legs along it.
    A leg's Cartesian limits are the ``lift_*`` parameters lowered so that ``margin`` x each
    joint limit / max |dq/dh| along the line is not exceeded (the gains barely change over a
    leg, so a constant limit at the worst one loses little), rounded down to powers of
    ``_LIMIT_LADDER`` so that the height profiles are shared between lines. Legs are memoised
    per (blend, deceleration, margin): the lift off a closed contour's exit and the lower onto
    its entry run along the same line."""

    def __init__(self, planner: "TransitPlanner", xy: np.ndarray, q_bottom: np.ndarray, top_mm: float,
                 bottom_mm: float | None = None) -> None:
        p, lim = planner.params, planner.limits
        self.caps = np.array([p.lift_speed_mm_s, p.lift_accel_mm_s2, p.lift_jerk_mm_s3])
        self.xy = np.asarray(xy, dtype=np.float64)
        self.q_bottom = np.asarray(q_bottom, dtype=np.float64)
        self.top_mm = top_mm
        self.bottom_mm = p.draw_height_mm if bottom_mm is None else bottom_mm
        n = max(int(np.ceil((top_mm - self.bottom_mm) / _LEG_GRID_MM)), 5)
        h = np.linspace(self.bottom_mm, top_mm, n + 1)
        self.path = make_interp_spline(h, planner.ik_above(self.xy, h, self.q_bottom), k=5)
        gain = np.abs(self.path(h, 1)).max(axis=0) + 1e-12
        self.joint_share = np.array([np.min(x / gain) for x in (lim.v_max, lim.a_max, lim.j_max)])
        self._set_top(top_mm)
        self.period_s = p.period_s
        self._legs: dict[tuple[float, float, float], Leg | None] = {}

    def starts(self, q_bottom: np.ndarray, bottom_mm: float | None) -> bool:
        """Whether the line starts from joint state ``q_bottom`` (rad) at ``bottom_mm`` (None:
        any bottom height)."""
        return np.array_equal(self.q_bottom, q_bottom) and (bottom_mm is None or self.bottom_mm == bottom_mm)

    def lowered(self, top_mm: float) -> "LegLine":
        """The same line ending at ``top_mm`` (mm, between its bottom and its top): its IK path
        and joint gains (the worst over the whole line: a little conservative) are shared, the
        legs are its own."""
        line = copy.copy(self)
        line._set_top(top_mm)
        line._legs = {}
        return line

    def _set_top(self, top_mm: float) -> None:
        """End the line at ``top_mm`` (mm): the joint position, slope dq/dh and curvature
        d2q/dh2 there."""
        self.top_mm = top_mm
        top = np.array([top_mm])
        self.top_position, self.top_slope, self.top_curvature = (self.path(top, k)[0] for k in range(3))

    def cartesian_limits(self, margin: float) -> np.ndarray:
        """(3,) speed (mm/s), acceleration (mm/s^2), jerk (mm/s^3) of a leg at ``margin`` of the
        joint limits, rounded down to powers of ``_LIMIT_LADDER``."""
        exact = np.minimum(self.caps, margin * self.joint_share)
        return _LIMIT_LADDER ** np.floor(np.log(exact) / np.log(_LIMIT_LADDER))

    def leg(self, blend: float, deceleration: float, margin: float) -> Leg | None:
        """Leg from rest at the bottom to the top at ``margin`` of the joint limits, arriving at
        ``blend`` (0..1) x the highest speed it can reach within its length and decelerating at
        ``deceleration`` (0..1) x its acceleration limit; None if that top state cannot be
        reached without leaving [bottom, top] or turning back."""
        key = (blend, deceleration, margin)
        if key not in self._legs:
            v, a, j = self.cartesian_limits(margin)
            law = _height_law(self.top_mm - self.bottom_mm, v, a, j, blend, deceleration, self.period_s)
            if law is None:
                self._legs[key] = None
            else:
                h, v_top, a_top, duration_s = law
                self._legs[key] = Leg(self.path(self.bottom_mm + h), duration_s, self.top_position,
                                      self.top_slope * v_top, self.top_curvature * v_top**2 - self.top_slope * a_top)
        return self._legs[key]


@lru_cache(maxsize=4096)
def _height_law(
    length_mm: float, v: float, a: float, j: float, blend: float, deceleration: float, period_s: float
) -> tuple[np.ndarray, float, float, float] | None:
    """A lift's time-optimal height law above the bottom under the leg limits ``v``, ``a``, ``j``
    (mm/s, mm/s^2, mm/s^3): its samples every period from the bottom (mm, 0 .. ``length_mm``;
    the last at or before the top), top speed v_top (mm/s), deceleration a_top (mm/s^2) and
    duration (s, not rounded to periods: the move rounds its total, see :class:`_Candidate`);
    None if the top state cannot be reached without leaving the leg or turning back. Memoised:
    the ladder-rounded limits of most legs of a job coincide."""
    one = np.ones(1)
    v_top = blend * reachable_speed(0.0, length_mm, a, j, v)
    a_top = deceleration * a
    try:
        seg = plan_segment(0.0 * one, length_mm * one, v * one, a * one, j * one, period_s, None, v_top * one,
                           None, -a_top * one, discrete=False)
    except TrajectoryError:
        return None
    t = np.arange(int(math.floor(seg.duration_s / period_s + _GRID_TOL)) + 1) * period_s
    h = np.append(seg.evaluate(t)[0][:, 0], length_mm)
    if (np.diff(h).min(initial=0.0) < -_HEIGHT_TOL_MM or h.min() < -_HEIGHT_TOL_MM
            or h.max() > length_mm + _HEIGHT_TOL_MM):
        return None
    h = np.clip(h[:-1], 0.0, length_mm)
    if t[-1] >= seg.duration_s - _GRID_TOL * period_s:
        h[-1] = length_mm
    h.flags.writeable = False
    return h, v_top, a_top, seg.duration_s


def clear_leg_memo() -> None:
    """Empty the memo of leg height profiles (see :func:`planning.trajectory.clear_memo`)."""
    _height_law.cache_clear()


@dataclass
class _Candidate:
    """One candidate move: optional lift leg, the joint-space travel, optional lower leg.

    The travel is held as its :func:`.profiles.plan_segment` arguments (start, end, limits,
    period, boundary velocities and accelerations; continuous duration) and its time-optimal
    duration T2 (s): most candidates are only ranked by their duration.

    The legs' and the travel's time-optimal durations T1, T2, T3 are not whole periods; the move
    takes N = ceil((T1 + T2 + T3) / period) periods, the travel stretched to N period - T1 - T3
    (ruckig ``minimum_duration``, planned by :meth:`stretch` only for candidates that are
    FK-checked): sample k is the lift's k-th (on its grid from the move's start), the travel's at
    k period - T1 (off its own start), or the lower leg's (N - k)-th (on its grid from the move's
    end), so one rounding is lost per move instead of three.
    """

    up: Leg | None
    travel_args: tuple[np.ndarray | float | None, ...]
    travel_s: float
    down: Leg | None
    tops: tuple[Top, Top]
    period_s: float
    limits: tuple[np.ndarray, np.ndarray, np.ndarray]
    periods: int = 0
    stretched: Segment | None = None

    def __post_init__(self) -> None:
        self.periods = max(int(math.ceil(self._legs_in_periods + self.travel_s / self.period_s - _GRID_TOL)), 1)

    @property
    def _t_up(self) -> float:
        """T1, s (0 without a lift leg)."""
        return 0.0 if self.up is None else self.up.duration_s

    @property
    def _legs_in_periods(self) -> float:
        """(T1 + T3) / period (not whole)."""
        return (self._t_up + (0.0 if self.down is None else self.down.duration_s)) / self.period_s

    def stretch(self, below: float) -> bool:
        """Plan the travel to make the move a whole number of periods, at least ``periods``
        (one more at a time while ruckig cannot take that duration exactly, while fewer than
        ``below``); False if it cannot."""
        travel = None
        while self.periods < below:
            if travel is None:  # the time-optimal travel's phase tables: only for a candidate that is checked
                travel = plan_segment(*self.travel_args, discrete=False)
            target = (self.periods - self._legs_in_periods) * self.period_s
            if target <= travel.duration_s + _GRID_TOL * self.period_s:
                self.stretched = travel
                return True
            v, a, j = self.limits
            state = travel.phase_state
            try:
                seg = plan_segment(travel.start, travel.end, v, a, j, self.period_s,
                                   state[:, 0, 1], state[:, -1, 1], state[:, 0, 2], state[:, -1, 2],
                                   discrete=False, minimum_duration_s=target)
            except TrajectoryError:
                return False
            if abs(seg.duration_s - target) <= _GRID_TOL * self.period_s:
                self.stretched = seg
                return True
            self.periods += 1
        return False

    def samples(self) -> np.ndarray:
        """(n, 6) samples after the start state, every period, rad (after :meth:`stretch`)."""
        if self.stretched is None:
            raise TrajectoryError("a move's samples were asked for before its travel was stretched")
        n_up = 0 if self.up is None else len(self.up.q) - 1
        first_down = self.periods + 1 if self.down is None else max(self.periods - len(self.down.q) + 1, n_up + 1)
        k = np.arange(n_up + 1, first_down)
        parts = [] if self.up is None else [self.up.q[1:]]
        parts.append(self.stretched.evaluate(k * self.period_s - self._t_up)[0])
        if self.down is not None:
            parts.append(self.down.q[self.periods - first_down:: -1])
        return np.vstack(parts)

    def leg_ratios(self, q_from: np.ndarray, q: np.ndarray, limits: JointLimits) -> np.ndarray:
        """(2,) worst finite-difference |v|/v_max, |a|/a_max, |j|/j_max over the stencils of the
        lift and of the lower half of the move (split in the middle of the travel; all to the
        leg there is if one is missing), at rest before ``q_from`` and after ``q`` (rad)."""
        padded = np.vstack([np.repeat(q_from[None], STENCIL_PAD, axis=0), q,
                            np.repeat(q[-1:], STENCIL_PAD - 1, axis=0)])
        n_up = 0 if self.up is None else len(self.up.q) - 1
        n_down = 0 if self.down is None else len(self.down.q) - 1
        split = STENCIL_PAD - 1 + n_up + (self.periods - n_up - n_down) // 2
        if self.up is None:
            split = 0
        elif self.down is None:
            split = len(padded)
        worst = sample_ratios(padded, self.period_s, limits.v_max, limits.a_max, limits.j_max).max(axis=1)
        return np.array([worst[:split].max(initial=0.0), worst[split:].max(initial=0.0)])


def _mirrored(up: Leg, down: Leg) -> bool:
    """Whether some moving joint ends the travel in the mirror image of its start state (same
    position and acceleration, opposite velocity: a lift and a lower along lines with the same
    joint gain, as a SCARA's vertical axis or a gantry has). That degenerate input makes ruckig
    0.19 fail, or crash the process; the lower leg is then planned with its deceleration
    fraction raised by ``_MIRROR_NUDGE`` (the move still reports the top state asked for)."""
    same = np.abs(up.top_position - down.top_position) <= 1e-12
    if not same.any():  # the common case: a cheap exit
        return False
    for a, b in ((up.top_velocity, down.top_velocity), (up.top_acceleration, down.top_acceleration)):
        same &= np.abs(a - b) <= 1e-12 * np.abs(a) + 1e-15
    return bool(np.any(same & (np.abs(up.top_velocity) > 0.0)))


def _low_tops(rule: MoveRule) -> tuple[float, ...]:
    """Leg tops (mm above the plane) tried below the clearance for a move between two contour
    points: from the contact height + the leg height up in steps of the leg height, below the
    clearance; none when the rule has no disc to blend in (radius 0: legs to the clearance)."""
    if rule.radius_mm <= rule.tol_mm:
        return ()
    n = int(math.ceil((rule.clearance_mm - rule.draw_height_mm) / rule.leg_height_mm - 1e-9)) - 1
    return tuple(rule.draw_height_mm + k * rule.leg_height_mm for k in range(1, n + 1))


class TransitPlanner:
    """Plans the moves of one job (robot, plane, limits, parameters fixed)."""

    def __init__(self, kinematics: Kinematics, work_plane: WorkPlane, limits: JointLimits, params: TrajectoryParams) -> None:
        self.kin = kinematics
        self.plane = work_plane
        self.limits = limits
        self.params = params
        self._lines: dict[tuple[float, float, float], LegLine] = {}
        self._tops: list[Top] = [(b, _TOP_DECELERATION if b > 0 else 0.0) for b in params.blend_factors]
        fast = max(params.blend_factors)
        self._low_states: list[Top] = [(fast, d) for d in _FAST_TOP_DECELERATIONS if fast > 0] + self._tops
        self._rule = job_rule(params)
        self._low_tops = _low_tops(self._rule)

    def leg_poses(self, xy: np.ndarray, heights: np.ndarray) -> np.ndarray:
        """(N, 4, 4) tool poses (mm) ``heights`` (N,) mm above plane point ``xy`` (mm) along a
        leg: the plane's drawing orientation."""
        return self.plane.tool_poses(np.repeat(np.asarray(xy, dtype=np.float64).reshape(1, 2), len(heights), axis=0), heights)

    def ik_above(self, xy: np.ndarray, heights: np.ndarray, q_seed: np.ndarray) -> np.ndarray:
        """(N, 6) IK (rad) of the leg poses ``heights`` (N,) mm above plane point ``xy`` (mm)."""
        poses = self.leg_poses(xy, heights)
        res = self.kin.ik_path(poses, q_seed)
        bad = res.first_failure()
        if bad is not None:
            raise UnreachableError(bad, poses[bad, :3, 3], f"lift leg above ({xy[0]:.2f}, {xy[1]:.2f}) mm")
        return res.q

    def line(self, xy: np.ndarray, q_bottom: np.ndarray, top_mm: float, bottom_mm: float | None = None) -> LegLine:
        """The leg line above ``xy`` (mm) from ``q_bottom`` (rad) at ``bottom_mm`` (default the
        contact height) to ``top_mm``, reused when the same point, bottom state and top come
        again (a closed contour's exit is its entry); a top below the clearance shares the IK
        path of the line to the clearance."""
        key = (float(xy[0]), float(xy[1]), float(top_mm))
        line = self._lines.get(key)
        if line is None or not line.starts(q_bottom, bottom_mm):
            clearance = float(self.params.clearance_mm)
            line = LegLine(self, xy, q_bottom, top_mm, bottom_mm) if top_mm >= clearance else (
                self.line(xy, q_bottom, clearance, bottom_mm).lowered(top_mm))
            self._lines[key] = line
        return line

    def _candidate(
        self, q_from: np.ndarray, q_to: np.ndarray, lines: tuple[LegLine | None, LegLine | None],
        tops: tuple[Top, Top], margins: tuple[float, float],
    ) -> _Candidate | None:
        """One candidate move (travel planned, samples not yet evaluated); None if a leg cannot
        reach its top state or the travel cannot start from it within the limits."""
        p, lim = self.params, self.limits
        up, down = (None if line is None else line.leg(*top, margin) for line, top, margin in zip(lines, tops, margins))
        if (up is None and lines[0] is not None) or (down is None and lines[1] is not None):
            return None
        a_state = (q_from, None, None) if up is None else (up.top_position, up.top_velocity, up.top_acceleration)
        if down is not None and up is not None and _mirrored(up, down):
            down = lines[1].leg(tops[1][0], tops[1][1] + _MIRROR_NUDGE, margins[1])  # type: ignore[union-attr]
            if down is None:
                return None
        # Time reverse of a lift leg: velocity changes sign, acceleration does not.
        b_state = (q_to, None, None) if down is None else (down.top_position, -down.top_velocity, down.top_acceleration)
        limits = (lim.v_max * _HEADROOM, lim.a_max * _HEADROOM, lim.j_max * _HEADROOM)
        travel = (a_state[0], b_state[0], *limits, p.period_s, a_state[1], b_state[1], a_state[2], b_state[2])
        try:
            travel_s = segment_duration(*travel, discrete=False)
        except TrajectoryError:
            return None
        return _Candidate(up, travel, travel_s, down, tops, p.period_s, limits)

    def _fastest_clear(
        self, q_from: np.ndarray, q_to: np.ndarray, lines: tuple[LegLine | None, LegLine | None],
        pairs: list[tuple[Top, Top]], margins: tuple[float, float], below: float, tries: float,
    ) -> tuple[_Candidate, np.ndarray] | None:
        """The fastest candidate with (lift, lower) tops among ``pairs``, shorter than ``below``
        periods, whose samples (returned, rad) keep the move rule, among the ``tries`` fastest;
        None if none does."""
        candidates = [c for c in (self._candidate(q_from, q_to, lines, tops, margins) for tops in pairs)
                      if c is not None and c.periods < below]
        candidates.sort(key=lambda c: c.periods)
        for cand in candidates[: int(min(tries, len(candidates)))]:  # fastest first; FK only until one is clear
            if not cand.stretch(below):
                continue
            q = cand.samples()
            local = self.plane.to_plane(self.kin.fk(np.vstack([q_from, q]))[:, :3, 3])
            if not move_violations(local, self._rule, lines[0] is not None, lines[1] is not None).size:
                return cand, q
        return None

    def _search(
        self, q_from: np.ndarray, q_to: np.ndarray, lines: tuple[LegLine | None, LegLine | None],
        margins: tuple[float, float], below: float, tries: float,
    ) -> tuple[_Candidate, np.ndarray] | None:
        """The fastest clear candidate found with the same top state at both legs, then improved
        by changing the lift's top state alone and then the lower leg's (the two ends of a move
        differ: a different blend at each is often a few periods faster); None if none is clear.
        Legs below the clearance also try the fast top states (``_FAST_TOP_DECELERATIONS``)."""
        low = any(line is not None and line.top_mm < self.params.clearance_mm for line in lines)
        tops = self._low_states if low else self._tops
        best = self._fastest_clear(q_from, q_to, lines, [(t, t) for t in tops], margins, below, tries)
        if best is None or lines[0] is None or lines[1] is None:
            return best
        for side in (0, 1):
            kept = best[0].tops
            at = tops.index(kept[side])
            near = tops[max(at - _NEIGHBOURS, 0): at] + tops[at + 1: at + 1 + _NEIGHBOURS]
            pairs = [(t, kept[1]) if side == 0 else (kept[0], t) for t in near]
            best = self._fastest_clear(q_from, q_to, lines, pairs, margins, best[0].periods, tries) or best
        return best

    def _fit(
        self, q_from: np.ndarray, q_to: np.ndarray, lines: tuple[LegLine | None, LegLine | None], extra_mm: float,
        below: float = math.inf, tries: float = math.inf,
    ) -> Transit | None:
        """Fastest clear move whose samples keep the joint limits, the legs' margins lowered as
        far as needed (module docstring); None if no candidate keeps the clearance.

        Raises:
            TrajectoryError: still over a limit after ``_MAX_FITS`` rounds.
        """
        margins = (_LEG_MARGIN, _LEG_MARGIN)
        ratios = np.zeros(2)
        for _ in range(_MAX_FITS):
            found = self._search(q_from, q_to, lines, margins, below, tries)
            if found is None:
                return None
            cand, q = found
            ratios = cand.leg_ratios(q_from, q, self.limits)
            if ratios.max() <= 1.0:
                tops = tuple(top if line is not None else (0.0, 0.0) for line, top in zip(lines, cand.tops))
                return Transit(q, len(q) * self.params.period_s, tops, margins, extra_mm)  # type: ignore[arg-type]
            margins = tuple(float(m / r * _FIT_SLACK) if r > 1.0 else m  # type: ignore[assignment]
                            for m, r in zip(margins, ratios))
            log.debug("move legs over the joint limits by %s; margins lowered to %s",
                      np.round(ratios, 4), np.round(margins, 4))
        raise TrajectoryError(
            f"a move still exceeds the joint limits (worst lift / lower usage {np.round(ratios, 3).tolist()}) "
            f"after {_MAX_FITS} slower plans of its legs"
        )

    def plan(self, q_from: np.ndarray, q_to: np.ndarray, xy_from: np.ndarray | None, xy_to: np.ndarray | None,
             lift_from_mm: float | None = None) -> Transit:
        """Move from rest at ``q_from`` to rest at ``q_to`` (rad).

        Args:
            xy_from: plane point (mm) the move lifts off from (a contour exit), or None (home:
                no lift leg).
            xy_to: plane point (mm) the move lowers onto (a contour entry), or None (home).
            lift_from_mm: height above the plane the lift leg starts at (the tool's at
                ``q_from``), mm; None: the contact height.

        Raises:
            TrajectoryError: no candidate keeps the travel above the clearance, or the limit
                fit does not converge.
        """
        p = self.params
        q_from = np.asarray(q_from, dtype=np.float64)
        q_to = np.asarray(q_to, dtype=np.float64)
        move = None
        if xy_from is not None and xy_to is not None:
            # between two contour points legs below the clearance are tried too, each move kept
            # only if FK keeps the rule (the travel's own rise carries the tool over the
            # clearance away from the ends). A hop inside the two discs (ends at most two radii
            # apart) takes the first clear one from the leg height up (legs to the clearance are
            # not tried); a longer move first plans those, then tries legs of _LONG_LOW_LEGS
            # leg heights down to one, each kept if faster (slower candidates are not
            # evaluated, at most _LONG_LOW_TRIES are FK-checked), stopping at the first that is
            # not (lower legs rise less)
            hop = float(np.linalg.norm(np.asarray(xy_to) - np.asarray(xy_from)))
            short = hop <= 2.0 * self._rule.radius_mm
            if not short:
                move = self._lifted(q_from, q_to, xy_from, xy_to, lift_from_mm)
            for top in self._low_tops if short else self._low_tops[_LONG_LOW_LEGS - 1:: -1]:
                lines = (self.line(xy_from, q_from, top), self.line(xy_to, q_to, top))
                found = self._fit(q_from, q_to, lines, top - p.clearance_mm, math.inf if move is None else len(move.q),
                                  math.inf if short else _LONG_LOW_TRIES)
                if found is not None and short:
                    return found
                if found is None and not short:
                    break
                move = found or move
        if move is None:
            move = self._lifted(q_from, q_to, xy_from, xy_to, lift_from_mm)
        if move is None:
            raise TrajectoryError(
                f"no move keeps the tool above the {p.clearance_mm} mm clearance, even lifted "
                f"{p.max_extra_lift_mm} mm more; raise clearance_mm or move the work plane"
            )
        return move

    def _lifted(self, q_from: np.ndarray, q_to: np.ndarray, xy_from: np.ndarray | None, xy_to: np.ndarray | None,
                lift_from_mm: float | None) -> Transit | None:
        """The move of :meth:`plan` with legs to the clearance, raised by ``clearance_step_mm``
        until one keeps the rule (at most ``max_extra_lift_mm``); None if none does."""
        p = self.params
        extra = 0.0
        while extra <= p.max_extra_lift_mm + 1e-9:
            top = p.clearance_mm + extra
            lines = (None if xy_from is None else self.line(xy_from, q_from, top, lift_from_mm),
                     None if xy_to is None else self.line(xy_to, q_to, top))
            move = self._fit(q_from, q_to, lines, extra)
            if move is not None:
                return move
            extra += p.clearance_step_mm
            log.info("travel dips below the clearance; lifting %.1f mm higher", extra)
        return None
