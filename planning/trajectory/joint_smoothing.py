"""Method step 6: the paper's clamped quintic B-spline through a contour's raw IK samples.

One spline per contour, all joints at once (``make_interp_spline``, k = 5), with zero first and
second derivatives at both ends (the paper's extra equations). Knots: the paper uses the
accumulated chord length normalised to [0, 1]; here the parameter is the arc length s (mm) of the
raw samples along the Cartesian spline (their accumulated chord length to ~1e-6 mm; not
normalised, so it is the time law's own coordinate). The drawing samples are q(s(t_k)): the
path (this spline) and the time law s(t) stay separate, and since q'(s) = q''(s) = 0 at the ends,
the joint velocity q' sdot and acceleration q'' sdot^2 + q' sddot are zero there whatever the law.

The Table 4 metric (paper): per joint, the standard deviation over all drawing samples of the
joint acceleration and jerk, raw vs smoothed, and the improvement (x - x_hat) / x in %.
- raw: the IK samples at their own (non-uniform) times, derivatives by ``np.gradient`` with the
  sample times as coordinates, applied three times (see :mod:`.differences`);
- smoothed: the final 8 ms samples of the spline, derivatives by the same uniform finite
  differences the validator uses (what the arm receives), not the spline's analytic ones.
Pooled over every contour (each contour's arrays concatenated before the std).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import BSpline, make_interp_spline

from planning.trajectory.differences import nonuniform_derivatives, uniform_differences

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


def smoothness_table(
    raw: Sequence[tuple[np.ndarray, np.ndarray]], smoothed: Sequence[np.ndarray], period_s: float
) -> tuple[SmoothnessRow, ...]:
    """Table 4 over all contours.

    Args:
        raw: per contour, (times (N,) s, raw IK samples (N, d) rad).
        smoothed: per contour, final samples (M, d) rad every ``period_s``.
    """
    raw_d = [nonuniform_derivatives(t, q) for t, q in raw]
    smooth_d = [uniform_differences(q, period_s) for q in smoothed]
    ra = np.vstack([d[1] for d in raw_d])
    rj = np.vstack([d[2] for d in raw_d])
    sa = np.vstack([d[1] for d in smooth_d])
    sj = np.vstack([d[2] for d in smooth_d])
    span = np.max([np.ptp(q, axis=0) for _, q in raw], axis=0)
    rows = []
    for k in range(ra.shape[1]):
        r_a, s_a, r_j, s_j = (float(x[:, k].std()) for x in (ra, sa, rj, sj))
        rows.append(SmoothnessRow(
            k + 1, bool(span[k] >= MOVING_RANGE_RAD),
            r_a, s_a, _improvement(r_a, s_a), r_j, s_j, _improvement(r_j, s_j),
        ))
    return tuple(rows)
