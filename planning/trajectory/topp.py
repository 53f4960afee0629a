"""Time-optimal path parameterisation (TOPP) of a joint path q(s) and its jerk-limited pass.

The drawing time law of :data:`~planning.trajectory.params.DRAW_LAW_TOPP` (units mm, rad, s;
s is arc length along the contour's Cartesian spline, q(s) its joint path):

1. **Constraints on a uniform grid** of s (step ``topp_grid_mm``). With x = sdot^2 and
   u = sddot, joint velocity and acceleration give qdot = q' sdot, qddot = q' u + q'' x, so
   |q_k' u + q_k'' x| <= a_k is linear in (u, x) (TOPP-RA's form); the job's tangential
   acceleration |u| <= a_tan and the tool speed x <= v^2 are added, and the joint jerk's
   curvature term at constant speed |q_k'''| sdot^3 <= m j_k (m = ``topp_jerk_share``) caps x
   point by point, q''' averaged as the servo samples see it at that speed
   (:func:`curvature_jerk_cap`: the slower the corner, the shorter the average).
   :func:`max_velocity_curve` gives the largest x for which some u is feasible (closed form,
   every pairwise condition is linear in x).
2. **Forward / backward passes** (:func:`topp_passes`): the largest x reachable from rest with
   the largest feasible u, and the largest from which rest can still be reached with the
   largest feasible deceleration; the pointwise minimum is the jerk-free time-optimal profile
   (the classic numerical-integration TOPP, which TOPP-RA's reachability sets reproduce).
3. **Jerk-limited pass** (:func:`smooth_in_time`): the profile has bang-bang path
   accelerations (infinite jerk). It is averaged over windows of a fixed DURATION
   (``topp_ramp_share`` x the slowest joint's a_max / j_max, at least a servo period) centred
   on each grid point, measured in the profile's own time, and capped by the profile itself:
   where the profile is concave (a speed-up that turns into a slow-down, the apex of a
   bang-bang triangle) the average lies below it and its path acceleration ramps over about one
   window instead of jumping (the joint jerk the validator sees is a change of acceleration
   over a few periods); at the bottom of a slow-down, where the average would rise above the
   profile, the profile's own bottom is kept. That bottom keeps its acceleration reversal,
   which the limit fit then slows only where the 8 ms samples say so: cheaper than eroding
   every window first so that the average stays below everywhere (measured on the logo:
   the erosion cost 0.9 s of drawing on paper-arm and 1.0 s on jaka-zu7, with the same limit
   usage). Windows in time, not in arc length, keep the ramps as short at a slow corner as on
   a straight.
4. **Rest ends**: a profile from rest whose acceleration also starts at zero needs
   sdot ~ s^(2/3) (s = j t^3 / 6), and then no more than the job's tangential acceleration, if
   it sets one: that envelope (:func:`rest_envelope`) caps x at both ends before the passes.
   Its path jerk at each end is the joint jerk budget over the largest |q'| along the stretch
   that end's ramp covers (:func:`ramp_path_jerk`), not along the whole contour: a contour
   whose joints move fastest per mm far from its ends still starts and stops at its ends' pace
   (measured on the logo: 0.7 s less drawing on jaka-zu7, 0.24 s on paper-arm).

:class:`PathLaw` turns the profile into s(t) (cubic Hermite in t through the grid, each
interval's time from the trapezoid rule 2 h / (sdot_i + sdot_i+1), the two end intervals the
cubic s ~ t^3 from rest, zero acceleration at rest), stretched to a whole number of periods. What the sampled motion really does (8 ms finite differences, the clamped
joint path's ends) is checked by :mod:`.limits_fit`, which lowers the speed cap of the windows
where a sample exceeds a limit and runs the passes again.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import CubicHermiteSpline
from scipy.ndimage import uniform_filter1d

_TINY = 1e-12
_SMOOTH_STEP_S = 5e-4
"""Time step on which the jerk-limited pass filters the profile, s."""
_JERK_LEVELS = 12
"""Speeds of the ladder :func:`curvature_jerk_cap` tries."""
_JERK_LEVEL_RATIO = 0.8
"""Ratio of consecutive speeds of that ladder (12 levels reach 9 % of the requested speed)."""


def max_velocity_curve(d1: np.ndarray, d2: np.ndarray, v_max: np.ndarray, a_max: np.ndarray,
                       v_req: float, a_tan: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Largest x = sdot^2 (mm^2/s^2) at each grid point for which some sddot is feasible, and the
    coefficients alpha, beta (N, dofs) of the acceleration bounds
    -alpha - beta x <= sddot <= alpha - beta x (joint k; with |sddot| <= a_tan).

    Args:
        d1, d2: (N, dofs) q' (rad/mm) and q'' (rad/mm^2) at the grid points.
        v_max, a_max: (dofs,) joint limits, rad/s, rad/s^2.
        v_req: tool speed cap, mm/s; a_tan: tangential acceleration limit, mm/s^2.
    """
    g = np.abs(d1) + _TINY
    alpha = a_max / g
    beta = np.where(d1 >= 0, 1.0, -1.0) * d2 / g
    # -alpha_j - beta_j x <= alpha_k - beta_k x  <=>  (beta_k - beta_j) x <= alpha_j + alpha_k
    diff = beta[:, None, :] - beta[:, :, None]
    num = alpha[:, :, None] + alpha[:, None, :]
    pair = np.where(diff > 0, num / np.where(diff > 0, diff, 1.0), np.inf).min(axis=(1, 2))
    # -a_tan <= alpha_k - beta_k x  and  -alpha_k - beta_k x <= a_tan
    ab = np.abs(beta)
    tan = np.where(ab > 0, (alpha + a_tan) / np.where(ab > 0, ab, 1.0), np.inf).min(axis=1)
    vel = np.min((v_max / g) ** 2, axis=1)
    return np.minimum(np.minimum(pair, tan), np.minimum(vel, v_req * v_req)), alpha, beta


