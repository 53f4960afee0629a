"""Ruckig segments (checked against ruckig's own at_time) and the drawing time laws."""

from __future__ import annotations

import numpy as np
import pytest
from ruckig import DurationDiscretization, InputParameter, Ruckig, Trajectory

from planning.errors import TrajectoryError
from planning.trajectory.profiles import concatenate, plan_segment, segment_duration
from planning.trajectory.timing import capped_law, reachable_speed, rest_to_rest_law, sample_times, window_caps

DT = 0.008


def test_segment_matches_ruckig_at_time_and_meets_boundary_states() -> None:
    start, end = np.array([0.0, 1.0, -0.5]), np.array([1.2, 0.4, 0.3])
    v0, v1 = np.array([0.3, -0.2, 0.0]), np.array([0.5, 0.0, -0.1])
    a0, a1 = np.array([0.5, 0.0, -0.2]), np.array([0.0, 0.1, 0.0])
    vmax, amax, jmax = np.array([1.0, 2.0, 1.5]), np.array([3.0, 2.0, 4.0]), np.array([20.0, 15.0, 30.0])
    seg = plan_segment(start, end, vmax, amax, jmax, DT, v0, v1, a0, a1)
    assert seg.duration_s / DT == pytest.approx(round(seg.duration_s / DT), abs=1e-9)
    otg, inp, ref = Ruckig(3, DT), InputParameter(3), Trajectory(3)
    inp.current_position, inp.current_velocity, inp.current_acceleration = start.tolist(), v0.tolist(), a0.tolist()
    inp.target_position, inp.target_velocity, inp.target_acceleration = end.tolist(), v1.tolist(), a1.tolist()
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = vmax.tolist(), amax.tolist(), jmax.tolist()
    inp.duration_discretization = DurationDiscretization.Discrete
    otg.calculate(inp, ref)
    t = np.linspace(0.0, seg.duration_s, 97)
    p, v, a = seg.evaluate(t)
    expected = np.array([ref.at_time(x) for x in t])  # (N, 3 [p, v, a], dofs)
    np.testing.assert_allclose(p, expected[:, 0], atol=1e-9)
    np.testing.assert_allclose(v, expected[:, 1], atol=1e-9)
    np.testing.assert_allclose(a, expected[:, 2], atol=1e-9)
    pe, ve, ae = seg.evaluate(np.array([0.0, seg.duration_s, seg.duration_s + 1.0]))
    np.testing.assert_allclose(pe[0], start, atol=1e-9)
    np.testing.assert_allclose(ve[0], v0, atol=1e-9)
    np.testing.assert_allclose(ae[0], a0, atol=1e-9)
    for k in (1, 2):  # at the end, and clamped past it (no extrapolation)
        np.testing.assert_allclose(pe[k], end, atol=1e-9)
        np.testing.assert_allclose(ve[k], v1, atol=1e-9)
        np.testing.assert_allclose(ae[k], a1, atol=1e-9)


def test_segment_rejects_malformed_input() -> None:
    with pytest.raises(TrajectoryError):
        plan_segment(np.zeros(2), np.ones(3), np.ones(2), np.ones(2), np.ones(2), DT)
    with pytest.raises(TrajectoryError):
        plan_segment(np.zeros(1), np.array([np.nan]), np.ones(1), np.ones(1), np.ones(1), DT)


def test_segment_duration_is_plan_segments_and_fails_alike() -> None:
    """segment_duration (no phase tables) gives exactly plan_segment's duration on random
    boundary states, discrete and continuous, and raises where it raises (a start outside the
    limits needs a brake phase; malformed input)."""
    rng = np.random.default_rng(7)
    vmax, amax, jmax = np.array([1.0, 2.0, 1.5]), np.array([3.0, 2.0, 4.0]), np.array([20.0, 15.0, 30.0])
    outcomes = {"planned": 0, "refused": 0}
    for _ in range(200):
        start, end = rng.uniform(-1.0, 1.0, (2, 3))
        v0, v1 = rng.uniform(-1.1, 1.1, (2, 3)) * vmax  # some starts over the velocity limit
        a0, a1 = rng.uniform(-0.5, 0.5, (2, 3)) * amax
        for discrete in (True, False):
            args = (start, end, vmax, amax, jmax, DT, v0, np.clip(v1, -vmax, vmax), a0, a1)
            try:
                expected = plan_segment(*args, discrete=discrete).duration_s
            except TrajectoryError:
                with pytest.raises(TrajectoryError):
                    segment_duration(*args, discrete=discrete)
                outcomes["refused"] += 1
                continue
            assert segment_duration(*args, discrete=discrete) == expected
            outcomes["planned"] += 1
    assert min(outcomes.values()) > 20  # both branches were exercised
    with pytest.raises(TrajectoryError):
        segment_duration(np.zeros(2), np.ones(3), np.ones(2), np.ones(2), np.ones(2), DT)


