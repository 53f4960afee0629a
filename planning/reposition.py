"""The move from wherever the arm is to a plan's first state, planned and validated like any move.

After an interrupted job, a cancel or a manual jog the arm may be anywhere, the tool possibly
on the paper, and tilted (a stop decelerates in joint space, so the tool leaves the drawing
orientation a little). The move to the plan's start is planned by the job's own move planner
(:class:`planning.trajectory.transitions.TransitPlanner`): if the tool is below the clearance
height it first lifts straight along the plane normal, keeping its orientation, from the height
it is at to the clearance; then it travels at or above the clearance to the plan's first state
(home, or the job's start point lifted to the clearance: see
:func:`planning.trajectory.assemble.build_trajectory`, so no lower leg is needed). The joint
limits are scaled by a speed fraction for the plan and checked unscaled by the same validator
as every plan (:func:`planning.validation.validate`: limits by finite differences, clearance
of the move with its lift leg, manipulability). A move that cannot be planned, or whose
validation fails, is returned as failed and must not be streamed.

A stop during a lower leg can leave the tool slightly below the contact height (pressed into
the work). Up to :data:`MAX_START_BELOW_CONTACT_MM` the move still lifts straight up from
there: it is planned and validated against the work plane shifted down along its normal to
the tool's height (with the clearance raised by as much, so the travel height above the real
plane is unchanged), i.e. no sample may go lower than where the tool already is. Deeper than
that is refused (no move is planned: bring the tool clear by hand).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from planning.errors import PlanningError
from planning.kinematics import JointLimits, Kinematics
from planning.trajectory.params import TrajectoryParams
from planning.trajectory.samples import SegmentInfo, Trajectory
from planning.trajectory.transitions import TransitPlanner
from planning.validation import ValidationReport, validate
from planning.workplane import WorkPlane

log = logging.getLogger(__name__)

KIND_REPOSITION = "reposition"
"""Segment label of the move to a plan's start."""

MAX_START_BELOW_CONTACT_MM = 2.0
"""Deepest start below the contact height a move still lifts from, mm (see module docstring)."""


class _HoldingOrientation(TransitPlanner):
    """The job's move planner, its legs keeping the tool orientation ``rotation`` (3, 3) (base
    frame) instead of the plane's drawing orientation: a lift straight up from a tilted tool."""

    def __init__(self, kinematics: Kinematics, work_plane: WorkPlane, limits: JointLimits,
                 params: TrajectoryParams, rotation: np.ndarray) -> None:
        super().__init__(kinematics, work_plane, limits, params)
        self.rotation = np.asarray(rotation, dtype=np.float64)

    def leg_poses(self, xy: np.ndarray, heights: np.ndarray) -> np.ndarray:
        poses = super().leg_poses(xy, heights)
        poses[:, :3, :3] = self.rotation
        return poses


@dataclass(frozen=True)
class _NoContours:
    """The tour of a move that draws nothing (for :func:`planning.validation.validate`)."""

    order: tuple[int, ...] = ()
    entries: tuple[int, ...] = ()
    reversed: tuple[bool, ...] = ()


