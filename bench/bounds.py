"""Cycle-time lower bounds for the whole-plan benchmark (:mod:`bench.plan`); units mm, rad, s.

Scope, stated exactly: each bound holds for THIS tour (the plan's order, entries and directions),
THIS arm configuration (the plan's joint states at the ends of each part) and THIS Cartesian
spline of each contour, under the planner's own tangential limits (the job's draw_accel_mm_s2 /
draw_jerk_mm_s3, where it sets them) and its move rule; it is NOT a lower bound for any plan of the picture (another
tour, configuration or curve within the deviation budget can be faster).

Two bounds, both independent of the planner's time laws (only the job, the robot, the contours'
Cartesian splines and the joint states at the ends of each part are read from the plan):

``literal`` (:func:`literal_bound`), the issue's own: each contour's rest-to-rest ruckig law over
its spline length at the requested speed and the job's tangential acceleration / jerk, plus each
move's time-optimal rest-to-rest joint-space ruckig duration exit -> next entry (no lift).

``constrained`` (:func:`constrained_bound`): tighter, because it uses two rules the literal one
ignores (the straight legs, with the vertical reversal they force between them, and the joint
limits along the drawing).

Moves. Every transit lifts the tool straight along the plane normal from the contact height to
the leg top (the move rule of planning/trajectory/clearance.py: ``leg_height_mm`` above the
contact height; "the clearance" below means that leg top, the height every move must reach)
and lowers it straight onto the next entry. There is an instant tau at which the
tool is at the top of the lift leg (first reaching the clearance over the exit) and a later one
at the top of the lower leg; so the move lasts at least ``T_lift + T_lower``, where T_lift is the
least time to cover the leg from rest at the contact height (see below) with any final state, and
T_lower the same over the entry (the lower leg is the lift leg's time reverse). The move also
lasts at least the literal rest-to-rest joint time. The approach from home has only a lower leg,
the return only a lift leg: those keep max(direct, T_lift or T_lower).

    Reversal (a transit: both legs; :func:`leg_top`, :func:`reversal_time`). At tau1 the tool
    leaves the top of the lift leg at the clearance moving UP at some v1 >= 0; at tau2 it enters
    the top of the lower leg at the clearance moving DOWN at v2 >= 0; so over [tau1, tau2] the
    vertical (plane-normal) velocity changes by v1 + v2 and D = tau2 - tau1 obeys
    v1 + v2 <= integral of |hddot|. The move lasts >= T_up(v1) + D + T_down(v2), T_up(v) the
    least time from rest at the contact height to the top arriving at exactly v
    (:func:`leg_time_at_speed`: the larger of T_lift and the bang-bang time under the leg's V, A
    ending at v; non-increasing in v), T_down the same over the entry; the bound is its minimum
    over v1, v2 in [0, V]. |hddot| <= sum_i |dh/dq_i| a_i + sum_ij |d2h/dq_i dq_j| |qdot_i qdot_j|
    is bounded from each end of the reversal, s seconds after tau1 (before tau2):
    |qdot_i| <= w_i(s) = min(v_i, |q_i'| v1 + a_i s) (qdot(tau1) = q'(clearance) v1: on the leg),
    |q_i - q_i(tau1)| <= integral of w_i; for revolute joints |d2p/dq_i dq_j| <= R_max(i,j) with
    R_k a configuration-free bound on the TCP's distance from axis k (:func:`axis_reach`: radial
    link offset + later link lengths), so |dh/dq_i| <= |dh/dq_i(tau1)| + sum_j R_max(i,j) |dq_j|
    (dh/dq at the lifted point from the Jacobian's plane-normal row) and the curvature term
    <= w^T R w: the velocity-product terms are NOT neglected (they are not small: joint 1 alone
    at full speed would give ~5 m/s^2). With F(s; v) the integral of that bound (right sums of
    increasing functions: over), splitting [tau1, tau2] at its middle gives
    v1 + v2 <= F_up(D/2; v1) + F_down(D/2; v2), hence D >= 2 s*. The minimum over (v1, v2) is
    taken over cells of [0, V]^2 (``_REV_CELLS`` per leg), each with T_up, T_down and F at the
    cell's fast end and the target v1 + v2 at its slow end, so it stays below the true minimum;
    s* by chords of F (convex: below it). Jerk is ignored during the reversal (a relaxation);
    reversals longer than ``_REV_HORIZON_S`` count as that. Non-D-H (URDF) arms get no reversal
    term. Bound per move: max(direct, T_up + reversal + T_down).

    T_lift (:func:`leg_time`). The leg's joint path q(h) is IK on a height grid
    (``_LEG_GRID_MM``) above the exit, seeded with the exit joint state, through a quintic
    interpolating spline. With qdot = q' hdot, qddot = q' hddot + q'' hdot^2,
    qdddot = q' hdddot + 3 q'' hdot hddot + q''' hdot^3 and the joint limits v, a, j, any motion
    along the line obeys |hdot| <= V, |hddot| <= A, |hdddot| <= J with
        V = max_h min_i v_i / |q_i'|,   A = max_h min_i (a_i + |q_i''| V^2) / |q_i'|,
        J = max_h min_i (j_i + 3 |q_i''| V A + |q_i'''| V^3) / |q_i'|
    (curvature terms INCLUDED, as upper bounds; maxima over the line, i.e. the LARGEST limits
    along it: the smallest ones would not be a relaxation). While below the clearance the tool is
    on the line and never below the contact height, so |hdot| <= sqrt(2 A L) too (it must have
    sped up, or must then brake, within the leg's length L); V is lowered to that and A, J
    recomputed (twice; each pass stays a valid bound). The leg starts at rest with zero
    acceleration (the contour ends at rest, and a jerk-limited motion round the right-angle
    corner between the drawing and the normal has continuous acceleration, zero at the corner).
    Then hddot(t) <= min(J t, A), hdot(t) <= min(V, w(t)) with w the integral of the former,
    h(t) <= integral of min(V, w): T_lift is the time that envelope needs to reach L
    (:func:`rest_start_time`, closed form). The true time-optimal profile is slower (it must
    shed its acceleration before V), so this is a bound, not the optimum.

Drawing (:func:`draw_time`), per contour the larger of the literal law and a time-optimal path
parameterisation (TOPP) along the contour's joint path q(s) under: joint velocity and
acceleration limits, the job's tangential acceleration, speed <= the requested speed, rest at
both ends; joint and tangential JERK ignored (a relaxation). q(s) is the IK of the contour's
Cartesian spline (the same :class:`~planning.trajectory.cartesian.ContourPath` the literal bound
measures) every ``ds`` mm in the plan's configuration (seeded with the drawing part's first joint
state), through a quintic interpolating spline (not the planner's end-clamped joint spline: its
clamped ends are the planner's own artefact). With x = sdot^2, u = sddot: |q' u + q'' x| <= a,
|u| <= a_tan, x <= min(v_req^2, (v / |q'|)^2). For each x the feasible u form an interval, empty
above the maximum-velocity curve (closed form: every pairwise condition is linear in x with a
positive right-hand side, so the feasible x are [0, x*]); a forward pass (max acceleration from
rest) and a backward pass (max deceleration to rest) below it give the pointwise largest
feasible sdot(s), hence the least time sum 2 ds / (sdot_i + sdot_{i+1}) (a step whose best
acceleration is negative keeps x instead: a relaxation).
The tangential jerk is put back at the two ends only, where the state is pinned (rest, zero
acceleration): the time to reach arc length d from rest is at least max(the tangential-envelope
time :func:`rest_start_time` (v_req, a_tan, j_tan), the TOPP time over [0, d]); likewise for the
last d, any d <= L / 2: the best d is taken. This makes the bound >= the literal law on a
corner-free contour and adds the corners' joint-limit slow-downs on top.

No jerk-aware CORNER term: at a corner the speed is low but the tangential acceleration is free
(not pinned as at the ends), so a local jerk argument gives nothing beyond the acceleration
limit; a bound that uses the joint jerk there needs a third-order TOPP, which forward / backward
passes do not solve (the reachable set is no longer an interval per s). The gap between the plan's
drawing time and this bound is therefore mostly the corners' jerk cost (and the planner's margins).

Stated approximations: the tool follows the contour's Cartesian spline (a different curve within
the validator's 0.1 mm could be shorter / rounder); the plan's arm configuration; derivatives of q
from quintic splines through IK samples; the TOPP's Euler steps in x on a ds grid (the grid
samples the velocity curve, which can only raise it, i.e. loosen the bound; the Euler integration
error is O(ds): on the logo the drawing bound rises by ~0.4 s from ds = 0.1 to 0.05 mm and by
~0.1 s more to 0.025 mm, so the coarse grids err low, the safe side); the literal moves' ruckig
durations rounded up to whole periods (as every plan's are).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.interpolate import make_interp_spline

from planning.kinematics import JointLimits, Kinematics
from planning.kinematics.dh import chain_frames
from planning.trajectory.cartesian import ContourPath
from planning.trajectory.clearance import job_rule
from planning.trajectory.params import TrajectoryParams
from planning.trajectory.profiles import plan_segment
from planning.trajectory.samples import KIND_APPROACH, KIND_DRAW, KIND_RETURN, Trajectory
from planning.trajectory.timing import nominal_duration_s
from planning.trajectory.topp import interval_times, topp_profile
from planning.workplane import WorkPlane

PathFn = Callable[[np.ndarray, int], np.ndarray]
"""q(x, k): the k-th derivative (N, dofs) of a joint path at parameters x (N,) (a BSpline)."""

_LEG_GRID_MM = 0.25
"""Height step of the IK grid of a leg's joint path, mm."""
_LEG_EVAL = 201
"""Points along a leg at which its derivatives are evaluated for the limits."""
DRAW_GRID_MM = 0.025
"""Arc-length step of the drawing TOPP grid, mm."""
_TINY = 1e-12