def curvature_jerk_cap(d3: np.ndarray, step: float, jerk: np.ndarray, period_s: float, v_req: float) -> np.ndarray:
    """(N,) path speed cap (mm/s) from the curvature term of the samples' joint jerk, from the
    pointwise q''' ``d3`` (N, dofs) rad/mm^3 on a uniform grid of step ``step`` mm and the jerk
    budget ``jerk`` (dofs,) rad/s^3.

    At a constant speed v the third difference of the samples q(s(t_k)) over three periods is
    v^3 times q''' averaged with the quadratic B-spline kernel 3 v ``period_s`` long (three
    boxes v ``period_s`` long): the slower the law, the shorter the average and the nearer its
    peak to the pointwise one. Each speed v of a ladder (``v_req`` x ``_JERK_LEVEL_RATIO``^i,
    ``_JERK_LEVELS`` of them) is tried with its own kernel, and a point's cap is the best of
    min(v, cbrt(jerk / |q''' averaged at v|)). Exact for a smooth path at a ladder speed; an
    estimate elsewhere, not a bound: the grid samples q''', and a cap far below every ladder
    speed is taken with the kernel of a faster one (at a sharp corner it can be too high, which
    the limit fit corrects where a sample says so, cheaper than capping every phase of the
    sampling at its worst). The limit fit checks the samples. A level contributes at most its own
    speed, so the ladder stops once every point's cap reaches the next speed (on the logo after
    three or four of its twelve levels)."""
    share = np.ascontiguousarray((d3 / jerk).T)  # (dofs, N): q''' per unit of each joint's budget
    cap = np.zeros(len(d3))
    peaks: dict[int, np.ndarray] = {}  # box length (grid steps) -> the largest |avg| over joints
    for i in range(_JERK_LEVELS):
        v = v_req * _JERK_LEVEL_RATIO**i
        size = max(int(round(v * period_s / step)), 1)
        if size not in peaks:  # the slow levels often share a box length
            avg = share
            for _ in range(3):
                avg = uniform_filter1d(avg, size, axis=-1, mode="nearest")
            peaks[size] = np.abs(avg).max(axis=0)
        # the least over joints of cbrt(jerk / |avg|): cbrt(1 / the largest |avg| / jerk)
        cap = np.maximum(cap, np.minimum(v, np.cbrt(1.0 / (peaks[size] + _TINY))))
        if cap.min() >= v_req * _JERK_LEVEL_RATIO ** (i + 1):  # no slower level can raise a point's cap
            break
    return cap


