"""The cycle-time lower bounds of bench/plan.py (bench/bounds.py) on hand-computable cases."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.interpolate import make_interp_spline

from bench.bounds import (LegBound, constrained_bound, contour_paths, draw_time, interval_times, leg_time,
                          leg_time_at_speed, leg_top, literal_bound, rest_start_time,
                          reversal_time, topp_profile)
from planning.contour import Contour
from planning.kinematics import JointLimits, Kinematics, load_robot
from planning.trajectory import build_trajectory
from planning.trajectory.assemble import drawn_contours
from planning.trajectory.params import TrajectoryParams
from planning.trajectory.profiles import plan_segment
from planning.trajectory.topp import max_velocity_curve
from planning.trajectory.timing import rest_to_rest_law
from test_trajectory_support import in_order


def _line(gains: list[float], length: float, curvature: list[float] | None = None):
    """q(x) = g x (+ c x^2 / 2) per DOF, as a quintic spline like the bound's own paths."""
    x = np.linspace(0.0, length, 41)
    g = np.asarray(gains)[None, :]
    c = np.zeros_like(g) if curvature is None else np.asarray(curvature)[None, :]
    return make_interp_spline(x, g * x[:, None] + 0.5 * c * x[:, None] ** 2, k=5)


def _envelope_distance(t: float, v: float, a: float, j: float, n: int = 200001) -> float:
    """Integral of min(v, w) with w = integral of min(j t, a), by the trapezoidal rule."""
    tt = np.linspace(0.0, t, n)
    acc = np.minimum(j * tt, a)
    w = np.r_[0.0, np.cumsum((acc[1:] + acc[:-1]) / 2 * np.diff(tt))]
    speed = np.minimum(v, w)
    return float(np.sum((speed[1:] + speed[:-1]) / 2 * np.diff(tt)))


@pytest.mark.parametrize("length", [0.1, 3.0, 20.0])
def test_rest_start_time_phases(length: float) -> None:
    v, a, j = 50.0, 500.0, 10000.0  # jerk phase ends at 0.05 s, 0.208 mm; speed 50 at 2.6 mm
    t = float(rest_start_time(length, v, a, j))
    t1, w1, s1 = a / j, a * a / (2 * j), j * (a / j) ** 3 / 6
    tv = t1 + (v - w1) / a
    sv = s1 + w1 * (tv - t1) + a * (tv - t1) ** 2 / 2
    if length <= s1:
        expected = (6 * length / j) ** (1 / 3)
    elif length <= sv:
        expected = t1 + (-w1 + math.sqrt(w1**2 + 2 * a * (length - s1))) / a
    else:
        expected = tv + (length - sv) / v
    assert t == pytest.approx(expected, rel=1e-12)
    assert _envelope_distance(t, v, a, j) == pytest.approx(length, rel=1e-6)


def test_rest_start_time_speed_cap_before_full_acceleration() -> None:
    v, a, j = 10.0, 1000.0, 1000.0  # a^2 / 2j = 500 > v: never reaches full acceleration
    for length in (0.5, 50.0):
        t = float(rest_start_time(length, v, a, j))
        assert _envelope_distance(t, v, a, j) == pytest.approx(length, rel=1e-6)


def test_leg_bound_of_constant_gain_line_is_the_closed_form_and_below_ruckig() -> None:
    g, L = 0.01, 5.0  # rad/mm; joint limits 1 rad/s, 5 rad/s^2, 100 rad/s^3
    vj, aj, jj = np.array([1.0]), np.array([5.0]), np.array([100.0])
    bound = leg_time(_line([g], L), 0.0, L, vj, aj, jj)
    a, j = 5.0 / g, 100.0 / g
    v = min(1.0 / g, math.sqrt(2 * a * L))  # the speed the leg's length allows
    assert bound.a == pytest.approx(a, rel=1e-9) and bound.j == pytest.approx(j, rel=1e-9)
    assert bound.v == pytest.approx(v, rel=1e-9)
    t1, w1, s1 = a / j, a * a / (2 * j), j * (a / j) ** 3 / 6
    assert bound.time_s == pytest.approx(t1 + (-w1 + math.sqrt(w1**2 + 2 * a * (L - s1))) / a, rel=1e-9)
    one = np.ones(1)
    for v_end in (0.0, 20.0, 40.0):  # real time-optimal legs, any top speed, are not faster
        seg = plan_segment(0 * one, L * one, one / g, a * one, j * one, 0.008, None, v_end * one, discrete=False)
        assert seg.duration_s >= bound.time_s