# ----------------------------------------------------------------------------------------------
# 1-DOF envelope from rest


def rest_start_time(length: float | np.ndarray, v: float, a: float, j: float) -> np.ndarray:
    """Least time (s) for any 1-DOF motion from rest (zero velocity and acceleration) to cover
    ``length`` (mm, scalar or array, >= 0) under |velocity| <= v, |acceleration| <= a,
    |jerk| <= j: the time the envelope h(t) = integral of min(v, w(t)), w(t) = integral of
    min(j t, a), needs to reach it (closed form, see the module docstring)."""
    L = np.asarray(length, dtype=np.float64)
    t1 = a / j  # acceleration reaches a
    w1 = a * t1 / 2.0  # envelope speed then
    if w1 >= v:  # speed cap before full acceleration
        tv = math.sqrt(2.0 * v / j)
        sv = j * tv**3 / 6.0
        return np.where(L <= sv, np.cbrt(6.0 * L / j), tv + (L - sv) / v)
    s1 = j * t1**3 / 6.0
    tv = t1 + (v - w1) / a
    sv = s1 + w1 * (tv - t1) + a * (tv - t1) ** 2 / 2.0
    ramp = t1 + (-w1 + np.sqrt(w1 * w1 + 2.0 * a * np.maximum(L - s1, 0.0))) / a
    return np.where(L <= s1, np.cbrt(6.0 * L / j), np.where(L <= sv, ramp, tv + (L - sv) / v))