def topp_passes(x_max: np.ndarray, alpha: np.ndarray, beta: np.ndarray, step: float, a_tan: float) -> np.ndarray:
    """Pointwise largest feasible sdot (mm/s) below the curve ``x_max`` (N,) (mm^2/s^2) on a
    uniform grid of step ``step`` (mm), rest at both ends, with the acceleration bounds of
    :func:`max_velocity_curve` (forward pass: largest acceleration, backward: largest
    deceleration; a step whose best acceleration is negative keeps x, as the curve allows).

    Each pass is the plain recursion, point by point, except along runs where the profile stays
    on the curve it starts from: there one vectorised test per point (the same arithmetic)
    shows that the step changes nothing, and the pass jumps to the run's end (most of a contour
    is drawn at a cap, so most of the grid is skipped)."""
    x = np.array(x_max, dtype=np.float64)
    x[0] = x[-1] = 0.0
    two_h = 2.0 * step
    x = _forward_pass(x, alpha, beta, two_h, a_tan)
    return np.sqrt(np.maximum(_forward_pass(x[::-1], alpha[::-1], -beta[::-1], two_h, a_tan)[::-1], 0.0))


def _forward_pass(x: np.ndarray, alpha: np.ndarray, beta: np.ndarray, two_h: float, a_tan: float) -> np.ndarray:
    """x lowered so that x[i + 1] <= x[i] + 2 h u[i] where u[i] = min(a_tan, min_k alpha_ik -
    beta_ik x[i]) > 0 (else x[i + 1] <= x[i]), in order of i (:func:`topp_passes`; the
    backward pass is this one on the reversed grid with beta negated)."""
    start = x.tolist()
    unchanged = _next_cap(x, alpha, beta, two_h, a_tan)[:-1] >= x[1:]
    step_ok = unchanged.tolist()
    # jump_to[i]: the first j >= i whose step may change x[j + 1]
    bad = np.flatnonzero(~unchanged)
    jump_to = np.r_[bad, len(x) - 1][np.searchsorted(bad, np.arange(len(x) - 1))].tolist()
    xs = list(start)
    n = len(xs)
    i = 0
    while i < n - 1:
        xi = xs[i]
        if xi == start[i] and step_ok[i]:
            i = jump_to[i]
            continue
        hi = a_tan
        for a_k, b_k in zip(alpha[i].tolist(), beta[i].tolist()):
            c = a_k - b_k * xi
            if c < hi:
                hi = c
        nxt = xi + two_h * hi if hi > 0.0 else xi
        if nxt < xs[i + 1]:
            xs[i + 1] = nxt
        i += 1
    return np.array(xs)


def _next_cap(x: np.ndarray, alpha: np.ndarray, beta: np.ndarray, two_h: float, a_tan: float) -> np.ndarray:
    """(N,) the recursion's next value from each x[i] itself, as :func:`_forward_pass` computes it."""
    hi = np.minimum((alpha - beta * x[:, None]).min(axis=1), a_tan)
    return np.where(hi > 0.0, x + two_h * hi, x)


def topp_profile(d1: np.ndarray, d2: np.ndarray, step: float, v_max: np.ndarray, a_max: np.ndarray,
                 v_req: float, a_tan: float) -> np.ndarray:
    """The jerk-free time-optimal sdot (mm/s) on a uniform grid (step mm) with path derivatives
    d1 = q', d2 = q'' (N, dofs) there, rest at both ends: :func:`max_velocity_curve` then
    :func:`topp_passes`."""
    x, alpha, beta = max_velocity_curve(d1, d2, v_max, a_max, v_req, a_tan)
    return topp_passes(x, alpha, beta, step, a_tan)