def test_leg_bound_includes_the_curvature_terms() -> None:
    vj, aj, jj = np.full(2, 3.0), np.full(2, 12.0), np.full(2, 800.0)
    straight = leg_time(_line([0.02, 0.005], 5.0), 0.0, 5.0, vj, aj, jj)
    curved = leg_time(_line([0.02, 0.005], 5.0, [4e-4, 0.0]), 0.0, 5.0, vj, aj, jj)
    assert curved.a > curved.a_first and curved.j > curved.j_first
    assert curved.time_s < straight.time_s  # larger relaxed limits: a smaller (still valid) bound


def test_max_velocity_curve_matches_brute_force() -> None:
    rng = np.random.default_rng(3)
    d1, d2 = rng.normal(0, 0.01, (30, 6)), rng.normal(0, 1e-3, (30, 6))
    vmax, amax, a_tan = np.full(6, 3.0), np.full(6, 12.0), 500.0
    x, _, _ = max_velocity_curve(d1, d2, vmax, amax, 1e4, a_tan)
    for i in range(len(d1)):
        def feasible(xx: float) -> bool:
            lo, hi = -a_tan, a_tan
            for g, c, a in zip(d1[i], d2[i], amax):
                b = sorted(((-a - c * xx) / g, (a - c * xx) / g))
                lo, hi = max(lo, b[0]), min(hi, b[1])
            return lo <= hi and all(abs(g) * math.sqrt(xx) <= v for g, v in zip(d1[i], vmax))
        assert feasible(x[i] * (1 - 1e-9)) and not feasible(x[i] * (1 + 1e-6))


@pytest.mark.parametrize("length", [20.0, 1.0])
def test_topp_on_a_straight_line_is_the_bang_bang_time(length: float) -> None:
    # joint 0 binds: speed 1 / 0.025 = 40 mm/s < 50, acceleration 12 / 0.025 = 480 < 500 (tangential)
    path = _line([0.025, -0.02], length)
    lim = JointLimits(np.full(6, -9.0), np.full(6, 9.0), np.full(6, 1.0), np.full(6, 12.0), np.full(6, 800.0))
    step = 1.0 / 60  # V^2 / (2 A) = 5 / 3 mm: the corners of the profile fall on the grid
    s = np.linspace(0.0, length, int(round(length / step)) + 1)
    sdot = topp_profile(path(s, 1), path(s, 2), s[1], lim.v_max[:2], lim.a_max[:2], 50.0, 500.0)
    v, a = 40.0, 480.0
    expected = length / v + v / a if length >= v * v / a else 2 * math.sqrt(length / a)
    assert float(interval_times(sdot, s[1]).sum()) == pytest.approx(expected, rel=1e-9)


def test_draw_bound_on_a_free_line_puts_the_jerk_back_at_the_ends() -> None:
    params = TrajectoryParams(draw_accel_mm_s2=500.0, draw_jerk_mm_s3=5000.0)  # tangential limits bind
    lim = JointLimits(np.full(6, -9.0), np.full(6, 9.0), np.full(6, 3.0), np.full(6, 12.0), np.full(6, 800.0))
    L, v, a, j = 40.0, 50.0, 500.0, 5000.0
    b = draw_time(_line([0.002] * 6, L), L, params, lim, ds=0.025)
    assert b.topp_s == pytest.approx(L / v + v / a, rel=1e-6)
    # the envelope cruises from sv: each end costs 0.05 - (sv - 2.5) / v more than the TOPP
    t1, w1 = a / j, a * a / (2 * j)
    tv = t1 + (v - w1) / a
    sv = j * t1**3 / 6 + w1 * (tv - t1) + a * (tv - t1) ** 2 / 2
    assert b.topp_jerk_ends_s == pytest.approx(b.topp_s + 2 * (tv - v / a - (sv - v * v / (2 * a)) / v), rel=1e-6)
    literal = rest_to_rest_law(L, v, a, j, params.period_s).duration_s
    assert b.topp_s < b.topp_jerk_ends_s <= literal == b.bound_s


def _bang_bang_time(length: float, v: float, a: float, v_end: float) -> float:
    """Time-optimal double integrator from rest over ``length`` ending at ``v_end``, |v| <= v, |a| <= a."""
    peak = math.sqrt(a * length + v_end**2 / 2)
    if peak <= v:
        return peak / a + (peak - v_end) / a
    return v / a + (v - v_end) / a + (length - (2 * v * v - v_end**2) / (2 * a)) / v