# ----------------------------------------------------------------------------------------------
# Lift / lower legs


@dataclass(frozen=True)
class LegBound:
    """Least time over one straight leg and the relaxed Cartesian limits used.

    Attributes:
        time_s: T_lift (or T_lower), s.
        v, a, j: the relaxed height-rate limits (mm/s, mm/s^2, mm/s^3), curvature terms included.
        a_first, j_first: the same without the curvature terms (first order), for reference.
    """

    time_s: float
    v: float
    a: float
    j: float
    a_first: float
    j_first: float


def leg_time(path: PathFn, h0: float, h1: float, v_max: np.ndarray, a_max: np.ndarray, j_max: np.ndarray,
             n_eval: int = _LEG_EVAL) -> LegBound:
    """Lower bound on the time to go from rest at height ``h0`` to ``h1`` (mm) along a line whose
    joint path is ``path`` (q(h), rad), under joint limits v, a, j (6,). See the module docstring."""
    h = np.linspace(h0, h1, n_eval)
    d1 = np.abs(path(h, 1)) + _TINY
    d2, d3 = np.abs(path(h, 2)), np.abs(path(h, 3))
    length = abs(h1 - h0)
    v = float(np.max(np.min(v_max / d1, axis=1)))

    def acc(vb: float) -> float:
        return float(np.max(np.min((a_max + d2 * vb * vb) / d1, axis=1)))

    a = acc(v)
    for _ in range(2):  # |hdot| <= sqrt(2 A L) while on the line, then A, J with that speed
        v = min(v, math.sqrt(2.0 * a * length))
        a = acc(v)
    j = float(np.max(np.min((j_max + 3.0 * d2 * v * a + d3 * v**3) / d1, axis=1)))
    a_first = float(np.max(np.min(a_max / d1, axis=1)))
    j_first = float(np.max(np.min(j_max / d1, axis=1)))
    return LegBound(float(rest_start_time(length, v, a, j)), v, a, j, a_first, j_first)


