"""The clamped quintic B-spline (method step 6) and the Table 4 metric."""

from __future__ import annotations

import numpy as np
import pytest

from planning.trajectory.differences import divided_differences, uniform_differences
from planning.trajectory.joint_smoothing import clamped_quintic, smoothness_table


def test_clamped_quintic_interpolates_with_zero_end_velocity_and_acceleration() -> None:
    rng = np.random.default_rng(0)
    u = np.cumsum(rng.uniform(0.1, 0.3, 60))
    q = np.cumsum(rng.normal(0, 0.05, (60, 6)), axis=0)
    spline = clamped_quintic(u, q)
    assert spline.k == 5
    np.testing.assert_allclose(spline(u), q, atol=1e-9)
    for end in (u[0], u[-1]):
        np.testing.assert_allclose(spline(np.array([end]), 1), 0.0, atol=1e-9)
        np.testing.assert_allclose(spline(np.array([end]), 2), 0.0, atol=1e-9)


def test_finite_differences_against_a_known_polynomial() -> None:
    t = np.arange(50) * 0.008
    q = np.column_stack([t**3, 2 * t**2])
    v, a, j = uniform_differences(q, 0.008)
    np.testing.assert_allclose(j[:, 0], 6.0, rtol=1e-6)
    np.testing.assert_allclose(a[:, 1], 4.0, rtol=1e-6)
    tn = np.sort(np.r_[0.0, np.random.default_rng(1).uniform(0, 1, 200), 1.0])
    vn, an, jn = divided_differences(tn, np.column_stack([tn**3, tn**2]))
    np.testing.assert_allclose(jn[:, 0], 6.0, rtol=1e-6)  # exact on a cubic at any times
    np.testing.assert_allclose(an[:, 1], 2.0, rtol=1e-9)
    np.testing.assert_allclose(vn[:, 1], tn[1:] + tn[:-1], rtol=1e-9)


def test_divided_differences_equal_the_uniform_ones_on_the_servo_grid() -> None:
    q = np.random.default_rng(3).normal(size=(40, 6))
    for d, u in zip(divided_differences(np.arange(40) * 0.008, q), uniform_differences(q, 0.008)):
        np.testing.assert_allclose(d, u, rtol=1e-9, atol=1e-6)


def test_divided_differences_see_a_sample_to_sample_zig_zag() -> None:
    # a staircase-like alternation: central differences (np.gradient) cancel it, the estimator must not
    t = np.arange(30) * 0.004
    q = (0.001 * (-1.0) ** np.arange(30))[:, None]
    _, a, j = divided_differences(t, q)
    np.testing.assert_allclose(np.abs(a), 4 * 0.001 / 0.004**2)
    np.testing.assert_allclose(np.abs(j), 8 * 0.001 / 0.004**3)


def test_table4_rows_match_an_independent_computation() -> None:
    rng = np.random.default_rng(2)
    t_raw = np.sort(rng.uniform(0, 2, 300))
    q_raw = np.column_stack([np.sin(t_raw) + rng.normal(0, 1e-4, 300), np.zeros(300)])
    smooth = np.column_stack([np.sin(np.arange(251) * 0.008), np.zeros(251)])
    (row1, row2) = smoothness_table([(t_raw, q_raw)], [smooth], 0.008)
    x = q_raw[:, 0]
    # second divided difference x 2, written out
    ra = 2 * ((x[2:] - x[1:-1]) / (t_raw[2:] - t_raw[1:-1]) - (x[1:-1] - x[:-2]) / (t_raw[1:-1] - t_raw[:-2])) / (t_raw[2:] - t_raw[:-2])
    sa = np.diff(smooth[:, 0], 2) / 0.008**2
    assert row1.raw_accel_std == pytest.approx(ra.std())
    assert row1.smooth_accel_std == pytest.approx(sa.std())
    assert row1.accel_improvement_pct == pytest.approx(100 * (ra.std() - sa.std()) / ra.std())
    assert row1.moving and row1.accel_improvement_pct > 90  # noisy raw vs clean samples
    assert not row2.moving and row2.jerk_improvement_pct == 0.0


def test_sample_ratios_are_the_worst_joint_per_difference_order() -> None:
    from planning.trajectory.differences import sample_ratios

    dt = 0.5
    q = np.array([[0.0, 0.0], [1.0, -2.0], [1.0, -2.0], [4.0, -2.0]])
    lim = np.array([2.0, 8.0])
    r = sample_ratios(q, dt, lim, lim, lim)
    # v: (2, -4), (0, 0), (6, 0); a: (-4, 8), (12, 0); j: (32, -16)
    np.testing.assert_allclose(r[:, 0], [max(2 / 2, 4 / 8), 0.0, 6 / 2, 0.0])
    np.testing.assert_allclose(r[:, 1], [max(4 / 2, 8 / 8), 12 / 2, 0.0, 0.0])
    np.testing.assert_allclose(r[:, 2], [max(32 / 2, 16 / 8), 0.0, 0.0, 0.0])


def test_contours_too_short_for_a_third_difference_give_zero_not_nan() -> None:
    """Three raw samples have no jerk (third difference): the table says 0, finite and JSON-safe,
    while the acceleration rows still measure the one second difference there is."""
    t_raw = np.array([0.0, 0.01, 0.03])
    q_raw = np.column_stack([[0.0, 0.2, 0.1], np.zeros(3)])
    smooth = np.column_stack([np.linspace(0.0, 0.1, 3), np.zeros(3)])
    (row1, _) = smoothness_table([(t_raw, q_raw)], [smooth], 0.008)
    assert row1.raw_jerk_std == 0.0 and row1.smooth_jerk_std == 0.0 and row1.jerk_improvement_pct == 0.0
    assert row1.raw_accel_std == 0.0  # a single second difference: no spread
    assert all(np.isfinite(v) for v in row1.to_dict().values() if isinstance(v, float))
