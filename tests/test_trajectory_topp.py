"""The ``topp`` drawing time law: the time-optimal profile against toppra and closed forms, the
jerk-limited pass, the law's rest ends, and whole contours on the real presets checked sample by
sample against the joint limits (finite differences computed here) and the corners' deviation."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq

from bench.reference import toppra_time
from planning.kinematics import Kinematics, load_robot
from planning.trajectory.drawing import ContourDrawer
from planning.trajectory.limits_fit import fit_contour
from planning.trajectory.params import DRAW_LAW_WINDOWS, TrajectoryParams
from planning.trajectory.topp import (
    PathLaw, curvature_jerk_cap, interval_times, ramp_path_jerk, rest_envelope, smooth_in_time, topp_passes,
    topp_profile,
)

DT = 0.008


def curved_path(s: np.ndarray, k: int = 0) -> np.ndarray:
    """A 3-joint path q(s) (rad, s mm) with changing curvature, and its k-th derivative."""
    w = np.array([0.11, 0.07, 0.19])
    amp = np.array([0.4, 0.7, 0.15])
    ph = np.array([0.0, 1.0, 2.0])
    out = amp * w**k * np.sin(w * s[:, None] + ph + k * np.pi / 2)
    if k == 0:
        out = out + 0.002 * s[:, None]
    elif k == 1:
        out = out + 0.002
    return out


def test_topp_profile_matches_toppra_on_a_curved_joint_path() -> None:
    s = np.linspace(0.0, 60.0, 1201)
    v, a = np.array([0.8, 1.0, 0.9]), np.array([3.0, 2.0, 4.0])
    ours = float(interval_times(topp_profile(curved_path(s, 1), curved_path(s, 2), s[1], v, a, 50.0, 1e9), s[1]).sum())
    theirs = toppra_time(s, curved_path(s), v, a, 50.0)
    assert ours == pytest.approx(theirs, rel=0.01)
    assert ours > 60.0 / 50.0  # the joints bind somewhere: slower than the speed cap alone


def test_speed_cap_and_tangential_acceleration_alone_give_the_closed_form() -> None:
    length, speed, a_tan = 30.0, 40.0, 1500.0
    s = np.linspace(0.0, length, 30001)
    d1 = np.tile([1e-4, 0.0], (len(s), 1))  # a nearly still straight joint line: no joint binds
    sdot = topp_profile(d1, np.zeros_like(d1), s[1], np.ones(2), np.ones(2), speed, a_tan)
    expected = length / speed + speed / a_tan  # cruise plus the two constant-acceleration ramps
    assert float(interval_times(sdot, s[1]).sum()) == pytest.approx(expected, rel=1e-3)


def test_jerk_limited_pass_stays_below_and_makes_the_acceleration_continuous() -> None:
    step = 0.01
    s = np.arange(0.0, 20.0 + step / 2, step)
    a = 800.0  # a bang-bang triangle: accelerate to the middle, then brake at once
    sdot = np.sqrt(2.0 * a * np.minimum(s, s[-1] - s))
    smooth = smooth_in_time(sdot, step, 3 * DT)
    assert np.all(smooth <= sdot + 1e-12)
    assert smooth[0] == 0.0 and smooth[-1] == 0.0
    t = np.r_[0.0, np.cumsum(interval_times(smooth, step))]
    accel = np.diff(smooth) / np.diff(t)
    raw_accel = np.diff(sdot) / np.diff(np.r_[0.0, np.cumsum(interval_times(sdot, step))])
    mid = slice(len(s) // 4, 3 * len(s) // 4)
    assert np.abs(np.diff(raw_accel[mid])).max() > a  # the triangle's apex: a jump of 2 a
    # the smoothed acceleration changes gradually: no step above a tenth of that jump
    assert np.abs(np.diff(accel[mid])).max() < 0.2 * a


def test_jerk_limited_pass_keeps_the_bottom_of_a_slow_down() -> None:
    """A V-shaped dip (brake at 800 mm/s^2 into a 10 mm/s bottom, then speed up): the average
    would rise above a convex profile, so the pass returns the profile's own bottom there and
    never anything above it; away from the dip (the flat 40 mm/s runs) it is unchanged."""
    step = 0.01
    s = np.arange(0.0, 30.0 + step / 2, step)
    a, bottom, top = 800.0, 10.0, 40.0
    sdot = np.minimum(np.sqrt(bottom**2 + 2.0 * a * np.abs(s - 15.0)), top)
    smooth = smooth_in_time(sdot, step, 3 * DT)
    assert np.all(smooth <= sdot + 1e-12)
    at = int(np.argmin(sdot))
    assert smooth[at] == pytest.approx(bottom, rel=1e-9)
    flat = (np.abs(s - 15.0) > 10.0) & (s > 3.0) & (s < 27.0)
    assert np.allclose(smooth[flat], top)


def test_rest_envelope_is_the_jerk_then_acceleration_limited_start() -> None:
    """Against a plain time stepping of the start (jerk j until the acceleration reaches a, then
    a): the envelope's speed at each distance from the nearer end, both ends alike."""
    j, a, length = 20000.0, 400.0, 10.0
    s = np.linspace(0.0, length, 2001)
    env = rest_envelope(s, length, j, a)
    dt = 1e-6
    t = np.arange(0.0, 0.2, dt)
    acc = np.minimum(j * t, a)
    vel = np.cumsum(acc) * dt
    pos = np.cumsum(vel) * dt
    half = s <= length / 2
    assert env[half] == pytest.approx(np.interp(s[half], pos, vel), abs=0.05)
    assert env[::-1][half] == pytest.approx(env[half], abs=1e-9)
    assert rest_envelope(s, length, j)[half][5] == pytest.approx(0.5 * j * np.cbrt(6 * s[5] / j) ** 2)