def line_path(kin: Kinematics, plane: WorkPlane, xy: np.ndarray, q_seed: np.ndarray, h0: float, h1: float,
              grid_mm: float = _LEG_GRID_MM) -> PathFn:
    """q(h): IK (in the configuration of ``q_seed``) of the tool above plane point ``xy`` (mm) at
    heights h0..h1 every ``grid_mm`` at most, through a quintic interpolating spline."""
    h = np.linspace(h0, h1, max(int(math.ceil(abs(h1 - h0) / grid_mm)), 5) + 1)
    poses = plane.tool_poses(np.repeat(np.asarray(xy, dtype=np.float64).reshape(1, 2), len(h), axis=0), h)
    res = kin.ik_path(poses, q_seed)
    if res.first_failure() is not None:
        raise ValueError(f"leg above ({xy[0]:.2f}, {xy[1]:.2f}) mm has no IK in the configuration")
    return make_interp_spline(h, res.q, k=5)


# ----------------------------------------------------------------------------------------------
# Vertical reversal between the two legs of a transit

_REV_CELLS = 32
"""Cells per leg's top-speed range [0, V] in the minimisation over (v1, v2)."""
_REV_HORIZON_S = 0.3
"""Longest reversal time resolved (a reversal still unfinished then is bounded by it), s."""
_REV_STEP_S = 1e-3
"""Time step of the reversal's acceleration envelope, s."""


def leg_time_at_speed(leg: LegBound, length: float, v_top: float | np.ndarray) -> np.ndarray:
    """T_up(v_top): least time (s) from rest at the bottom of a leg of ``length`` (mm) to its
    top arriving with speed exactly ``v_top`` (mm/s, <= leg.v), under the leg's relaxed limits:
    the larger of the jerk envelope's time to the top at any speed (``leg.time_s``) and the
    acceleration-limited (bang-bang, speed-capped) time ending at ``v_top``."""
    vt = np.asarray(v_top, dtype=np.float64)
    a, v = leg.a, leg.v
    peak = np.minimum(v, np.sqrt(a * length + vt * vt / 2.0))
    ramps = (2.0 * peak * peak - vt * vt) / (2.0 * a)  # 0 -> peak -> v_top at +-a
    t = (2.0 * peak - vt) / a + np.maximum(length - ramps, 0.0) / v
    return np.maximum(leg.time_s, t)


def axis_reach(kin: Kinematics) -> np.ndarray | None:
    """(6,) R_k, mm: upper bound, over ALL configurations, on the TCP's distance from joint k's
    axis (a D-H arm: the distance of the next origin from the axis, |a_k|, plus the lengths of
    the later links and of the tool, which are constant: triangle inequality); None for a
    non-D-H (URDF) model."""
    dh = kin.model.dh
    if dh is None:
        return None
    frames = chain_frames(np.asarray(dh, dtype=np.float64), np.zeros((1, 6)))[0]
    origin = frames[:, :3, 3]
    tcp = (frames[6] @ kin.model.tool_offset_mm)[:3, 3]
    links = np.r_[np.linalg.norm(np.diff(origin, axis=0), axis=1), np.linalg.norm(tcp - origin[6])]
    radial = np.linalg.norm(np.cross(frames[:6, :3, 2], origin[1:] - origin[:6]), axis=1)
    return radial + np.array([links[k + 1:].sum() for k in range(6)])


@dataclass(frozen=True)
class LegTop:
    """One leg's side of a vertical reversal.

    Attributes:
        speeds: (n + 1,) top speeds v_k = V k / n, mm/s.
        time_s: (n + 1,) T_up(v_k), s.
        reach: (n + 1, m + 1) F(s; v_k), mm/s: upper bound on the change of the vertical speed
            within s = 0, ds, .. (``_REV_STEP_S``) after the top of the leg, if it left at v_k.
    """

    speeds: np.ndarray
    time_s: np.ndarray
    reach: np.ndarray