def test_concatenated_segments_evaluate_piecewise() -> None:
    one = np.ones(1)
    a = plan_segment(0 * one, 5 * one, 10 * one, 50 * one, 500 * one, DT, None, 4 * one, discrete=False)
    b = plan_segment(5 * one, 9 * one, 10 * one, 50 * one, 500 * one, DT, 4 * one, None, discrete=False)
    table = concatenate([a, b], np.array([0.0, a.duration_s]))
    t = np.linspace(0, a.duration_s + b.duration_s, 200)
    got = table.evaluate(t)[0][:, 0]
    ref = np.where(t <= a.duration_s, a.evaluate(t)[0][:, 0], b.evaluate(t - a.duration_s)[0][:, 0])
    np.testing.assert_allclose(got, ref, atol=1e-9)


def check_law(law, v_cap, a_max, j_max) -> None:
    t = sample_times(law.duration_s, DT / 8)
    s, v, a = law.state(t)
    assert law.duration_s / DT == pytest.approx(round(law.duration_s / DT), abs=1e-9)
    assert s[0] == pytest.approx(0.0, abs=1e-12) and v[0] == pytest.approx(0.0, abs=1e-12)
    assert s[-1] == pytest.approx(law.length_mm, abs=1e-9)
    assert v[-1] == pytest.approx(0.0, abs=1e-9) and a[-1] == pytest.approx(0.0, abs=1e-9)
    assert np.all(v >= -1e-9) and np.all(np.diff(s) >= -1e-12)
    assert np.all(v <= v_cap(s) + 1e-6)
    assert np.all(np.abs(a) <= a_max + 1e-6)
    jerk = np.diff(a) / np.diff(t)
    assert np.all(np.abs(jerk) <= j_max * (1 + 1e-6))


def test_rest_to_rest_law_meets_limits_and_ends_at_rest_at_the_length() -> None:
    law = rest_to_rest_law(123.4, 50.0, 500.0, 5000.0, DT)
    check_law(law, lambda s: 50.0, 500.0, 5000.0)
    short = rest_to_rest_law(0.7, 50.0, 500.0, 5000.0, DT)  # never reaches the cruise speed
    check_law(short, lambda s: 50.0, 500.0, 5000.0)


def test_capped_law_never_exceeds_the_window_caps() -> None:
    s_curve = np.linspace(0.0, 60.0, 601)
    v_curve = 50.0 - 45.0 * np.exp(-((s_curve - 20.0) / 1.5) ** 2) - 30.0 * np.exp(-((s_curve - 41.0) / 0.5) ** 2)
    edges, caps = window_caps(s_curve, v_curve, 60.0, 2.0, 50.0)
    assert np.all(caps <= 50.0) and caps.min() < 6.0
    law = capped_law(edges, caps, np.full(len(caps), 400.0), np.full(len(caps), 4000.0), DT)

    def cap_at(s: np.ndarray) -> np.ndarray:
        w = np.clip(np.searchsorted(edges, s, side="right") - 1, 0, len(caps) - 1)
        return caps[w]

    check_law(law, cap_at, 400.0, 4000.0)
    # and under the curve itself wherever a window's cap is taken from it
    t = sample_times(law.duration_s, DT)
    s, v, _ = law.state(t)
    assert np.all(v <= np.interp(s, s_curve, v_curve) * 1.0 + 1e-6)


def test_reachable_speed_is_exactly_reachable_within_the_distance() -> None:
    one = np.ones(1)
    for v0, d, a, j in ((0.0, 0.5, 500.0, 5000.0), (5.0, 3.0, 500.0, 5000.0), (20.0, 40.0, 300.0, 2000.0)):
        v1 = reachable_speed(v0, d, a, j, 1e9)
        # independent check with ruckig: a profile from v0 to v1 over exactly d has to keep
        # accelerating all the way (no cruise, no overshoot): its duration equals the speed-change time
        seg = plan_segment(0 * one, d * one, 1e9 * one, a * one, j * one, DT, v0 * one, v1 * one, discrete=False)
        dv = v1 - v0
        t_change = 2 * np.sqrt(dv / j) if dv <= a * a / j else dv / a + a / j
        assert seg.duration_s == pytest.approx(t_change, rel=2e-3)
        assert np.all(seg.evaluate(np.linspace(0, seg.duration_s, 200))[1] >= v0 - 1e-9)
        # 1 % more is not reachable: ruckig then needs longer than the change itself
        over = plan_segment(0 * one, d * one, 1e9 * one, a * one, j * one, DT, v0 * one, (v0 + 1.01 * dv) * one, discrete=False)
        assert over.duration_s > 1.01 * t_change
        assert reachable_speed(v0, d, a, j, v0 + 0.1 * dv) == pytest.approx(v0 + 0.1 * dv)
