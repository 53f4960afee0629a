"""Live speed override: a validated trajectory replayed slower, q(s(t)) with ds/dt = r, 0.1 <= r <= 1.

The stream process pulls its setpoints from a :class:`TimeScaler` (an iterator over rows, rad).
At rate r = 1 it yields the validated samples themselves, unchanged. Between samples the
trajectory is the interpolating uniform cubic B-spline through them (C2: continuous velocity and
acceleration; its control points come from the exact B-spline prefilter, the two-sided geometric
filter with pole sqrt(3) - 2, truncated where the pole's powers drop below 1e-9, the ends held at
rest as the plan starts and ends at rest).

Slowing by a constant rate r scales velocity, acceleration and jerk by r, r^2, r^3. The change of
r itself adds terms (q' dr/dt to the acceleration, 3 q'' r dr/dt + q' d2r/dt2 to the jerk), so a
change is a quintic smoothstep of r (zero dr/dt and d2r/dt2 at both ends: jerk-limited), and it
is only started once the whole ramp, simulated from the setpoints already sent, keeps every
finite-difference velocity, acceleration and jerk within the limits. A ramp that fails is tried
again twice and four times as long (one length per cycle, so no call takes long); if every length
fails (the arm is using its limits right now) the change waits ``retry_s`` and is tried again. A change asked for during a ramp starts
when the ramp ends. Positions (s, in sample indices) and the rate are readable from any thread
for progress; :meth:`request` may be called from any thread.
"""

from __future__ import annotations

import logging
import math
from collections import deque

import numpy as np

from drivers.limits import ArmLimits

log = logging.getLogger(__name__)

#: Slowest and fastest speed fraction an override may ask for.
MIN_SPEED = 0.1
MAX_SPEED = 1.0
#: Pole of the cubic B-spline prefilter, and the taps kept on each side (|pole|^16 < 1e-9).
_POLE = math.sqrt(3.0) - 2.0
_TAPS = 16
#: Shortest ramp, and the ramp time per unit of speed change, s.
_RAMP_MIN_S = 0.4
_RAMP_PER_UNIT_S = 1.5
#: Ramp lengths tried, as multiples of the first.
_RAMP_STRETCH = (1.0, 2.0, 4.0)


def control_points(samples: np.ndarray) -> np.ndarray:
    """Control points (N + 2, d) of the uniform cubic B-spline through ``samples`` (N, d) at
    integer positions; row k is the point of position k - 1. Beyond the ends the samples are held
    (at rest)."""
    pad = _TAPS + 1
    q = np.concatenate([np.repeat(samples[:1], pad, axis=0), samples, np.repeat(samples[-1:], pad, axis=0)])
    taps = math.sqrt(3.0) * _POLE ** np.abs(np.arange(-_TAPS, _TAPS + 1))
    n = len(samples) + 2
    first = pad - 1 - _TAPS  # padded index of the window of position -1
    c = np.zeros((n, samples.shape[1]))
    for k, h in enumerate(taps):
        c += h * q[first + k: first + k + n]
    return c


def evaluate(c: np.ndarray, s: np.ndarray) -> np.ndarray:
    """The B-spline of control points ``c`` (from :func:`control_points`) at positions ``s`` (M,)."""
    s = np.asarray(s, dtype=float)
    i = np.clip(np.floor(s).astype(int), 0, len(c) - 3)
    u = (s - i)[:, None]
    b = ((1 - u) ** 3, 3 * u**3 - 6 * u**2 + 4, -3 * u**3 + 3 * u**2 + 3 * u + 1, u**3)
    return sum(bk * c[np.minimum(i + k, len(c) - 1)] for k, bk in enumerate(b)) / 6.0


def smoothstep(u: np.ndarray) -> np.ndarray:
    """Quintic 0 -> 1 on u in [0, 1] with zero first and second derivatives at both ends."""
    u = np.clip(u, 0.0, 1.0)
    return u**3 * (10 - 15 * u + 6 * u**2)