def leg_top(leg: LegBound, length: float, jh: np.ndarray, slope: np.ndarray, v_max: np.ndarray,
            a_max: np.ndarray, reach_mm: np.ndarray, cells: int = _REV_CELLS,
            horizon_s: float = _REV_HORIZON_S, step_s: float = _REV_STEP_S) -> LegTop:
    """The reversal side of a leg whose top configuration has plane-normal Jacobian row ``jh``
    (6,) mm/rad and joint path slope q' = ``slope`` (6,) rad/mm there (module docstring)."""
    v = leg.v * np.arange(cells + 1) / cells
    u = step_s * np.arange(1, int(math.ceil(horizon_s / step_s)) + 1)
    w = np.minimum(v_max, np.abs(slope) * v[:, None, None] + a_max * u[None, :, None])  # (n+1, m, 6)
    drift = np.cumsum(w, axis=1) * step_s  # right sums of an increasing speed bound: >= |q(t) - q(top)|
    hb = reach_mm[np.maximum.outer(np.arange(6), np.arange(6))]  # |d2 p / dq_i dq_j| <= R_max(i, j)
    gain = np.abs(jh) + drift @ hb  # >= |dh/dq_i| anywhere reachable by then
    acc = gain @ a_max + ((w @ hb) * w).sum(axis=-1)
    reach = np.concatenate([np.zeros((cells + 1, 1)), np.cumsum(acc, axis=1) * step_s], axis=1)
    return LegTop(v, leg_time_at_speed(leg, length, v), reach)


def reversal_time(up: LegTop, down: LegTop, step_s: float = _REV_STEP_S) -> float:
    """Lower bound on T_up(v1) + (reversal) + T_down(v2) over all v1, v2 (module docstring): the
    smallest, over the cells [v1_{k-1}, v1_k] x [v2_{l-1}, v2_l], of
    T_up(v1_k) + 2 s* + T_down(v2_l) with F_up(s*; v1_k) + F_down(s*; v2_l) = v1_{k-1} + v2_{l-1}
    (every term at the end of the cell that makes it smallest)."""
    g = up.reach[1:, None, :] + down.reach[None, 1:, :]  # (n, n, m + 1), increasing in s
    target = up.speeds[:-1, None] + down.speeds[None, :-1]
    m = g.shape[-1] - 1
    k = np.minimum((g < target[..., None]).sum(axis=-1), m)  # first index reaching the target
    lo = np.take_along_axis(g, np.maximum(k - 1, 0)[..., None], axis=-1)[..., 0]
    hi = np.take_along_axis(g, k[..., None], axis=-1)[..., 0]
    frac = np.where(hi > lo, np.clip((target - lo) / np.where(hi > lo, hi - lo, 1.0), 0.0, 1.0), 0.0)
    s = np.where(target <= 0.0, 0.0, (np.maximum(k - 1, 0) + np.where(k > 0, frac, 0.0)) * step_s)
    total = up.time_s[1:, None] + 2.0 * s + down.time_s[None, 1:]
    return float(total.min())


# ----------------------------------------------------------------------------------------------
# Drawing: TOPP under joint velocity / acceleration and the tangential acceleration


@dataclass(frozen=True)
class DrawBound:
    """Drawing-time bounds of one contour, s.

    Attributes:
        literal_s: the rest-to-rest law at the requested speed (tangential a, j; no joint limits).
        topp_s: TOPP under joint v / a, tangential a, requested speed; no jerk.
        topp_jerk_ends_s: TOPP with the tangential jerk envelope put back at both ends.
        bound_s: max(literal_s, topp_jerk_ends_s).
    """

    literal_s: float
    topp_s: float
    topp_jerk_ends_s: float

    @property
    def bound_s(self) -> float:
        return max(self.literal_s, self.topp_jerk_ends_s)


