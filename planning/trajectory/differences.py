"""Finite differences of sampled joint motion: the one definition planner and validator share.

Uniform samples (the servo stream): v_k = (q_{k+1} - q_k) / dt, a = second difference / dt^2,
j = third difference / dt^3 (``np.diff``): exactly what the arm is asked to do from one cycle to
the next. Samples at arbitrary increasing times (the Table 4 metric, :mod:`.joint_smoothing`):
divided differences of order k = 1, 2, 3 at the samples' own times, times k!, i.e. the k-th
derivative of the polynomial through k + 1 consecutive samples. On a uniform grid they equal the
uniform differences above exactly, so raw and smoothed motion can be measured with one estimator.
(Not ``np.gradient`` applied three times: its central differences skip every other sample, so the
alternation a pixel staircase produces, a sample-to-sample zig-zag, is cancelled rather than
measured, and its three passes span 7 samples: a smoothing filter, not a derivative of the data.)
"""

from __future__ import annotations

import numpy as np

STENCIL_PAD = 3
"""Samples a third difference reaches across either end of a piece of the stream (a contour or a
move): the limit checks of a piece pad it with that many samples of what comes before and after
(rest copies, or the neighbouring piece's own samples where they are known)."""


def uniform_differences(q: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Velocity (N-1, d), acceleration (N-2, d), jerk (N-3, d) of samples (N, d) every ``dt`` s."""
    q = np.asarray(q, dtype=np.float64)
    return tuple(np.diff(q, n=n, axis=0) / dt**n for n in (1, 2, 3))  # type: ignore[return-value]


def divided_differences(t: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Velocity (N-1, d), acceleration (N-2, d), jerk (N-3, d) of samples ``q`` (N, d) at strictly
    increasing times ``t`` (N,) s: k! x the k-th divided difference over samples i .. i + k."""
    t = np.asarray(t, dtype=np.float64)
    out = []
    d = np.asarray(q, dtype=np.float64)
    for k in (1, 2, 3):
        d = k * np.diff(d, axis=0) / (t[k:] - t[:-k])[:, None]
        out.append(d)
    return tuple(out)  # type: ignore[return-value]


def limit_ratios(q: np.ndarray, dt: float, v_max: np.ndarray, a_max: np.ndarray, j_max: np.ndarray) -> np.ndarray:
    """(3, d) max |v|/v_max, |a|/a_max, |j|/j_max per joint over uniform samples (0 if too few)."""
    out = np.zeros((3, np.asarray(q).shape[1]))
    for row, (d, lim) in enumerate(zip(uniform_differences(q, dt), (v_max, a_max, j_max))):
        if d.shape[0]:
            out[row] = np.abs(d).max(axis=0) / lim
    return out


def sample_ratios(q: np.ndarray, dt: float, v_max: np.ndarray, a_max: np.ndarray, j_max: np.ndarray) -> np.ndarray:
    """(N, 3) worst joint |v|/v_max, |a|/a_max, |j|/j_max of the difference starting at each of the
    uniform samples ``q`` (N, d) (0 where a difference of that order has no room)."""
    out = np.zeros((len(q), 3))
    for col, (d, lim) in enumerate(zip(uniform_differences(q, dt), (v_max, a_max, j_max))):
        if len(d):
            out[: len(d), col] = (np.abs(d) / lim).max(axis=1)
    return out
