"""The drawing time law: arc length s(t) along one contour, rest to rest, jerk-limited.

1-DOF ruckig profiles in arc length under the contour's tangential limits (speed, acceleration,
jerk along the path).

- Without a speed cap: one rest-to-rest segment from s = 0 to s = L, its duration rounded up
  to whole periods (``DurationDiscretization.Discrete``).
- With caps (:mod:`.speed_limits`, :mod:`.limits_fit`): the contour is cut into windows of
  arc length, each with its own cruise cap (the lowest speed the joint limits allow inside it,
  rounded down to a geometric ladder so that neighbours with similar caps merge). Window
  boundaries are passed at the lower cap of the two windows they separate; a forward and a
  backward pass lower those boundary speeds until each window can link them within its length
  under the acceleration and jerk limits. Each window is one time-optimal state-to-state ruckig
  segment (max velocity = its cap, so the law never exceeds the cap inside it; ruckig waypoints
  are not available offline). The segments keep their continuous time-optimal durations; only
  the last one is stretched (ruckig ``minimum_duration``) so the whole law lasts a whole number
  of periods and ends at rest exactly at s = L on the sample grid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from planning.trajectory.profiles import Segment, concatenate, plan_segment

_REACH_SLACK = 1e-3
"""Relative back-off of the reachable speed change (see :func:`reachable_speed`)."""
CAP_LADDER = 1.05
"""Window caps are rounded down to powers of this ratio (times the cruise speed)."""


@dataclass(frozen=True)
class TimeLaw:
    """s(t) for one contour: chained 1-DOF segments.

    Attributes:
        length_mm: L, mm.
        speed_mm_s: the cruise speed (largest cap), mm/s.
        segments: consecutive 1-DOF ruckig segments (positions in mm), first from rest at 0,
            last to rest at L.
        starts: (k,) start time of each segment, s.
    """

    length_mm: float
    speed_mm_s: float
    segments: tuple[Segment, ...]
    starts: np.ndarray
    _table: Segment = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_table", concatenate(self.segments, self.starts))

    @property
    def duration_s(self) -> float:
        """Whole number of periods, s."""
        return self._table.duration_s

    def state(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """s (mm), sdot (mm/s), sddot (mm/s^2), each (N,), at times ``t`` (s, clamped)."""
        pos, vel, acc = self._table.evaluate(np.asarray(t, dtype=np.float64))
        return pos[:, 0], vel[:, 0], acc[:, 0]

    def arc_length(self, t: np.ndarray) -> np.ndarray:
        """s (mm) at times ``t`` (s, clamped to [0, duration])."""
        return self.state(t)[0]

    def times_at(self, s: np.ndarray, period_s: float) -> np.ndarray:
        """Times (s) at which the law reaches the arc lengths ``s`` (mm, non-decreasing).

        Inverts the non-decreasing s(t) on a grid of a tenth of a period; linear interpolation
        there is exact while cruising and within ~1e-6 s elsewhere.
        """
        grid = np.linspace(0.0, self.duration_s, int(round(self.duration_s / period_s)) * 10 + 1)
        return np.interp(s, np.maximum.accumulate(self.arc_length(grid)), grid)


def reachable_speed(v_from: float, distance: float, a: float, j: float, cap: float) -> float:
    """Highest speed <= cap reachable from ``v_from`` (mm/s) within ``distance`` (mm), starting and
    ending at zero acceleration, under acceleration ``a`` and jerk ``j`` (closed form).

    Without a constant-acceleration phase (dv <= a^2 / j) the change takes 2 sqrt(dv / j) and
    covers (2 v0 + dv) sqrt(dv / j): a depressed cubic in x = sqrt(dv) (Cardano, one real root).
    Otherwise it takes dv / a + a / j and covers (v0 + dv / 2)(dv / a + a / j): a quadratic in dv.
    The change is backed off by ``_REACH_SLACK`` so that ruckig, asked for exactly this state,
    is never pushed past the feasibility boundary by rounding (it would then overshoot).
    """
    p_, q_ = 2.0 * v_from, -distance * math.sqrt(j)
    root = math.sqrt(q_ * q_ / 4.0 + p_**3 / 27.0)
    x = np.cbrt(-q_ / 2.0 + root) + np.cbrt(-q_ / 2.0 - root)
    dv = float(x * x)
    if dv > a * a / j:
        qa, qb, qc = 1.0 / (2.0 * a), v_from / a + a / (2.0 * j), v_from * a / j - distance
        dv = (-qb + math.sqrt(qb * qb - 4.0 * qa * qc)) / (2.0 * qa)
    return min(cap, v_from + dv * (1.0 - _REACH_SLACK))


def window_caps(s: np.ndarray, v_limit: np.ndarray, length_mm: float, window_mm: float, speed: float) -> tuple[np.ndarray, np.ndarray]:
    """Window edges (W + 1,) mm and caps (W,) mm/s from a speed-limit curve given at ``s``.

    Each cap is min(speed, lowest ``v_limit`` at the samples inside or on the window), rounded
    down to the ladder ``speed / CAP_LADDER^k``; neighbouring windows with equal caps merge.
    """
    edges = np.linspace(0.0, length_mm, max(int(np.ceil(length_mm / window_mm)), 1) + 1)
    w = np.clip(np.searchsorted(edges, s, side="right") - 1, 0, len(edges) - 2)
    caps = np.full(len(edges) - 1, speed)
    np.minimum.at(caps, w, v_limit)
    on_edge = np.isin(s, edges[1:-1])  # a sample on an edge limits both windows
    np.minimum.at(caps, w[on_edge] - 1, v_limit[on_edge])
    rungs = np.ceil(np.log(speed / np.maximum(caps, 1e-9)) / np.log(CAP_LADDER) - 1e-12)
    caps = speed / CAP_LADDER ** np.maximum(rungs, 0)
    keep = np.r_[True, caps[1:] != caps[:-1]]
    return np.r_[edges[:-1][keep], edges[-1]], caps[keep]


def capped_law(
    edges: np.ndarray, caps: np.ndarray, accel_mm_s2: np.ndarray, jerk_mm_s3: np.ndarray, period_s: float
) -> TimeLaw:
    """Rest-to-rest law over windows ``edges`` (W + 1,) mm with cruise caps ``caps`` (W,) mm/s and
    per-window tangential limits ``accel_mm_s2``, ``jerk_mm_s3`` (W,)."""
    n = len(caps)
    acc = np.broadcast_to(np.asarray(accel_mm_s2, dtype=np.float64), (n,))
    jrk = np.broadcast_to(np.asarray(jerk_mm_s3, dtype=np.float64), (n,))
    vel = np.r_[0.0, np.minimum(caps[:-1], caps[1:]), 0.0]
    gaps = np.diff(edges)
    for i in range(1, n + 1):  # forward: what can be reached from the previous boundary
        vel[i] = min(vel[i], reachable_speed(vel[i - 1], gaps[i - 1], acc[i - 1], jrk[i - 1], caps[i - 1]))
    for i in range(n - 1, -1, -1):  # backward: what can still slow down in time
        vel[i] = min(vel[i], reachable_speed(vel[i + 1], gaps[i], acc[i], jrk[i], caps[i]))
    segments: list[Segment] = []
    for i in range(n):
        key = (float(edges[i]), float(edges[i + 1]), float(caps[i]), float(acc[i]), float(jrk[i]),
               float(vel[i]), float(vel[i + 1]), float(period_s))
        seg = _window(*key)
        if i == n - 1:  # stretch the last window so the law ends on the sample grid
            elapsed = sum(x.duration_s for x in segments)
            whole = math.ceil((elapsed + seg.duration_s) / period_s - 1e-9) * period_s
            if whole - elapsed - seg.duration_s > 1e-12:
                seg = _window(*key, whole - elapsed)
        segments.append(seg)
    starts = np.r_[0.0, np.cumsum([seg.duration_s for seg in segments])[:-1]]
    return TimeLaw(float(edges[-1]), float(caps.max()), tuple(segments), starts)


@lru_cache(maxsize=1 << 16)
def _window(s0: float, s1: float, cap: float, accel: float, jerk: float, v0: float, v1: float,
            period_s: float, minimum_s: float | None = None) -> Segment:
    """One window's 1-DOF segment (memoised: slowing one window down leaves the others'
    boundary states, and so their segments, unchanged)."""
    one = np.ones(1)
    return plan_segment(s0 * one, s1 * one, cap * one, accel * one, jerk * one, period_s,
                        v0 * one, v1 * one, discrete=False, minimum_duration_s=minimum_s)


def clear_window_memo() -> None:
    """Empty the memo of window segments (see :func:`planning.trajectory.clear_memo`)."""
    _window.cache_clear()


def rest_to_rest_law(
    length_mm: float, speed_mm_s: float, accel_mm_s2: float, jerk_mm_s3: float, period_s: float
) -> TimeLaw:
    """Time-optimal jerk-limited law over ``length_mm`` (> 0), no caps, whole periods."""
    one = np.ones(1)
    seg = plan_segment(0.0 * one, length_mm * one, speed_mm_s * one, accel_mm_s2 * one, jerk_mm_s3 * one, period_s)
    return TimeLaw(float(length_mm), float(speed_mm_s), (seg,), np.zeros(1))


def nominal_duration_s(length_mm: float, speed_mm_s: float, accel_mm_s2: float, jerk_mm_s3: float,
                       period_s: float) -> float:
    """Rest-to-rest time (s, whole periods) over ``length_mm`` at ``speed_mm_s`` under tangential
    limits that may be ``math.inf`` (none): :func:`rest_to_rest_law`'s duration when both are
    finite, else the cruise time length / speed (a lower bound of any law under those limits)."""
    if math.isfinite(accel_mm_s2) and math.isfinite(jerk_mm_s3):
        return rest_to_rest_law(length_mm, speed_mm_s, accel_mm_s2, jerk_mm_s3, period_s).duration_s
    return max(math.ceil(length_mm / speed_mm_s / period_s - 1e-9), 1) * period_s


def sample_times(duration_s: float, period_s: float) -> np.ndarray:
    """t_k = k * period for k = 0..n, n = duration / period (a whole number), s."""
    return np.arange(int(round(duration_s / period_s)) + 1) * period_s