def interval_times(sdot: np.ndarray, step: float) -> np.ndarray:
    """(N - 1,) time over each grid interval at the profile ``sdot`` (mm/s), s."""
    return 2.0 * step / np.maximum(sdot[1:] + sdot[:-1], _TINY)


def smooth_in_time(sdot: np.ndarray, step: float, width_s: float) -> np.ndarray:
    """The jerk-limited pass (module docstring, 3): ``sdot`` (N,) mm/s on a uniform grid (step
    mm) averaged over windows of ``width_s`` (s) in the profile's own time, never above sdot.

    The profile is resampled every ``_SMOOTH_STEP_S`` of its own time (t(s) from the trapezoid
    rule), filtered there with fixed windows, and each filtered value is put back at the arc
    length it was taken at: the windows are exact durations, so the filtered acceleration
    changes evenly."""
    s = np.arange(len(sdot)) * step
    t = np.r_[0.0, np.cumsum(interval_times(sdot, step))]
    tau = np.linspace(0.0, t[-1], max(int(math.ceil(t[-1] / _SMOOTH_STEP_S)), 2) + 1)
    s_tau, v_tau = np.interp(tau, t, s), np.interp(tau, t, sdot)
    width = max(int(round(width_s / (tau[1] - tau[0]))), 1)
    smooth = uniform_filter1d(v_tau, width, mode="nearest")
    return np.minimum(np.interp(s, s_tau, smooth), sdot)


def rest_envelope(s: np.ndarray, length_mm: float, jerk_mm_s3: float, accel_mm_s2: float = math.inf,
                  end_jerk_mm_s3: float | None = None) -> np.ndarray:
    """sdot (mm/s) of a motion from rest with zero acceleration at constant path jerk j until its
    acceleration reaches a, then at constant acceleration a, at arc length s from the start, and
    the same into rest at the end with path jerk ``end_jerk_mm_s3`` (None: j); the lower of the
    two at each s. From rest: first s = j t^3 / 6, sdot = j t^2 / 2, i.e. (j / 2) (6 d / j)^(2/3);
    from d1 = a^3 / (6 j^2) on, sdot^2 = (a^2 / 2 j)^2 + 2 a (d - d1); a = inf: the jerk phase
    only."""
    s = np.asarray(s, dtype=np.float64)
    end = jerk_mm_s3 if end_jerk_mm_s3 is None else end_jerk_mm_s3
    return np.minimum(_from_rest(s.clip(0.0), jerk_mm_s3, accel_mm_s2),
                      _from_rest((length_mm - s).clip(0.0), end, accel_mm_s2))


def ramp_path_jerk(s: np.ndarray, d1: np.ndarray, jerk: np.ndarray, v_req: float, accel_mm_s2: float = math.inf,
                   jerk_mm_s3: float = math.inf) -> float:
    """Path jerk (mm/s^3) for :func:`rest_envelope`'s start on the grid ``s`` (N,) mm from 0,
    with q' ``d1`` (N, dofs) rad/mm there and the joint jerk budget ``jerk`` (dofs,) rad/s^3:
    the least over joints and grid points of jerk_k / |q'_k| over the stretch the start's ramp
    covers (from rest to ``v_req`` mm/s under the path jerk found and, when finite, the
    tangential acceleration ``accel_mm_s2``), not over the whole path; at most the tangential
    jerk ``jerk_mm_s3``. From rest the joint jerk is q' times the path jerk (its other terms
    carry sdot or sddot), so the ramp's joint jerk stays in the budget where |q'| does not
    exceed the stretch's largest.

    A fixed point from the whole path's least value: each step takes the least over the ramp of
    the previous one, which is at least as high, so the new ramp is no longer and lies inside
    the stretch it was taken over (every step stays valid). For a path's end, pass the arc
    lengths from the end and q' reversed."""
    pointwise = np.min(np.asarray(jerk) / (np.abs(d1) + _TINY), axis=1)
    running = np.minimum.accumulate(pointwise)  # least over [0, s_i]
    j = min(float(running[-1]), jerk_mm_s3)
    for _ in range(len(s)):
        reach = _ramp_length(j, accel_mm_s2, v_req)
        nxt = min(float(running[min(int(np.searchsorted(s, reach, side="left")), len(s) - 1)]), jerk_mm_s3)
        if nxt <= j:
            break
        j = nxt
    return j