def ramp_reach(j: float, a: float, v: float) -> float:
    """Distance (mm) a start from rest at path jerk j, then acceleration a, takes to reach speed v,
    by time stepping."""
    dt = 2e-7
    t = np.arange(0.0, 0.2, dt)
    vel = np.cumsum(np.minimum(j * t, a)) * dt
    pos = np.cumsum(vel) * dt
    return float(pos[np.searchsorted(vel, v)])


@pytest.mark.parametrize("a_tan", [np.inf, 3000.0])
def test_ramp_path_jerk_is_the_largest_whose_ramp_keeps_the_joint_jerk(a_tan: float) -> None:
    """A joint path whose |q'| (rad/mm) grows along s: the start's path jerk is the largest j for
    which every grid point the ramp covers (time-stepped here) has |q'_k| j <= jerk_k (found by
    bisection), far above the whole path's least jerk_k / |q'_k|; from the other end, where the
    largest |q'| is, it is that least value; a tangential jerk below it caps it."""
    s = np.linspace(0.0, 40.0, 4001)
    d1 = np.column_stack([0.004 + 0.0015 * s, np.full_like(s, 0.002), -0.002 * s])
    jerk = np.array([800.0, 600.0, 900.0])
    v = 50.0

    def feasible(j: float) -> bool:
        ramp = s <= ramp_reach(j, a_tan, v)
        return bool(np.all(np.abs(d1[ramp]) * j <= jerk * (1 + 1e-12)))

    whole = float(np.min(jerk / np.abs(d1).max(axis=0)))
    lo, hi = whole, float(np.min(jerk[:2] / np.abs(d1[0, :2])))  # (joint 2 is still at s = 0)
    assert feasible(lo) and not feasible(hi)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if feasible(mid) else (lo, mid)
    got = ramp_path_jerk(s, d1, jerk, v, a_tan)
    assert feasible(got)
    assert got == pytest.approx(lo, rel=0.01)
    assert got > 5.0 * whole
    assert ramp_path_jerk(40.0 - s[::-1], d1[::-1], jerk, v, a_tan) == pytest.approx(whole, rel=1e-9)
    assert ramp_path_jerk(s, d1, jerk, v, a_tan, jerk_mm_s3=0.5 * whole) == 0.5 * whole


def test_path_law_is_rest_to_rest_on_whole_periods() -> None:
    step = 0.1
    s = np.arange(0.0, 12.0 + step / 2, step)
    sdot = np.minimum(30.0, 60.0 * np.cbrt(np.minimum(s, s[-1] - s)) ** 2)
    law = PathLaw(s, sdot, DT)
    n = round(law.duration_s / DT)
    assert law.duration_s == pytest.approx(n * DT, abs=1e-12)
    t = np.arange(n + 1) * DT
    pos = law.arc_length(t)
    assert pos[0] == 0.0 and pos[-1] == pytest.approx(s[-1], abs=1e-12)
    assert np.all(np.diff(pos) >= -1e-12)
    speed = np.diff(pos) / DT
    assert speed.max() <= 30.0 * (1 + 1e-6)
    assert speed[0] < 0.2 * 30.0 and speed[-1] < 0.2 * 30.0  # starts and ends at rest
    assert law.times_at(np.array([0.0, s[-1]]), DT) == pytest.approx([0.0, law.duration_s])


