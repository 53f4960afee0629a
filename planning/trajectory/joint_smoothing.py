"""Method step 6: the paper's clamped quintic B-spline through a contour's raw IK samples.

One spline per contour, all joints at once (``make_interp_spline``, k = 5), with zero first and
second derivatives at both ends (the paper's extra equations). Knots: the paper uses the
accumulated chord length normalised to [0, 1]; here the parameter is the arc length s (mm) of the
raw samples along the Cartesian spline (their accumulated chord length to ~1e-6 mm; not
normalised, so it is the time law's own coordinate). The drawing samples are q(s(t_k)): the
path (this spline) and the time law s(t) stay separate, and since q'(s) = q''(s) = 0 at the ends,
the joint velocity q' sdot and acceleration q'' sdot^2 + q' sddot are zero there whatever the law.

The Table 4 metric (paper: std of joint acceleration and jerk, "raw IK samples" vs "after the
quintic B-spline", improvement (x - x_hat) / x in %), as it matters to a user: how much smoother
the arm moves than it would if it simply followed the picture's points.
- raw: IK of each contour's own points (the picture's boundary points as extracted, in drawing
  order, before any Cartesian smoothing or spline), each point at the time the contour's final
  time law reaches its arc length along the polyline (scaled to the spline's length), so the
  raw motion follows the same time law;
- smoothed: the final 8 ms samples of the same contour (what the arm receives).
Both sides use ONE derivative estimator, at the samples' own times: k! x the k-th divided
difference of k + 1 consecutive samples (:func:`~planning.trajectory.differences.divided_differences`;
on the 8 ms grid it is exactly the validator's uniform difference). A wider stencil on one side
only (``np.gradient`` three times spans 7 samples and cancels a sample-to-sample zig-zag) would
measure the estimator rather than the motion.
Per joint, pooled over every contour (each contour's arrays concatenated before the std):
raw std, smoothed std and improvement for acceleration (rad/s^2) and jerk (rad/s^3). A joint
whose drawing motion spans less than ``MOVING_RANGE_RAD`` on every contour is reported as not
moving (``moving`` false, improvement 0), like the paper's joint 5.

The same table with the paper's own "raw" (IK of the Cartesian spline samples fed to the quintic,
every ``ik_spacing_mm``, at the times the law reaches them) is reported alongside, labelled as
the spline-sample variant: it measures what the quintic adds over the Cartesian spline alone.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import BSpline, make_interp_spline

from planning.trajectory.differences import divided_differences

MOVING_RANGE_RAD = 1e-3
"""A joint whose drawing motion spans less than this counts as not moving (paper's joint 5)."""


def clamped_quintic(u: np.ndarray, q: np.ndarray) -> BSpline:
    """Quintic B-spline through samples ``q`` (N, d) at increasing parameters ``u`` (N,), with zero
    first and second derivatives at both ends."""
    z = np.zeros(q.shape[1])
    return make_interp_spline(u, q, k=5, bc_type=([(1, z), (2, z)], [(1, z), (2, z)]))


@dataclass(frozen=True)
class SmoothnessRow:
    """Table 4 row for one joint (1-based ``joint``); accelerations rad/s^2, jerks rad/s^3."""

    joint: int
    moving: bool
    raw_accel_std: float
    smooth_accel_std: float
    accel_improvement_pct: float
    raw_jerk_std: float
    smooth_jerk_std: float
    jerk_improvement_pct: float

    def to_dict(self) -> dict[str, float | int | bool]:
        """JSON-ready form."""
        return dict(self.__dict__)


def _improvement(raw: float, smooth: float) -> float:
    return 100.0 * (raw - smooth) / raw if raw > 0 else 0.0


def _spread(values: np.ndarray) -> float:
    """Standard deviation of ``values``; 0.0 for none (contours too short to have a third
    difference: nothing to measure, and never a NaN in the plan report's JSON)."""
    return float(values.std()) if values.size else 0.0


def smoothness_table(
    raw: Sequence[tuple[np.ndarray, np.ndarray]], smoothed: Sequence[np.ndarray], period_s: float
) -> tuple[SmoothnessRow, ...]:
    """Table 4 over all contours.

    Args:
        raw: per contour, (times (N,) s strictly increasing, raw IK samples (N, d) rad): the IK of
            the contour's own points at their times (see module docstring).
        smoothed: per contour, final samples (M, d) rad every ``period_s`` s from t = 0.
    """
    raw_d = [divided_differences(t, q) for t, q in raw]
    smooth_d = [divided_differences(np.arange(len(q)) * period_s, q) for q in smoothed]
    ra, rj, sa, sj = (np.vstack([d[k] for d in ds]) for ds in (raw_d, smooth_d) for k in (1, 2))
    span = np.max([np.ptp(q, axis=0) for _, q in raw], axis=0)
    rows = []
    for k in range(ra.shape[1]):
        r_a, s_a, r_j, s_j = (_spread(x[:, k]) for x in (ra, sa, rj, sj))
        moving = bool(span[k] >= MOVING_RANGE_RAD)
        rows.append(SmoothnessRow(
            k + 1, moving, r_a, s_a, _improvement(r_a, s_a) if moving else 0.0,
            r_j, s_j, _improvement(r_j, s_j) if moving else 0.0,
        ))
    return tuple(rows)