def _ramp_length(jerk_mm_s3: float, accel_mm_s2: float, v_req: float) -> float:
    """Distance (mm) the start of :func:`rest_envelope` takes to reach ``v_req`` (mm/s)."""
    if math.isfinite(accel_mm_s2):
        v1 = accel_mm_s2**2 / (2.0 * jerk_mm_s3)
        if v_req > v1:
            return accel_mm_s2**3 / (6.0 * jerk_mm_s3**2) + (v_req * v_req - v1 * v1) / (2.0 * accel_mm_s2)
    return jerk_mm_s3 / 6.0 * (2.0 * v_req / jerk_mm_s3) ** 1.5


def _from_rest(d: np.ndarray, jerk_mm_s3: float, accel_mm_s2: float) -> np.ndarray:
    """sdot (mm/s) at distance ``d`` (mm) of the start from rest of :func:`rest_envelope`."""
    sdot = 0.5 * jerk_mm_s3 * np.cbrt(6.0 * d / jerk_mm_s3) ** 2
    if math.isfinite(accel_mm_s2):
        d1 = accel_mm_s2**3 / (6.0 * jerk_mm_s3**2)
        v1 = accel_mm_s2**2 / (2.0 * jerk_mm_s3)
        sdot = np.where(d > d1, np.sqrt(v1 * v1 + 2.0 * accel_mm_s2 * np.maximum(d - d1, 0.0)), sdot)
    return sdot


@dataclass(frozen=True)
class PathLaw:
    """s(t) of one contour from a path-speed profile on a grid, rest to rest, whole periods.

    Attributes:
        s: (N,) grid, 0 .. L, mm.
        sdot: (N,) path speed there (0 at both ends), mm/s, before the stretch to whole periods.
        period_s: the servo period, s.
    """

    s: np.ndarray
    sdot: np.ndarray
    period_s: float
    t: np.ndarray = field(init=False, repr=False, compare=False)
    _spline: CubicHermiteSpline = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        step = float(self.s[1] - self.s[0])
        dt = interval_times(self.sdot, step)
        # the end intervals start / end at rest: s = h (t / t1)^3 there (zero acceleration at
        # rest, the cubic Hermite piece with these end speeds), which lasts 3 h / sdot
        dt[0], dt[-1] = 3.0 * step / max(self.sdot[1], _TINY), 3.0 * step / max(self.sdot[-2], _TINY)
        t = np.r_[0.0, np.cumsum(dt)]
        whole = max(math.ceil(t[-1] / self.period_s - 1e-9), 1) * self.period_s
        stretch = whole / t[-1]
        t = t * stretch
        t[-1] = whole
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "_spline", CubicHermiteSpline(t, self.s, self.sdot / stretch))

    @property
    def length_mm(self) -> float:
        """L, mm."""
        return float(self.s[-1])

    @property
    def duration_s(self) -> float:
        """Whole number of periods, s."""
        return float(self.t[-1])

    def arc_length(self, t: np.ndarray) -> np.ndarray:
        """s (mm) at times ``t`` (s, clamped to [0, duration])."""
        return self._spline(np.clip(np.asarray(t, dtype=np.float64), 0.0, self.duration_s))

    def times_at(self, s: np.ndarray, period_s: float) -> np.ndarray:
        """Times (s) at which the law reaches arc lengths ``s`` (mm, non-decreasing); linear in
        the grid (``period_s`` is accepted for the interface of
        :meth:`~planning.trajectory.timing.TimeLaw.times_at`)."""
        del period_s
        return np.interp(s, self.s, self.t)