class TimeScaler:
    """Setpoints of ``samples`` (N, d) rad, one per call of :func:`next`, at the requested speed.

    :param samples: the validated trajectory, one row per period.
    :param limits: velocity (the servo cap), acceleration and jerk limits every ramp must respect.
    :param period_s: the period, s.
    :param retry_s: wait before trying a change again that no ramp length allowed, s.
    """

    def __init__(self, samples: np.ndarray, limits: ArmLimits, period_s: float, retry_s: float = 0.2) -> None:
        self._q = np.asarray(samples, dtype=float)
        self._c = control_points(self._q)
        self._end = float(len(self._q) - 1)
        self._limits = np.stack([limits.v_max * period_s,
                                 limits.a_max * period_s**2,
                                 limits.j_max * period_s**3])
        self._period = period_s
        self._retry = max(1, round(retry_s / period_s))
        self._s = -1.0  # position of the last setpoint given (none yet)
        self._rate = 1.0
        self._target = 1.0
        self._ramp: np.ndarray | None = None  # (rate, position) of the ramp's remaining cycles
        self._wait = 0
        self._attempt = 0
        self._history: deque[np.ndarray] = deque(maxlen=3)
        self.ramps = 0

    @property
    def position(self) -> float:
        """Plan position (sample index, fractional) of the last setpoint given; -1 before any."""
        return self._s

    @property
    def rate(self) -> float:
        """Current speed fraction r."""
        return self._rate

    @property
    def target(self) -> float:
        """The speed fraction asked for."""
        return self._target

    def request(self, fraction: float) -> float:
        """Ask for speed ``fraction`` (clamped to [MIN_SPEED, MAX_SPEED]); returns what was set."""
        value = min(MAX_SPEED, max(MIN_SPEED, float(fraction)))
        self._target = value
        return value

    def __iter__(self) -> TimeScaler:
        return self

    def __next__(self) -> np.ndarray:
        if self._s >= self._end:
            raise StopIteration
        if self._s < 0:  # the plan starts at rest: a speed asked for before it starts needs no ramp
            self._s, self._rate = 0.0, self._target
            return self._give(self._q[0])
        if self._ramp is None and self._target != self._rate:
            self._plan_ramp()
        if self._ramp is not None:
            (rate, s), self._ramp = self._ramp[0], (self._ramp[1:] if len(self._ramp) > 1 else None)
            self._rate, s = float(rate), min(self._end, float(s))
        else:
            s = min(self._end, self._s + self._rate)
        self._s = s
        i = math.floor(s)
        if s == i:
            return self._give(self._q[i])
        u = s - i
        c = self._c
        row = ((1 - u) ** 3 * c[i] + (3 * u**3 - 6 * u**2 + 4) * c[i + 1]
               + (-3 * u**3 + 3 * u**2 + 3 * u + 1) * c[i + 2] + u**3 * c[i + 3]) / 6.0
        return self._give(row)

    def _give(self, row: np.ndarray) -> np.ndarray:
        self._history.append(row)
        return row

    def _plan_ramp(self) -> None:
        """Try one ramp length toward the target (one per cycle, so that a call stays short)."""
        if self._wait > 0:
            self._wait -= 1
            return
        start, goal = self._rate, self._target
        base = max(_RAMP_MIN_S, _RAMP_PER_UNIT_S * abs(goal - start))
        cycles = max(2, round(base * _RAMP_STRETCH[self._attempt] / self._period))
        u = np.arange(1, cycles + 1) / cycles
        rates = start + (goal - start) * smoothstep(u)
        if goal == MAX_SPEED:
            # end on a sample: at full speed again the plan's own samples are sent, never the
            # spline between them (it overshoots the samples' jerk slightly at the plan's jerk
            # steps); a smooth dip of the rate (zero rate of change at both ends) takes off the
            # fraction of a sample the ramp would end past one
            end = self._s + rates.sum()
            bump = u**2 * (1 - u) ** 2
            rates = rates + (math.floor(end) - end) * bump / bump.sum()
        positions = self._s + np.cumsum(rates)
        if goal == MAX_SPEED:
            positions[-1] = round(positions[-1])
        if self._allowed(positions):
            self._ramp, self._attempt = np.column_stack([rates, positions]), 0
            self.ramps += 1
            log.info("speed %.0f%% -> %.0f%% over %.2f s", 100 * start, 100 * goal, cycles * self._period)
            return
        self._attempt = (self._attempt + 1) % len(_RAMP_STRETCH)
        if self._attempt == 0:
            log.info("speed change to %.0f%% waits: the arm is near its limits", 100 * goal)
            self._wait = self._retry

    def _allowed(self, positions: np.ndarray) -> bool:
        """The ramp through ``positions`` (one per cycle), then 3 cycles at its last rate, from
        here, keeps every finite difference of the setpoints within the limits."""
        last_rate = positions[-1] - (positions[-2] if len(positions) > 1 else self._s)
        s = np.minimum(self._end, np.concatenate([positions, positions[-1] + last_rate * np.arange(1, 4)]))
        q = np.concatenate([np.array(self._history), evaluate(self._c, s)])
        for order, bound in enumerate(self._limits, start=1):
            d = np.diff(q, n=order, axis=0)
            if len(d) and np.any(np.abs(d) > bound):
                return False
        return True
