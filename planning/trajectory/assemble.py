"""The trajectory stage's algorithm: ordered contours -> one timed joint trajectory.

1. Reachability gate first: every drawing pose (each contour point at the contact height) and
   every clearance pose (each entry / exit lifted to the clearance) is checked with the path IK
   (``kinematics.ik_path``, joint steps unchecked) in the configuration chosen from home, and
   (closed-form IK) in home's own configuration (a change of configuration passes a
   singularity); the first
   failure raises :class:`~planning.errors.UnreachableError` naming the contour and point,
   before any spline, IK path or ruckig work (on the forked process while the contours are
   drawn, :mod:`.contour_batch`). Every contour and move is then checked to keep away from
   singularities (:mod:`.singularity`) as it is made.
2. The start state: home, or the job's start point on the plane lifted to the clearance (IK in
   the configuration chosen from home), at rest.
3. Each contour in tour order: spline, raw IK (configuration carried on from the previous
   contour), fitted speed (:mod:`.limits_fit`), quintic samples, and the move into it
   (:mod:`.transitions`: start -> first entry, exit -> next entry); on ``params.workers``
   processes (:mod:`.contour_batch`).
4. The end: back to the start state (``return_to_start``), else straight up off the last exit
   to the clearance (``retract``), at rest. So the free travel the ordering minimised (start ->
   entries, exits -> entries, last exit -> start if returning; lengths in the plane) is the
   in-plane travel the arm drives: every lift / lower leg is along the plane normal.
5. Concatenation on one grid t_k = k * period with labels.
"""

from __future__ import annotations

import logging
from functools import partial
from collections.abc import Sequence
from typing import Any

import numpy as np

from planning.contour import Contour
from planning.errors import TrajectoryError, UnreachableError
from planning.kinematics import Kinematics
from planning.kinematics.ik_spherical import branch_label
from planning.trajectory.contour_batch import JobPlanners, draw_all
from planning.trajectory.drawing import ContourDrawer
from planning.trajectory.joint_smoothing import smoothness_table
from planning.trajectory.params import TrajectoryParams
from planning.trajectory.singularity import check_manipulability
from planning.trajectory.samples import KIND_APPROACH, KIND_DRAW, KIND_RETRACT, KIND_RETURN, KIND_TRANSIT, SegmentInfo, Trajectory
from planning.trajectory.transitions import Transit, TransitPlanner
from planning.workplane import WorkPlane

log = logging.getLogger(__name__)


def drawn_contours(contours: Sequence[Contour], tour: Any) -> list[np.ndarray]:
    """Points (n, 2) mm of each contour in drawing order, in tour order (closed ones end on the entry)."""
    return [contours[i].drawn_from(int(e), bool(r)) for i, e, r in zip(tour.order, tour.entries, tour.reversed)]


def check_reachable(
    drawn: list[np.ndarray], order: Sequence[int], kinematics: Kinematics, work_plane: WorkPlane,
    params: TrajectoryParams, home_q: np.ndarray,
) -> None:
    """Raise UnreachableError for the first drawing or clearance pose the arm cannot reach, or
    (closed-form IK) cannot reach in its configuration at ``home_q`` (rad): the arm changes
    configuration only through a singularity, which no plan may come near."""
    pts = np.vstack(drawn)
    owner = np.concatenate([np.full(len(d), c) for d, c in zip(drawn, order)])
    point = np.concatenate([np.arange(len(d)) for d in drawn])
    ends = np.vstack([d[[0, -1]] for d in drawn])
    poses = np.concatenate([
        work_plane.tool_poses(pts, params.draw_height_mm),
        work_plane.tool_poses(ends, params.clearance_mm),
    ])

    def pose_name(i: int) -> str:
        if i < len(pts):
            return f"contour {owner[i]} point {point[i]} at ({pts[i, 0]:.2f}, {pts[i, 1]:.2f}) mm on the plane"
        k = i - len(pts)
        return (f"the clearance pose {params.clearance_mm} mm above the "
                f"{'entry' if k % 2 == 0 else 'exit'} of contour {order[k // 2]}")

    solved = kinematics.ik_path(poses, home_q, max_step_rad=None)
    bad = solved.first_failure()
    if bad is not None:
        raise UnreachableError(bad, poses[bad, :3, 3], f"{pose_name(bad)} cannot be reached; move or shrink the picture")
    home = kinematics.configuration_of(home_q)
    if home is None or solved.configuration == branch_label(home):
        return  # numeric IK (it follows the seed), a home where two configurations meet, or solved in home's
    bad = kinematics.first_outside_configuration(poses, home, home_q)
    if bad is not None:
        raise UnreachableError(
            bad, poses[bad, :3, 3],
            f"{pose_name(bad)} can only be reached in another arm configuration than the one at home "
            f"({branch_label(home)}), and changing configuration passes a singularity; move or shrink the picture",
        )


