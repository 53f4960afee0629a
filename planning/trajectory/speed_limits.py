"""Constraints of the drawing time law from the joint limits (the toppra-like "constraints" part).

With the joint path q(s) in arc length s (mm) and the law s(t):

    qdot   = q' sdot
    qddot  = q'' sdot^2 + q' sddot
    qdddot = q''' sdot^3 + 3 q'' sdot sddot + q' sdddot

The joint budgets are split: a fraction ``m`` (``curve_margin``) of each acceleration and jerk
limit goes to the curvature terms at constant speed, which caps the path speed point by point:

    v_lim(s) = min over joints of ( v_max / |q'|, sqrt(m a_max / |q''|), cbrt(m j_max / |q'''|) )

and the rest (1 - m) to the speed changes: the tangential acceleration of a window of the law
is held to (1 - m) a_max / max|q'|, and its jerk gets half of the remaining jerk budget through
the tangential term (1 - m)/2 j_max / max|q'| and half through the cross term
3 max|q''| cap sddot <= (1 - m)/2 j_max, which bounds sddot again. The derivatives are those of
the contour's clamped quintic joint spline q(s) (:mod:`.joint_smoothing`). Sharp corners have
large q'' and q''': the tool must slow down there, and change speed gently.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import BSpline
from scipy.ndimage import uniform_filter1d

from planning.kinematics import JointLimits

_TINY = 1e-12


def path_derivatives(s: np.ndarray, joint_path: BSpline, stencil_mm: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """|q'|, |q''|, |q'''| (each (N, 6), rad/mm^k) at arc lengths ``s`` (mm, about evenly spaced).

    What the arm sees are finite differences over consecutive periods: the k-th difference is
    the k-th derivative averaged over k periods. So q'' and q''' are averaged (signed) over
    2 and 3 x ``stencil_mm`` (the distance of one period at the requested speed) before their
    magnitude is taken; the ripple of the spline's third derivative between knots, which no
    sample sees, does not cap the speed.
    """
    step = max(float(np.median(np.diff(s))), 1e-9)
    out = [np.abs(joint_path(s, 1))]
    for k in (2, 3):
        width = max(int(round(k * stencil_mm / step)), 1)
        out.append(np.abs(uniform_filter1d(joint_path(s, k), width, axis=0, mode="nearest")))
    return out[0] + _TINY, out[1] + _TINY, out[2] + _TINY


def path_speed_limit(derivs: tuple[np.ndarray, np.ndarray, np.ndarray], limits: JointLimits, margin: float) -> np.ndarray:
    """(N,) largest constant path speed (mm/s) at each point, from :func:`path_derivatives`."""
    d1, d2, d3 = derivs
    v = limits.v_max / d1
    a = np.sqrt(margin * limits.a_max / d2)
    j = np.cbrt(margin * limits.j_max / d3)
    return np.min(np.minimum(np.minimum(v, a), j), axis=1)


def window_maxima(s: np.ndarray, values: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """(W, 6) per-window maxima of ``values`` (N, 6) given at ``s`` over windows ``edges`` (W + 1,)."""
    w = np.clip(np.searchsorted(edges, s, side="right") - 1, 0, len(edges) - 2)
    out = np.zeros((len(edges) - 1, values.shape[1]))
    np.maximum.at(out, w, values)
    return out


def tangential_limits(
    g1: np.ndarray, g2: np.ndarray, caps: np.ndarray, limits: JointLimits, margin: float,
    accel_mm_s2: float, jerk_mm_s3: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Per-window tangential acceleration (mm/s^2) and jerk (mm/s^3) limits of the law.

    Args:
        g1, g2: (W, 6) per-window max |q'| (rad/mm) and |q''| (rad/mm^2).
        caps: (W,) window speed caps, mm/s.
        margin: the curvature share m (see module docstring).
        accel_mm_s2, jerk_mm_s3: the job's tangential limits (upper bounds).
    """
    rest = 1.0 - margin
    a_tan = np.min(rest * limits.a_max / g1, axis=1)
    a_cross = np.min(0.5 * rest * limits.j_max / (3.0 * g2 * caps[:, None]), axis=1)
    j_tan = np.min(0.5 * rest * limits.j_max / g1, axis=1)
    return np.minimum(np.minimum(a_tan, a_cross), accel_mm_s2), np.minimum(j_tan, jerk_mm_s3)
