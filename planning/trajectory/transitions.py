"""Moves between contours: lift along the normal, travel at clearance, lower onto the next entry.

Also the approach from home (travel, lower) and the return to home (lift, travel).

- Lift / lower legs are straight lines along the plane normal above the exit / entry point: a
  1-DOF ruckig profile in height (Cartesian limits ``lift_*``) from rest at the contact height to
  the top (clearance + any extra lift) where it arrives with upward speed ``v_top`` and zero
  acceleration, mapped through the leg's joint path q(h) (IK on a fine height grid, quintic
  interpolation: :class:`LegLine`). The lower leg is the time reverse of a lift leg. Straight
  legs never drag the tool sideways over the work.
- The travel is one 6-DOF joint-space ruckig segment from the joint state at the top of the lift
  leg (q, qdot = q'(h) v_top, qddot = q''(h) v_top^2) to the joint state at the top of the lower
  leg, so the motion does not stop at the lifted points when v_top > 0 (intermediate waypoints
  are not available offline).
- Candidates: v_top = ``blend`` x the highest speed each leg can reach within its length under
  its limits, for each blend factor. A candidate is
  accepted only if FK of its samples keeps the tool at or above the clearance outside the legs
  and never below the contact height (:mod:`.clearance`); the fastest accepted wins. If none is,
  the tops are raised by ``clearance_step_mm`` and all are tried again, up to
  ``max_extra_lift_mm``; a dip is never accepted.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from scipy.interpolate import make_interp_spline

from planning.errors import TrajectoryError, UnreachableError
from planning.kinematics import JointLimits, Kinematics
from planning.trajectory.clearance import clearance_violations
from planning.trajectory.params import TrajectoryParams
from planning.trajectory.profiles import Segment, plan_segment
from planning.trajectory.timing import reachable_speed, sample_times
from planning.workplane import WorkPlane

log = logging.getLogger(__name__)

_HEADROOM = 1.0 - 1e-6
"""Joint segments are planned at this fraction of the limits: ruckig runs at its limits exactly,
and the validator's finite differences must not see rounding above them."""
_LEG_MARGIN = 0.7
"""Share of each joint's acceleration and jerk limit a straight lift / lower leg may use."""
_LEG_GRID_MM = 0.5
"""Height step of the IK grid a leg's joint path q(h) interpolates, mm."""


@dataclass(frozen=True)
class Transit:
    """A planned move.

    Attributes:
        q: (n, 6) samples after the start state, every period, rad; the last is the target.
        duration_s: n periods, s.
        blend: the blend factor chosen (v_top / the highest speed the leg can reach).
        extra_lift_mm: lift added above the clearance to keep the travel above it, mm.
    """

    q: np.ndarray
    duration_s: float
    blend: float
    extra_lift_mm: float


@dataclass(frozen=True)
class Leg:
    """A straight lift leg above a plane point, from rest at the contact height to the top.

    Attributes:
        q: (m + 1, 6) samples every period from the bottom (rest) to the top, rad.
        top_velocity, top_acceleration: (6,) joint state at the top, rad/s, rad/s^2 (moving up).
    """

    q: np.ndarray
    top_velocity: np.ndarray
    top_acceleration: np.ndarray


class LegLine:
    """The joint path q(h) along the normal above one plane point: IK once on a fine height grid
    (every ``_LEG_GRID_MM``), a quintic interpolating spline through it, and the Cartesian limits
    of any leg along it (the ``lift_*`` parameters lowered so that ``_LEG_MARGIN`` x each joint
    limit / max |dq/dh| is not exceeded; a leg is a straight line, so the joint path's curvature
    terms are small and most of the budget can go to the line). Legs are memoised per blend: the
    lift off a closed contour's exit and the lower onto its entry run along the same line."""

    def __init__(self, planner: "TransitPlanner", xy: np.ndarray, q_bottom: np.ndarray, top_mm: float) -> None:
        p, lim = planner.params, planner.limits
        self.xy = np.asarray(xy, dtype=np.float64)
        self.q_bottom = np.asarray(q_bottom, dtype=np.float64)
        self.top_mm = top_mm
        self.bottom_mm = p.draw_height_mm
        n = max(int(np.ceil((top_mm - self.bottom_mm) / _LEG_GRID_MM)), 5)
        h = np.linspace(self.bottom_mm, top_mm, n + 1)
        self.path = make_interp_spline(h, planner.ik_above(self.xy, h, self.q_bottom), k=5)
        gain = np.abs(self.path(h, 1)).max(axis=0) + 1e-12
        self.v = min(p.lift_speed_mm_s, float(np.min(_LEG_MARGIN * lim.v_max / gain)))
        self.a = min(p.lift_accel_mm_s2, float(np.min(_LEG_MARGIN * lim.a_max / gain)))
        self.j = min(p.lift_jerk_mm_s3, float(np.min(_LEG_MARGIN * lim.j_max / gain)))
        self.v_reach = reachable_speed(0.0, top_mm - self.bottom_mm, self.a, self.j, self.v)
        self.period_s = p.period_s
        self._legs: dict[float, Leg] = {}

    def leg(self, blend: float) -> Leg:
        """Leg from rest at the bottom to the top, arriving at ``blend`` (0..1) x the highest
        speed the leg can reach within its length (``v_reach``, mm/s)."""
        if blend not in self._legs:
            one = np.ones(1)
            v_top = blend * self.v_reach
            seg = plan_segment(self.bottom_mm * one, self.top_mm * one, self.v * one, self.a * one, self.j * one,
                               self.period_s, None, v_top * one)
            h = np.clip(seg.evaluate(sample_times(seg.duration_s, self.period_s))[0][:, 0], self.bottom_mm, self.top_mm)
            h[-1] = self.top_mm
            top = np.array([self.top_mm])
            self._legs[blend] = Leg(self.path(h), self.path(top, 1)[0] * v_top, self.path(top, 2)[0] * v_top**2)
        return self._legs[blend]


