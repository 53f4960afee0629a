"""Curves to polylines within a chord tolerance, with the point count known before evaluation.

Each curve is sampled uniformly in its parameter t in [0, 1] with ``n`` chords. For a curve
P(t) with |P''(t)| <= M on the chord's interval of length h = 1/n, the chord stays within
M h^2 / 8 of the curve, so ``n = ceil(sqrt(M / (8 tol)))`` chords keep every chord within
``tol`` of it (Wang's bound for Béziers):

- cubic Bézier: M = 6 max(|P0 - 2 P1 + P2|, |P1 - 2 P2 + P3|);
- quadratic Bézier: M = 2 |P0 - 2 P1 + P2|;
- elliptic arc c + u cos(a0 + s t) + v sin(a0 + s t) (sweep s rad): M <= (|u| + |v|) s^2, and
  for an axis-aligned ellipse of radii rx, ry, M <= max(rx, ry) s^2.

The counts are computed first (:func:`cubic_steps`, ...) so that a drawing whose curves would
need more points than allowed is refused before any point is made.
"""

from __future__ import annotations

import math

import numpy as np


def _norm(v: np.ndarray) -> float:
    """Euclidean norm; inf (not an overflow warning) for vectors too long for float64."""
    with np.errstate(over="ignore", invalid="ignore"):
        return float(np.hypot(v[0], v[1]))


def _steps(m: float, tol: float) -> float:
    """Chords needed for a second-derivative bound ``m`` and tolerance ``tol`` (a float: it may be
    huge or NaN for hostile input; the caller checks it against its budget before int())."""
    if not math.isfinite(m):
        return math.inf
    return max(1.0, math.ceil(math.sqrt(max(m, 0.0) / (8.0 * tol))))


def cubic_steps(control: np.ndarray, tol: float) -> float:
    """Chords for the cubic Bézier with (4, 2) control points, tolerance ``tol`` (same unit)."""
    p = control
    with np.errstate(over="ignore", invalid="ignore"):
        m = 6.0 * max(_norm(p[0] - 2 * p[1] + p[2]), _norm(p[1] - 2 * p[2] + p[3]))
    return _steps(m, tol)


def quadratic_steps(control: np.ndarray, tol: float) -> float:
    """Chords for the quadratic Bézier with (3, 2) control points, tolerance ``tol``."""
    p = control
    with np.errstate(over="ignore", invalid="ignore"):
        return _steps(2.0 * _norm(p[0] - 2 * p[1] + p[2]), tol)


def arc_steps(radius: float, sweep_rad: float, tol: float) -> float:
    """Chords for an elliptic arc of largest radius ``radius`` sweeping ``sweep_rad``."""
    return _steps(abs(radius) * sweep_rad * sweep_rad, tol)


def bezier_points(control: np.ndarray, n: int) -> np.ndarray:
    """(n + 1, 2) points of the Bézier with (k, 2) control points at t = 0, 1/n, ..., 1
    (Bernstein form; the end points are the first and last control points exactly)."""
    t = np.linspace(0.0, 1.0, n + 1)[:, None]
    degree = len(control) - 1
    out = np.zeros((n + 1, control.shape[1]))
    for i, p in enumerate(control):
        out += math.comb(degree, i) * t**i * (1.0 - t) ** (degree - i) * p
    out[0], out[-1] = control[0], control[-1]
    return out