def draw_time(path: PathFn, length: float, params: TrajectoryParams, limits: JointLimits,
              ds: float = DRAW_GRID_MM, literal_s: float | None = None) -> DrawBound:
    """Drawing bounds of one contour of arc length ``length`` (mm) with joint path ``path``
    (q(s), rad, s in mm). See the module docstring."""
    n = max(int(math.ceil(length / ds)), 4)
    s = np.linspace(0.0, length, n + 1)
    step = s[1] - s[0]
    v_req = params.draw_speed_mm_s
    a_tan, j_tan = params.tangential_limits()
    sdot = topp_profile(path(s, 1), path(s, 2), step, limits.v_max, limits.a_max, v_req, a_tan)
    dt = interval_times(sdot, step)
    topp = float(dt.sum())
    # jerk envelope at the pinned ends: time to reach s_i from rest >= rest_start_time(s_i)
    # (only under a job's tangential acceleration and jerk: without them nothing is added)
    gain = 0.0
    if math.isfinite(a_tan) and math.isfinite(j_tan):
        half = n // 2
        env = rest_start_time(s[1:half + 1], v_req, a_tan, j_tan)
        head = np.cumsum(dt[:half])
        tail = np.cumsum(dt[::-1][:half])
        gain = max(float(np.max(env - head)), 0.0) + max(float(np.max(env - tail)), 0.0)
    if literal_s is None:
        literal_s = nominal_duration_s(length, v_req, a_tan, j_tan, params.period_s)
    return DrawBound(float(literal_s), topp, topp + gain)


def contour_path(kin: Kinematics, plane: WorkPlane, path: ContourPath, q_seed: np.ndarray, height_mm: float,
                 ds: float = DRAW_GRID_MM) -> PathFn:
    """q(s): IK of the Cartesian spline every ``ds`` mm at most (configuration of ``q_seed``),
    through a quintic interpolating spline."""
    s = np.linspace(0.0, path.length_mm, max(int(math.ceil(path.length_mm / ds)), 5) + 1)
    res = kin.ik_path(plane.tool_poses(path.position(s), height_mm), q_seed)
    if res.first_failure() is not None:
        raise ValueError("contour has no IK in the configuration")
    return make_interp_spline(s, res.q, k=5)


# ----------------------------------------------------------------------------------------------
# Whole plan


def contour_paths(drawn: list[np.ndarray], closed: list[bool], params: TrajectoryParams) -> list[ContourPath]:
    """The Cartesian spline of each drawn contour, as the planner builds it."""
    return [ContourPath(pts, c, smoothing_mm=params.smoothing_mm, spacing_mm=params.knot_spacing_mm,
                        corner_scale_mm=params.corner_scale_mm, corner_angle_deg=params.corner_angle_deg,
                        deviation_budget_mm=params.deviation_budget_mm) for pts, c in zip(drawn, closed)]


def literal_bound(traj: Trajectory, paths: list[ContourPath], params: TrajectoryParams,
                  limits: JointLimits) -> dict[str, Any]:
    """The literal bound (module docstring), s; also per-part values under ``per_contour`` / ``per_move``."""
    draw = [nominal_duration_s(p.length_mm, params.draw_speed_mm_s, *params.tangential_limits(), params.period_s)
            for p in paths]
    moves = []
    for seg in traj.segments:
        if seg.kind != KIND_DRAW:
            q0, q1 = traj.q[max(seg.start - 1, 0)], traj.q[seg.end]
            moves.append(plan_segment(q0, q1, limits.v_max, limits.a_max, limits.j_max, params.period_s).duration_s)
    return {"draw_s": float(sum(draw)), "moves_s": float(sum(moves)), "total_s": float(sum(draw) + sum(moves)),
            "per_contour": draw, "per_move": moves}