@dataclass(frozen=True)
class _Candidate:
    """One candidate move: optional lift leg, the joint-space travel, optional lower leg."""

    up: Leg | None
    travel: Segment
    down: Leg | None
    blend: float
    period_s: float

    @property
    def periods(self) -> int:
        """Samples after the start state (= duration in periods)."""
        legs = sum(len(leg.q) - 1 for leg in (self.up, self.down) if leg is not None)
        return legs + int(round(self.travel.duration_s / self.period_s))

    def samples(self) -> np.ndarray:
        """(n, 6) samples after the start state, every period, rad."""
        parts = [] if self.up is None else [self.up.q[1:]]
        parts.append(self.travel.evaluate(sample_times(self.travel.duration_s, self.period_s)[1:])[0])
        if self.down is not None:
            parts.append(self.down.q[::-1][1:])
        return np.vstack(parts)


class TransitPlanner:
    """Plans the moves of one job (robot, plane, limits, parameters fixed)."""

    def __init__(self, kinematics: Kinematics, work_plane: WorkPlane, limits: JointLimits, params: TrajectoryParams) -> None:
        self.kin = kinematics
        self.plane = work_plane
        self.limits = limits
        self.params = params
        self._lines: dict[tuple[float, float, float], LegLine] = {}

    def ik_above(self, xy: np.ndarray, heights: np.ndarray, q_seed: np.ndarray) -> np.ndarray:
        """(N, 6) IK (rad) of the tool ``heights`` (N,) mm above plane point ``xy`` (mm)."""
        poses = self.plane.tool_poses(np.repeat(np.asarray(xy, dtype=np.float64).reshape(1, 2), len(heights), axis=0), heights)
        res = self.kin.ik_path(poses, q_seed)
        bad = res.first_failure()
        if bad is not None:
            raise UnreachableError(bad, poses[bad, :3, 3], f"lift leg above ({xy[0]:.2f}, {xy[1]:.2f}) mm")
        return res.q

    def line(self, xy: np.ndarray, q_bottom: np.ndarray, top_mm: float) -> LegLine:
        """The leg line above ``xy`` (mm) from ``q_bottom`` (rad) to ``top_mm``, reused when the
        same point, bottom state and top come again (a closed contour's exit is its entry)."""
        key = (float(xy[0]), float(xy[1]), float(top_mm))
        line = self._lines.get(key)
        if line is None or not np.array_equal(line.q_bottom, q_bottom):
            line = self._lines[key] = LegLine(self, xy, q_bottom, top_mm)
        return line

    def _candidate(
        self, q_from: np.ndarray, q_to: np.ndarray, up_line: LegLine | None, down_line: LegLine | None, blend: float
    ) -> _Candidate:
        """One candidate move (travel planned, samples not yet evaluated)."""
        p, lim = self.params, self.limits
        up = None if up_line is None else up_line.leg(blend)
        down = None if down_line is None else down_line.leg(blend)
        a_state = (q_from, None, None) if up is None else (up.q[-1], up.top_velocity, up.top_acceleration)
        # Time reverse of a lift leg: velocity changes sign, acceleration does not.
        b_state = (q_to, None, None) if down is None else (down.q[-1], -down.top_velocity, down.top_acceleration)
        travel = plan_segment(a_state[0], b_state[0], lim.v_max * _HEADROOM, lim.a_max * _HEADROOM,
                              lim.j_max * _HEADROOM, p.period_s,
                              a_state[1], b_state[1], a_state[2], b_state[2])
        return _Candidate(up, travel, down, blend, p.period_s)

    def plan(self, q_from: np.ndarray, q_to: np.ndarray, xy_from: np.ndarray | None, xy_to: np.ndarray | None) -> Transit:
        """Move from rest at ``q_from`` to rest at ``q_to`` (rad).

        Args:
            xy_from: plane point (mm) the move lifts off from (a contour exit), or None (home:
                no lift leg).
            xy_to: plane point (mm) the move lowers onto (a contour entry), or None (home).

        Raises:
            TrajectoryError: no candidate keeps the travel above the clearance.
        """
        p = self.params
        q_from = np.asarray(q_from, dtype=np.float64)
        q_to = np.asarray(q_to, dtype=np.float64)
        extra = 0.0
        while extra <= p.max_extra_lift_mm + 1e-9:
            top = p.clearance_mm + extra
            up_line = self.line(xy_from, q_from, top) if xy_from is not None else None
            down_line = self.line(xy_to, q_to, top) if xy_to is not None else None
            candidates = sorted((self._candidate(q_from, q_to, up_line, down_line, blend) for blend in p.blend_factors),
                                key=lambda c: c.periods)
            for cand in candidates:  # fastest first; samples and FK only until one is clear
                q = cand.samples()
                height = self.plane.to_plane(self.kin.fk(np.vstack([q_from, q]))[:, :3, 3])[:, 2]
                if not clearance_violations(height, p.clearance_mm, p.draw_height_mm, p.height_tol_mm).size:
                    return Transit(q, len(q) * p.period_s, cand.blend, extra)
            extra += p.clearance_step_mm
            log.info("travel dips below the clearance; lifting %.1f mm higher", extra)
        raise TrajectoryError(
            f"no move keeps the tool above the {p.clearance_mm} mm clearance, even lifted "
            f"{p.max_extra_lift_mm} mm more; raise clearance_mm or move the work plane"
        )