def start_state(
    kinematics: Kinematics, work_plane: WorkPlane, params: TrajectoryParams, home_q: np.ndarray,
    start_mm: np.ndarray | None,
) -> np.ndarray:
    """(6,) joint angles (rad) the trajectory starts from: ``home_q``, or the tool
    ``params.clearance_mm`` above plane point ``start_mm`` (mm) in the configuration chosen from
    home. Raises UnreachableError if that pose cannot be reached."""
    if start_mm is None:
        return home_q
    xy = np.asarray(start_mm, dtype=np.float64).reshape(1, 2)
    pose = work_plane.tool_poses(xy, params.clearance_mm)
    res = kinematics.ik(pose[0], home_q)
    if res.first_failure() is not None:
        raise UnreachableError(0, pose[0, :3, 3], f"the start point ({xy[0, 0]:.2f}, {xy[0, 1]:.2f}) mm lifted "
                               f"{params.clearance_mm} mm above the plane cannot be reached; move start_mm")
    return res.q[0]


def build_trajectory(
    contours: Sequence[Contour],
    tour: Any,
    kinematics: Kinematics,
    work_plane: WorkPlane,
    params: TrajectoryParams,
    home_q: np.ndarray,
    start_mm: np.ndarray | tuple[float, float] | None = None,
    return_to_start: bool = True,
) -> Trajectory:
    """One trajectory: start -> every contour in ``tour`` order -> start (or retract above the
    last exit), every ``params.period_s``.

    Args:
        contours: the job's contours (mm, work-plane frame).
        tour: an ordering ``Tour`` (``order``, ``entries``, ``reversed`` in drawing order).
        kinematics: the arm (its model's limits are used).
        work_plane: where the contours lie (base frame).
        params: speeds, heights, tolerances.
        home_q: (6,) home joint angles, rad: the start when ``start_mm`` is None, and the seed
            of every configuration choice.
        start_mm: (x, y) plane point, mm, the tool starts ``params.clearance_mm`` above (None:
            at home), the ``start`` of the tour's ordering problem.
        return_to_start: end back at the start state (else at rest ``params.clearance_mm``
            above the last exit).

    Raises:
        UnreachableError: a drawing / clearance / start pose is unreachable (checked first).
        TrajectoryError: a contour cannot be fitted into the limits or a move cannot stay clear.
    """
    if len(tour.order) == 0:
        raise TrajectoryError("the tour has no contour to draw")
    home_q = np.asarray(home_q, dtype=np.float64)
    limits = kinematics.model.limits
    order = [int(i) for i in tour.order]
    drawn = drawn_contours(contours, tour)
    q_start = start_state(kinematics, work_plane, params, home_q, start_mm)
    check_manipulability(kinematics, work_plane, [("the start state", q_start)])

    planners = JobPlanners(ContourDrawer(kinematics, work_plane, limits, params),
                           TransitPlanner(kinematics, work_plane, limits, params))
    closed = [contours[ci].closed for ci in order]
    # the reachability check comes first (its error before any other), on the forked process
    # when there is one, while this one starts drawing
    drawings = draw_all(planners, drawn, closed, order, q_start, params.workers,
                        precheck=partial(check_reachable, drawn, order, kinematics, work_plane, params, home_q))
    dt = params.period_s
    parts: list[np.ndarray] = [q_start[None, :]]
    infos: list[SegmentInfo] = []
    n = 1  # samples so far

    def add_move(kind: str, move: Transit) -> None:
        nonlocal n
        parts.append(move.q)
        infos.append(SegmentInfo(kind, None, n, n + len(move.q) - 1, (n - 1) * dt, (n - 1 + len(move.q)) * dt,
                                 blend=move.blend, extra_lift_mm=move.extra_lift_mm))
        n += len(move.q)

    for k, (ci, drawing) in enumerate(zip(order, drawings)):
        add_move(KIND_APPROACH if k == 0 else KIND_TRANSIT, drawing.move_in)
        q_draw = drawing.q[1:]
        parts.append(q_draw)
        infos.append(SegmentInfo(KIND_DRAW, ci, n, n + len(q_draw) - 1, (n - 1) * dt, (n - 1 + len(q_draw)) * dt,
                                 speed_mm_s=drawing.speed_mm_s, speed_factor=drawing.speed_factor))
        n += len(q_draw)
    q_exit, xy_exit = drawings[-1].q_exit, drawn[-1][-1]
    if return_to_start:
        kind, what, q_end = KIND_RETURN, "the return to the start", q_start
    else:
        kind, what = KIND_RETRACT, "the lift off the last contour"
        q_end = planners.mover.ik_above(xy_exit, np.array([params.clearance_mm]), q_exit)[0]
    end = planners.mover.plan(q_exit, q_end, xy_exit, None)
    check_manipulability(kinematics, work_plane, [(what, end.q)])
    add_move(kind, end)

    q = np.vstack(parts)
    labels = np.empty(len(q), dtype=object)
    labels[0] = infos[0].label
    for info in infos:
        labels[info.start: info.end + 1] = info.label
    traj = Trajectory(
        t=np.arange(len(q)) * dt, q=q, segment=labels.astype(str), period_s=dt, segments=tuple(infos),
        smoothness=smoothness_table([d.raw for d in drawings], [d.q for d in drawings], dt),
        smoothness_spline_samples=smoothness_table([d.spline_raw for d in drawings], [d.q for d in drawings], dt),
        requested_speed_mm_s=params.draw_speed_mm_s,
    )
    log.info("trajectory: %d samples, cycle %.2f s (draw %.2f s, moves %.2f s), %d contour(s) slowed",
             len(q), traj.cycle_time_s, traj.draw_time_s, traj.transit_time_s, len(traj.slowed))
    return traj