def square(cx: float, cy: float, half: float, n: int = 40) -> np.ndarray:
    """A closed square (four right-angle corners) as points, mm, first point repeated last."""
    u = np.linspace(-half, half, n, endpoint=False)
    pts = np.vstack([np.column_stack([u, -np.full(n, half)]), np.column_stack([np.full(n, half), u]),
                     np.column_stack([-u, np.full(n, half)]), np.column_stack([-np.full(n, half), -u])])
    pts = pts + [cx, cy]
    return np.vstack([pts, pts[:1]])


def zigzag(cx: float, cy: float) -> np.ndarray:
    """An open zig-zag with sharp (about 30 degree) turns, mm."""
    x = cx + np.linspace(-20.0, 20.0, 9)
    y = cy + np.where(np.arange(9) % 2 == 0, -4.0, 4.0)
    return np.column_stack([x, y])


def fd_usage(q: np.ndarray, limits) -> np.ndarray:
    """(3,) worst |v|/v_max, |a|/a_max, |j|/j_max of uniform samples with rest before and after,
    by plain differences (independent of the planner's helper)."""
    padded = np.vstack([q[:1], q[:1], q[:1], q, q[-1:], q[-1:], q[-1:]])
    out = []
    for n, lim in zip((1, 2, 3), (limits.v_max, limits.a_max, limits.j_max)):
        d = padded.copy()
        for _ in range(n):
            d = (d[1:] - d[:-1]) / DT
        out.append(float((np.abs(d) / lim).max()))
    return np.array(out)


