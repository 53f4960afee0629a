"""Finite differences of sampled joint motion: the one definition planner and validator share.

Uniform samples (the servo stream): v_k = (q_{k+1} - q_k) / dt, a = second difference / dt^2,
j = third difference / dt^3 (``np.diff``): exactly what the arm is asked to do from one cycle to
the next. Non-uniform samples (raw IK samples at their own times): ``np.gradient`` with the
sample times as coordinates (second-order central differences, one-sided at the ends), applied
three times in a row.
"""

from __future__ import annotations

import numpy as np


def uniform_differences(q: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Velocity (N-1, d), acceleration (N-2, d), jerk (N-3, d) of samples (N, d) every ``dt`` s."""
    q = np.asarray(q, dtype=np.float64)
    return tuple(np.diff(q, n=n, axis=0) / dt**n for n in (1, 2, 3))  # type: ignore[return-value]


def nonuniform_derivatives(t: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Velocity, acceleration, jerk (each (N, d)) of samples ``q`` (N, d) at increasing times ``t`` (s)."""
    v = np.gradient(q, t, axis=0)
    a = np.gradient(v, t, axis=0)
    return v, a, np.gradient(a, t, axis=0)


def limit_ratios(q: np.ndarray, dt: float, v_max: np.ndarray, a_max: np.ndarray, j_max: np.ndarray) -> np.ndarray:
    """(3, d) max |v|/v_max, |a|/a_max, |j|/j_max per joint over uniform samples (0 if too few)."""
    out = np.zeros((3, np.asarray(q).shape[1]))
    for row, (d, lim) in enumerate(zip(uniform_differences(q, dt), (v_max, a_max, j_max))):
        if d.shape[0]:
            out[row] = np.abs(d).max(axis=0) / lim
    return out