@dataclass(frozen=True)
class Reposition:
    """A planned move to a plan's start.

    Attributes:
        q: (n, 6) setpoints after the arm's position, every period, rad; the last is the
            target (empty when the move could not be planned).
        start_height_mm: tool height above the work plane at the start, mm.
        lift_mm: length of the straight lift leg (0 if the tool started at or above the
            clearance), mm.
        duration_s: n periods, s.
        validation: the validator's report of the samples (None if it could not be planned).
        error: why it could not be planned, or "".
    """

    q: np.ndarray
    start_height_mm: float
    lift_mm: float
    duration_s: float
    validation: ValidationReport | None
    error: str = ""

    @property
    def passed(self) -> bool:
        """Planned and validated: only then may it be streamed."""
        return self.validation is not None and self.validation.passed

    def message(self) -> str:
        """Why the move is refused (empty when it passed)."""
        if self.error:
            return self.error
        if self.validation is None or self.validation.passed:
            return ""
        counts = ", ".join(f"{k} {v}" for k, v in sorted(self.validation.failure_counts.items()))
        return f"the move to the plan's start failed validation ({counts})"

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (mm, s)."""
        doc: dict[str, Any] = {
            "start_height_mm": self.start_height_mm, "lift_mm": self.lift_mm, "duration_s": self.duration_s,
            "passed": self.passed,
        }
        if self.validation is not None:
            doc["failure_counts"] = dict(self.validation.failure_counts)
            doc["limit_usage"] = {k: list(v) for k, v in self.validation.limit_usage.items()}
        if self.error:
            doc["error"] = self.error
        return doc


def scaled(limits: JointLimits, fraction: float) -> JointLimits:
    """``limits`` with speed, acceleration and jerk times ``fraction`` (0 < fraction <= 1)."""
    return replace(limits, v_max=limits.v_max * fraction, a_max=limits.a_max * fraction, j_max=limits.j_max * fraction)


def plan_reposition(
    kinematics: Kinematics,
    work_plane: WorkPlane,
    params: TrajectoryParams,
    q_here: np.ndarray,
    q_target: np.ndarray,
    speed_fraction: float = 1.0,
) -> Reposition:
    """Plan and validate the move from rest at ``q_here`` to rest at ``q_target`` (rad).

    Args:
        kinematics: the arm; its model's limits are the ones validated against.
        work_plane, params: the job's plane and trajectory settings (clearance, contact
            height, lift limits, period).
        q_here: (6,) where the arm is, at rest, rad.
        q_target: (6,) the plan's first state, rad.
        speed_fraction: share of the joint limits the move is planned at, (0, 1].
    """
    q_here = np.asarray(q_here, dtype=np.float64)
    q_target = np.asarray(q_target, dtype=np.float64)
    pose = kinematics.fk(q_here)
    tool = work_plane.to_plane(pose[None, :3, 3])[0]
    height = start_height = float(tool[2])
    lift = height < params.clearance_mm - params.height_tol_mm
    lift_mm = params.clearance_mm - height if lift else 0.0
    depth = params.draw_height_mm - height
    if depth > MAX_START_BELOW_CONTACT_MM:
        return Reposition(np.empty((0, q_here.size)), height, lift_mm, 0.0, None,
                          f"the tool is {depth:.3f} mm below the contact height ({params.draw_height_mm} mm above "
                          f"the work plane, more than {MAX_START_BELOW_CONTACT_MM} mm): no move is planned from "
                          "there; bring the tool clear of the work by hand")
    if depth > 0.0:  # pressed in a little: no sample lower than the tool is now (module docstring)
        work_plane = WorkPlane(work_plane.origin_mm - depth * work_plane.normal, work_plane.rotation)
        params = params.with_(clearance_mm=params.clearance_mm + depth)
        height = params.draw_height_mm
    planner = _HoldingOrientation(kinematics, work_plane, scaled(kinematics.model.limits, speed_fraction), params,
                                  pose[:3, :3])
    try:
        move = planner.plan(q_here, q_target, tool[:2] if lift else None, None, lift_from_mm=height if lift else None)
    except PlanningError as exc:
        log.warning("the move to the plan's start cannot be planned: %s", exc)
        return Reposition(np.empty((0, q_here.size)), start_height, lift_mm, 0.0, None,
                          f"the move to the plan's start cannot be planned: {exc}")
    dt = params.period_s
    q = np.vstack([q_here, move.q])
    n = len(move.q)
    traj = Trajectory(
        t=np.arange(n + 1) * dt, q=q, segment=np.full(n + 1, KIND_REPOSITION), period_s=dt,
        segments=(SegmentInfo(KIND_REPOSITION, None, 1, n, 0.0, n * dt, blend=move.blend,
                              extra_lift_mm=move.extra_lift_mm),),
        smoothness=(), smoothness_spline_samples=(), requested_speed_mm_s=params.draw_speed_mm_s,
    )
    report = validate(traj, kinematics, kinematics.model.limits, [], _NoContours(), work_plane, params)
    log.info("move to the plan's start: lift %.2f mm from %.3f mm, %.3f s, validation %s", lift_mm, start_height,
             move.duration_s, "passed" if report.passed else f"FAILED {dict(report.failure_counts)}")
    return Reposition(move.q, start_height, lift_mm, move.duration_s, report)