def distance_to_polyline(p: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """(N,) distance of points p (N, 2) to the polyline (M, 2), mm."""
    a, b = poly[:-1], poly[1:]
    ab = b - a
    t = np.clip(np.einsum("nmk,mk->nm", p[:, None] - a[None], ab) / np.maximum((ab**2).sum(1), 1e-12), 0, 1)
    closest = a[None] + t[..., None] * ab[None]
    return np.linalg.norm(p[:, None] - closest, axis=2).min(axis=1)


@pytest.mark.parametrize("robot", ["paper-arm", "jaka-zu7"])
@pytest.mark.parametrize("shape", ["square", "zigzag"])
def test_contour_law_meets_limits_at_every_sample_and_holds_its_corners(robot: str, shape: str) -> None:
    model = load_robot(robot)
    kin = Kinematics(model)
    plane = model.default_work_plane
    points = square(-10.0, 5.0, 12.0) if shape == "square" else zigzag(5.0, -10.0)
    closed = shape == "square"
    fitted = {}
    for law in ("topp", DRAW_LAW_WINDOWS):
        params = TrajectoryParams(draw_law=law)
        drawer = ContourDrawer(kin, plane, model.limits, params)
        prepared = drawer.prepare(points, closed, model.home_q)
        fitted[law] = fit_contour(drawer, prepared, model.limits, params, shape)
    q = fitted["topp"].sampled.q
    usage = fd_usage(q, model.limits)
    assert np.all(usage <= 1.0 + 1e-9), usage
    # the law uses the limits it is given (it is not slow by a margin): some limit, the jerk at
    # the corners, is reached to within 10 %
    assert usage.max() > 0.9
    xy = plane.to_plane(kin.fk(q)[:, :3, 3])
    assert np.abs(xy[:, 2] - TrajectoryParams().draw_height_mm).max() < 1e-6
    # never faster than the requested speed (chords of the FK samples; the fit's slack 0.5 %)
    chord_speed = np.linalg.norm(np.diff(xy, axis=0), axis=1) / DT
    assert chord_speed.max() <= TrajectoryParams().draw_speed_mm_s * 1.005 + 1e-9
    deviation = distance_to_polyline(xy[:, :2], points)
    assert deviation.max() <= 0.1
    at = np.r_[1:len(points) - 1] if not closed else np.r_[0, 40, 80, 120]
    corners = points[at]
    near = np.linalg.norm(xy[:, None, :2] - corners[None], axis=2).min(axis=1) < 1.0
    assert near.sum() > 3 * len(corners)  # the law slows into every corner: samples crowd there
    assert deviation[near].max() <= 0.1
    # each corner is rounded no more than the budget allows: a path within d of both edges of a
    # corner of interior angle theta passes within d / sin(theta / 2) of its vertex
    prev = points[at - 1] if not closed else points[(at - 1) % (len(points) - 1)]
    nxt = points[at + 1]
    u, w = prev - corners, nxt - corners
    theta = np.arccos(np.einsum("ij,ij->i", u, w) / np.linalg.norm(u, axis=1) / np.linalg.norm(w, axis=1))
    dense = np.vstack([np.linspace(a, b, 10, endpoint=False) for a, b in zip(xy[:-1, :2], xy[1:, :2])])
    reach = np.array([distance_to_polyline(c[None], np.vstack([dense, xy[-1:, :2]]))[0] for c in corners])
    assert np.all(reach <= 0.1 / np.sin(theta / 2) + 1e-6), (reach, theta)
    # and it is faster than the earlier window law on the same path
    assert fitted["topp"].sampled.duration_s < fitted[DRAW_LAW_WINDOWS].sampled.duration_s


def test_curvature_jerk_cap_gives_the_constant_speed_jerk_of_the_samples() -> None:
    """On q = A sin(w s) the samples at a constant speed v have third differences of at most
    A (2 sin(w v dt / 2))^3 / dt^3 (closed form): the cap is the speed at which that meets the
    budget, up to the ladder's whole-step box widths, and samples at the cap keep the budget
    within that."""
    amp, w, budget = np.array([0.02, 0.05]), np.array([2.0, 0.7]), np.array([500.0, 300.0])
    step = 0.01
    s = np.arange(0.0, 40.0, step)
    d3 = -amp * w**3 * np.cos(w * s[:, None])
    cap = curvature_jerk_cap(d3, step, budget, DT, 50.0)

    def worst_jerk(v: float) -> np.ndarray:
        return amp * (2.0 * np.sin(w * v * DT / 2.0)) ** 3 / DT**3 / budget

    v_star = brentq(lambda v: worst_jerk(v).max() - 1.0, 1e-3, 50.0)
    mid = slice(len(s) // 4, 3 * len(s) // 4)  # away from the filters' edges
    assert 0.95 * v_star <= cap[mid].min() <= 1.03 * v_star
    v = float(cap[mid].min())
    samples = np.arange(5.0, 35.0, v * DT)
    jerk = np.abs(np.diff(amp * np.sin(w * samples[:, None]), 3, axis=0)) / DT**3 / budget
    assert jerk.max() <= 1.1  # (1.03)^3: the ladder's box widths are whole grid steps
    assert jerk.max() > 0.85  # not slow by margin


def _ladder_cap_by_prefix_sums(d3: np.ndarray, step: float, jerk: np.ndarray, v_req: float) -> np.ndarray:
    """The curvature cap with every level of the ladder (no early stop), each box average from a
    prefix sum with the ends held (mode "nearest"): an independent evaluation of the same definition."""
    from planning.trajectory.topp import _JERK_LEVEL_RATIO, _JERK_LEVELS

    share = d3 / jerk
    cap = np.zeros(len(d3))
    for i in range(_JERK_LEVELS):
        v = v_req * _JERK_LEVEL_RATIO**i
        size = max(int(round(v * DT / step)), 1)
        avg = share
        for _ in range(3):
            left = size // 2  # how scipy centres an even box
            padded = np.vstack([np.repeat(avg[:1], left, axis=0), avg, np.repeat(avg[-1:], size - 1 - left, axis=0)])
            c = np.vstack([np.zeros((1, avg.shape[1])), np.cumsum(padded, axis=0)])
            avg = (c[size:] - c[:-size]) / size
        cap = np.maximum(cap, np.minimum(v, np.cbrt(1.0 / (np.abs(avg).max(axis=1) + 1e-300))))
    return cap


@pytest.mark.parametrize("sharpness, amplitude", [(0.3, 0.01), (3.0, 0.01), (30.0, 0.01), (30.0, 1.0)])
def test_curvature_jerk_cap_stops_its_ladder_only_where_nothing_can_change(sharpness: float, amplitude: float) -> None:
    """Smooth to corner-like q''' (a bump of growing sharpness on a sine): the cap equals every
    level of the ladder evaluated independently (prefix sums), so stopping early loses nothing;
    the sharp case does reach the slow levels."""
    step = 0.0125
    s = np.arange(0.0, 30.0, step)
    d3 = np.c_[0.002 * np.cos(0.5 * s), amplitude * sharpness * np.exp(-(((s - 15.0) * sharpness) ** 2))]
    budget = np.array([400.0, 300.0])
    cap = curvature_jerk_cap(d3, step, budget, DT, 50.0)
    # prefix sums cancel a few digits; a level skipped wrongly would be a whole ladder step (20 %) off
    np.testing.assert_allclose(cap, _ladder_cap_by_prefix_sums(d3, step, budget, 50.0), rtol=1e-6)
    if amplitude >= 1.0:
        assert cap.min() < 50.0 * 0.8**8  # the corner needed the slow end of the ladder



@pytest.mark.parametrize("robot", ["paper-arm", "jaka-zu7"])
def test_a_tangential_limit_applies_only_where_the_job_sets_one(robot: str) -> None:
    """A straight 30 mm stroke: with no tangential limit (the default) the tool speeds up faster
    than a gentle process limit, bound by the joints alone; with the job's limit set, the tool's
    acceleration along the stroke (FK of the samples, second differences, rest before and after)
    stays inside it."""
    model = load_robot(robot)
    kin = Kinematics(model)
    plane = model.default_work_plane
    points = np.column_stack([np.linspace(-15.0, 15.0, 31), np.full(31, 5.0)])
    gentle = 400.0  # mm/s^2

    def tool_accel(params: TrajectoryParams) -> tuple[float, float]:
        drawer = ContourDrawer(kin, plane, model.limits, params)
        fitted = fit_contour(drawer, drawer.prepare(points, False, model.home_q), model.limits, params, "stroke")
        x = plane.to_plane(kin.fk(fitted.sampled.q)[:, :3, 3])[:, 0]
        x = np.r_[x[0], x[0], x, x[-1], x[-1]]
        return float(np.abs(np.diff(x, 2)).max() / DT**2), fitted.sampled.duration_s

    assert TrajectoryParams().tangential_limits() == (np.inf, np.inf)
    free_accel, free_s = tool_accel(TrajectoryParams())
    limited_accel, limited_s = tool_accel(TrajectoryParams(draw_accel_mm_s2=gentle, draw_jerk_mm_s3=20000.0))
    assert free_accel > 2.0 * gentle, free_accel
    assert limited_accel <= gentle * (1 + 1e-6), limited_accel
    assert limited_s > free_s


def plain_passes(x_max: np.ndarray, alpha: np.ndarray, beta: np.ndarray, step: float, a_tan: float) -> np.ndarray:
    """The forward / backward recursion of the passes, every point in turn, as written plainly."""
    x = np.array(x_max, dtype=np.float64)
    x[0] = x[-1] = 0.0
    for i in range(len(x) - 1):
        u = min(a_tan, *(alpha[i] - beta[i] * x[i]))
        x[i + 1] = min(x[i + 1], x[i] + 2 * step * u if u > 0 else x[i])
    for i in range(len(x) - 1, 0, -1):
        u = min(a_tan, *(alpha[i] + beta[i] * x[i]))
        x[i - 1] = min(x[i - 1], x[i] + 2 * step * u if u > 0 else x[i])
    return np.sqrt(np.maximum(x, 0.0))


@pytest.mark.parametrize("seed", range(6))
def test_passes_skip_only_steps_that_change_nothing(seed: int) -> None:
    """The passes jump along runs that stay on their curve; on random caps (smooth and with
    narrow dips), bounds and tangential limits they equal the plain recursion to the last bit."""
    rng = np.random.default_rng(seed)
    for _ in range(40):
        n = int(rng.integers(2, 300))
        cap = np.minimum(2500.0, rng.uniform(100, 3000, n) * (1 + np.sin(np.arange(n) / rng.uniform(2, 40))))
        cap[rng.integers(0, n, 3)] *= 0.05
        alpha, beta = rng.uniform(100, 3000, (n, 6)), rng.normal(0, 0.5, (n, 6))
        a_tan = float(rng.choice([np.inf, 2000.0, 300.0]))
        assert np.array_equal(topp_passes(cap, alpha, beta, 0.05, a_tan), plain_passes(cap, alpha, beta, 0.05, a_tan))