def constrained_bound(traj: Trajectory, paths: list[ContourPath], kin: Kinematics, plane: WorkPlane,
                      params: TrajectoryParams, literal: dict[str, Any], ds: float = DRAW_GRID_MM) -> dict[str, Any]:
    """The constrained bound (module docstring), s, with its components."""
    t0 = time.perf_counter()
    limits = kin.model.limits
    rule = job_rule(params)
    h0, h1 = params.draw_height_mm, params.draw_height_mm + rule.leg_height_mm
    draws = [s for s in traj.segments if s.kind == KIND_DRAW]
    if len(draws) != len(paths):
        raise ValueError(f"{len(draws)} drawing parts but {len(paths)} contours")
    per_contour = []
    mismatch = 0.0  # the bound's IK at each part's ends vs the plan's joint states there
    for seg, path, lit in zip(draws, paths, literal["per_contour"]):
        q_path = contour_path(kin, plane, path, traj.q[seg.start - 1], h0, ds)
        ends = q_path(np.array([0.0, path.length_mm]))
        mismatch = max(mismatch, float(np.abs(ends - traj.q[[seg.start - 1, seg.end]]).max()))
        per_contour.append(draw_time(q_path, path.length_mm, params, limits, ds, lit))
    t_draw = time.perf_counter() - t0

    reach_mm = axis_reach(kin)
    normal = plane.normal
    length = h1 - h0

    def leg(q: np.ndarray) -> tuple[LegBound, LegTop | None]:
        xy = plane.to_plane(kin.fk(q[None])[:, :3, 3])[0, :2]
        path = line_path(kin, plane, xy, q, h0, h1)
        bound = leg_time(path, h0, h1, limits.v_max, limits.a_max, limits.j_max)
        if reach_mm is None:
            return bound, None
        top = np.array([h1])
        jh = normal @ kin.jacobian(path(top)[0])[:3]
        return bound, leg_top(bound, length, jh, path(top, 1)[0], limits.v_max, limits.a_max, reach_mm)

    legs: dict[bytes, tuple[LegBound, LegTop | None]] = {}  # a closed contour's exit is its entry: same line

    def leg_at(q: np.ndarray) -> tuple[LegBound, LegTop | None]:
        key = np.asarray(q, dtype=np.float64).tobytes()
        if key not in legs:
            legs[key] = leg(q)
        return legs[key]

    per_move = []
    moves = [s for s in traj.segments if s.kind != KIND_DRAW]
    for seg, direct in zip(moves, literal["per_move"]):
        q0, q1 = traj.q[max(seg.start - 1, 0)], traj.q[seg.end]
        up = None if seg.kind == KIND_APPROACH else leg_at(q0)
        down = None if seg.kind == KIND_RETURN else leg_at(q1)
        t_up = 0.0 if up is None else up[0].time_s
        t_down = 0.0 if down is None else down[0].time_s
        legs_s = t_up + t_down
        if up is not None and down is not None and up[1] is not None and down[1] is not None:
            reversal = max(reversal_time(up[1], down[1]), legs_s)  # T_up(v) >= T_lift: never below
        else:
            reversal = legs_s  # one leg only (home): no reversal between two legs
        per_move.append({"kind": seg.kind, "direct_s": direct, "lift_s": t_up, "lower_s": t_down,
                         "legs_reversal_s": reversal, "bound_s": max(direct, reversal)})
    t_moves = time.perf_counter() - t0 - t_draw
    all_legs = [x[0] for x in legs.values()]
    draw = sum(c.bound_s for c in per_contour)
    move = sum(m["bound_s"] for m in per_move)
    return {
        "draw_s": float(draw), "moves_s": float(move), "total_s": float(draw + move),
        "draw": {
            "literal_s": float(sum(c.literal_s for c in per_contour)),
            "topp_s": float(sum(c.topp_s for c in per_contour)),
            "topp_jerk_ends_s": float(sum(c.topp_jerk_ends_s for c in per_contour)),
            "contours_topp_binds": int(sum(c.topp_jerk_ends_s > c.literal_s for c in per_contour)),
            "grid_mm": ds,
        },
        "moves": {
            "direct_s": float(sum(m["direct_s"] for m in per_move)),
            "legs_s": float(sum(m["lift_s"] + m["lower_s"] for m in per_move)),
            "moves_legs_bind": int(sum(m["lift_s"] + m["lower_s"] > m["direct_s"] for m in per_move)),
            "legs_reversal_s": float(sum(m["legs_reversal_s"] for m in per_move)),
            "moves_legs_reversal_bind": int(sum(m["legs_reversal_s"] > m["direct_s"] for m in per_move)),
            "reversal_s": float(sum(m["legs_reversal_s"] - m["lift_s"] - m["lower_s"] for m in per_move)),
            "reversal_applied": reach_mm is not None,
            "reversal_cells": _REV_CELLS,
            "leg_time_s": [float(min(x.time_s for x in all_legs)), float(max(x.time_s for x in all_legs))],
            "leg_limits_mm": {
                "v": [float(min(x.v for x in all_legs)), float(max(x.v for x in all_legs))],
                "a": [float(min(x.a for x in all_legs)), float(max(x.a for x in all_legs))],
                "j": [float(min(x.j for x in all_legs)), float(max(x.j for x in all_legs))],
                "a_first_order": [float(min(x.a_first for x in all_legs)), float(max(x.a_first for x in all_legs))],
                "j_first_order": [float(min(x.j_first for x in all_legs)), float(max(x.j_first for x in all_legs))],
            },
            "clearance_mm": h1 - h0,
        },
        "per_move": per_move,
        "config_mismatch_rad": mismatch,
        "compute_s": {"draw": t_draw, "moves": t_moves},
    }
