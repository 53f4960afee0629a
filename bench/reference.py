"""The drawing reference of the whole-plan benchmark (:mod:`bench.plan`): toppra's jerk-free
time-optimal timing of the plan's own drawing paths; units mm, rad, s.

Per contour: the joint path q(s) is the IK of the contour's Cartesian spline (the planner's
:class:`~planning.trajectory.cartesian.ContourPath`) every ``grid_mm`` of arc length, in the
plan's configuration (:func:`bench.bounds.contour_path`). toppra (TOPP-RA, the maintained
library a motion-planning user would reach for) times it rest to rest under the joint velocity
and acceleration limits and the requested tool speed, with no jerk limit and no tangential
acceleration limit. The tool speed is a velocity limit on one more path coordinate, s itself
(|ds/ds| = 1, so |sdot| <= v), with an acceleration limit that never binds. Two toppra traps
are avoided (see the project's notes on toppra): a joint that does not move along the path (IK
noise of 1e-11 rad) is dropped, and so is a joint that moves exactly like another one with the
same limits (duplicate constraint rows make the solver fail). The time is the trapezoid sum
2 ds / (sdot_i + sdot_i+1) over toppra's grid (its own gridpoints: the IK samples).

Not a bound: toppra's grid discretisation errs a little either way (0.1 mm: ~0.8 % above the
0.025 mm figure on the logo). It is the reference the planner's drawing time is compared with.
"""

from __future__ import annotations

import logging
import math

import numpy as np
import toppra
import toppra.algorithm
import toppra.constraint

from bench.bounds import contour_path
from planning.kinematics import Kinematics
from planning.trajectory.cartesian import ContourPath
from planning.trajectory.params import TrajectoryParams
from planning.trajectory.samples import KIND_DRAW, Trajectory
from planning.workplane import WorkPlane

REF_GRID_MM = 0.05
"""Arc-length step of the reference's IK samples and toppra grid, mm."""
_STILL_RAD = 1e-7
"""A joint whose range along the path is below this does not move, rad."""
_NEVER = 1e9
"""Acceleration limit of the path-length coordinate (never binds), mm/s^2."""

logging.getLogger("toppra").setLevel(logging.WARNING)


def _independent(q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Indices of the joints kept: moving, and not a copy (up to a constant) of a kept joint
    with the same limits."""
    keep: list[int] = []
    for k in range(q.shape[1]):
        if np.ptp(q[:, k]) < _STILL_RAD:
            continue
        if any(np.ptp(q[:, k] - q[:, i]) < _STILL_RAD and v[k] == v[i] and a[k] == a[i] for i in keep):
            continue
        keep.append(k)
    return np.array(keep, dtype=np.intp)


def toppra_time(s: np.ndarray, q: np.ndarray, v_max: np.ndarray, a_max: np.ndarray, speed_mm_s: float) -> float:
    """Rest-to-rest time-optimal duration (s) of the joint path through ``q`` (N, dofs) rad at
    arc lengths ``s`` (N,) mm under |qdot| <= v_max, |qddot| <= a_max and |sdot| <= speed."""
    cols = _independent(q, v_max, a_max)
    path = toppra.SplineInterpolator(s, np.column_stack([q[:, cols], s]))
    vlim = np.r_[v_max[cols], speed_mm_s]
    alim = np.r_[a_max[cols], _NEVER]
    constraints = [toppra.constraint.JointVelocityConstraint(np.column_stack([-vlim, vlim])),
                   toppra.constraint.JointAccelerationConstraint(np.column_stack([-alim, alim]))]
    algo = toppra.algorithm.TOPPRA(constraints, path, gridpoints=s, parametrizer="ParametrizeConstAccel")
    _, sd, _ = algo.compute_parameterization(0.0, 0.0)
    if sd is None or not np.isfinite(sd).all():
        raise ValueError("toppra found no parameterisation")
    return float(np.sum(2.0 * np.diff(s) / np.maximum(sd[1:] + sd[:-1], 1e-12)))


def drawing_reference(traj: Trajectory, paths: list[ContourPath], kin: Kinematics, plane: WorkPlane,
                      params: TrajectoryParams, grid_mm: float = REF_GRID_MM) -> dict[str, float | list[float]]:
    """toppra's time of each drawn contour of ``traj`` (module docstring), s: ``draw_s`` (sum),
    ``per_contour`` and ``grid_mm``."""
    limits = kin.model.limits
    draws = [seg for seg in traj.segments if seg.kind == KIND_DRAW]
    if len(draws) != len(paths):
        raise ValueError(f"{len(draws)} drawing parts but {len(paths)} contours")
    per_contour = []
    for seg, path in zip(draws, paths):
        q_path = contour_path(kin, plane, path, traj.q[seg.start - 1], params.draw_height_mm, grid_mm)
        s = np.linspace(0.0, path.length_mm, max(int(math.ceil(path.length_mm / grid_mm)), 5) + 1)
        per_contour.append(toppra_time(s, q_path(s), limits.v_max, limits.a_max, params.draw_speed_mm_s))
    return {"draw_s": float(sum(per_contour)), "per_contour": per_contour, "grid_mm": grid_mm}