def test_leg_time_at_speed_on_a_constant_gain_line_is_the_closed_form() -> None:
    g, L = 0.01, 5.0  # rad/mm; joint limits 1 rad/s, 5 rad/s^2, 100 rad/s^3: V = sqrt(2 A L) = 100 mm/s
    bound = leg_time(_line([g], L), 0.0, L, np.array([1.0]), np.array([5.0]), np.array([100.0]))
    speeds = np.linspace(0.0, bound.v, 9)
    t = leg_time_at_speed(bound, L, speeds)
    for v_end, got in zip(speeds, t):
        assert got == pytest.approx(max(bound.time_s, _bang_bang_time(L, bound.v, bound.a, v_end)), rel=1e-12)
    assert np.all(np.diff(t) <= 1e-15)  # arriving faster is never slower
    assert t[0] == pytest.approx(2 * math.sqrt(L / bound.a), rel=1e-12) and t[0] > bound.time_s
    assert t[-1] == pytest.approx(bound.time_s)  # full speed: the jerk envelope binds
    one = np.ones(1)
    for v_end in speeds[:-1]:  # real jerk-limited legs ending at v_end are not faster
        seg = plan_segment(0 * one, L * one, one / g, 500 * one, 1e4 * one, 0.008, None, v_end * one, discrete=False)
        assert seg.duration_s >= float(leg_time_at_speed(bound, L, v_end)) - 1e-12


@pytest.mark.parametrize("gain_h", [50.0, 200.0])  # reversal acceleration A_h = gain_h x 10 vs the leg's A = 1000
def test_reversal_on_a_symmetric_one_dof_case_matches_the_hand_minimum(gain_h: float) -> None:
    L, A = 5.0, 1000.0
    leg = LegBound(time_s=0.0, v=math.sqrt(2 * A * L), a=A, j=1e9, a_first=A, j_first=1e9)  # no jerk term
    jh = np.array([gain_h, 0, 0, 0, 0, 0])
    a_max, v_max = np.full(6, 10.0), np.full(6, 1e3)
    a_h = gain_h * 10.0
    # no curvature / drift (zero reach): the vertical acceleration bound is the constant A_h
    top = leg_top(leg, L, jh, np.zeros(6), v_max, a_max, np.zeros(6), cells=200, step_s=5e-4)
    np.testing.assert_allclose(top.reach[3], a_h * 5e-4 * np.arange(top.reach.shape[1]), rtol=1e-9, atol=1e-9)
    got = reversal_time(top, top, step_s=5e-4)
    # by hand: 2 min_v [T_up(v) + v / A_h], T_up(v) = (2 sqrt(A L + v^2 / 2) - v) / A; stationary at
    # v / peak = 1 - A / A_h when A_h > A, else at v = 0
    if a_h > A:
        r = 1 - A / a_h
        v = math.sqrt(r * r * A * L / (1 - r * r / 2))
    else:
        v = 0.0
    expected = 2 * ((2 * math.sqrt(A * L + v * v / 2) - v) / A + v / a_h)
    assert got <= expected + 1e-12  # a lower bound on the minimum ...
    assert got == pytest.approx(expected, rel=1e-2)  # ... and a close one (cells of 0.5 mm/s)
    grid = np.linspace(0.0, leg.v, 2001)  # brute force over (v1, v2) agrees
    per_leg = leg_time_at_speed(leg, L, grid)
    brute = (per_leg[:, None] + per_leg[None, :] + (grid[:, None] + grid[None, :]) / a_h).min()
    assert got <= brute and brute == pytest.approx(expected, rel=1e-5)


def _circle(cx: float, cy: float, r: float, n: int = 200) -> Contour:
    th = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return Contour(np.column_stack([cx + r * np.cos(th), cy + r * np.sin(th)]))


def test_reversal_bound_never_exceeds_the_planned_moves_on_the_paper_arm() -> None:
    model = load_robot("paper-arm")
    kin = Kinematics(model)
    plane = model.default_work_plane
    contours = [_circle(-30, 10, 10), _circle(25, -15, 6), _circle(0, 30, 4)]
    tour = in_order(3)
    params = TrajectoryParams()
    traj = build_trajectory(contours, tour, kin, plane, params, model.home_q)
    paths = contour_paths(drawn_contours(contours, tour), [c.closed for c in contours], params)
    literal = literal_bound(traj, paths, params, model.limits)
    bound = constrained_bound(traj, paths, kin, plane, params, literal, ds=0.1)
    moves = bound["per_move"]
    planned = [s.duration_s for s in traj.segments if s.kind != "draw"]
    assert [m["kind"] for m in moves] == ["approach", "transit", "transit", "return"]
    for m, t in zip(moves, planned):
        assert m["legs_reversal_s"] >= m["lift_s"] + m["lower_s"]
        assert m["bound_s"] == max(m["direct_s"], m["legs_reversal_s"]) <= t + 1e-9
    for m in moves[1:3]:  # both legs: the reversal adds time
        assert m["legs_reversal_s"] > m["lift_s"] + m["lower_s"] + 0.01
    for m in (moves[0], moves[-1]):  # one leg: no reversal term
        assert m["legs_reversal_s"] == m["lift_s"] + m["lower_s"]
    assert bound["moves"]["reversal_applied"]
    assert bound["moves_s"] == pytest.approx(sum(m["bound_s"] for m in moves))
