"""Jerk-limited, time-optimal state-to-state segments with ruckig, evaluated with numpy.

Facts that shape this module (docs/library-notes.md, "ruckig"): intermediate waypoints need the cloud, so
paths are chains of state-to-state segments; ``at_time`` extrapolates past the end, so samples are
clamped to the duration; position limits are not enforced by ruckig (the validator checks them);
``DurationDiscretization.Discrete`` with ``delta_time = period`` makes every duration a whole
number of periods, so chained joint-space segments meet exactly on the sample grid (chains of
many short 1-DOF segments use continuous durations instead and only round the total, see
:mod:`.timing`; so do a move's legs and travel, see :mod:`.transitions`). Invalid input raises.

Evaluation does not call ``at_time`` per sample: each DOF's profile is 7 constant-jerk phases
whose start states ruckig exposes, so all samples are evaluated at once as cubic polynomials.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from ruckig import DurationDiscretization, InputParameter, Result, Ruckig, RuckigError
from ruckig import Trajectory as RuckigTrajectory

from planning.errors import TrajectoryError


@dataclass(frozen=True)
class Segment:
    """One state-to-state segment (all DOFs synchronised).

    Attributes:
        duration_s: whole number of periods, s.
        start: (dofs,) start position; ``end`` the target (units of the DOFs: mm or rad).
        phase_start: (dofs, P + 1) time at which each constant-jerk phase starts, s (last =
            duration); P = 7 for one ruckig profile.
        phase_state: (dofs, P + 1, 3) position, velocity, acceleration at each phase start.
        phase_jerk: (dofs, P) jerk of each phase.
    """

    duration_s: float
    start: np.ndarray
    end: np.ndarray
    phase_start: np.ndarray
    phase_state: np.ndarray
    phase_jerk: np.ndarray

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position, velocity, acceleration (each (N, dofs)) at times ``t`` (s, clamped to the span)."""
        t = np.clip(np.asarray(t, dtype=np.float64), 0.0, self.duration_s)
        dofs = self.phase_jerk.shape[0]
        idx = np.empty((len(t), dofs), dtype=np.intp)
        for d in range(dofs):  # a handful of DOFs; the samples are vectorised
            idx[:, d] = np.searchsorted(self.phase_start[d, 1:-1], t, side="right")
        cols = np.arange(dofs)[None, :]
        tau = t[:, None] - self.phase_start[cols, idx]
        p0, v0, a0 = (self.phase_state[cols, idx, k] for k in range(3))
        j = self.phase_jerk[cols, idx]
        pos = p0 + tau * (v0 + tau * (a0 / 2.0 + tau * j / 6.0))
        vel = v0 + tau * (a0 + tau * j / 2.0)
        acc = a0 + tau * j
        return pos, vel, acc


def concatenate(segments: tuple[Segment, ...] | list[Segment], starts: np.ndarray) -> Segment:
    """One piecewise-cubic table for consecutive segments starting at times ``starts`` (s)."""
    last = segments[-1]
    return Segment(
        float(starts[-1] + last.duration_s), segments[0].start, last.end,
        np.concatenate([seg.phase_start[:, :-1] + t0 for seg, t0 in zip(segments, starts)]
                       + [last.phase_start[:, -1:] + starts[-1]], axis=1),
        np.concatenate([seg.phase_state[:, :-1] for seg in segments] + [last.phase_state[:, -1:]], axis=1),
        np.concatenate([seg.phase_jerk for seg in segments], axis=1),
    )


@lru_cache(maxsize=16)
def _solver(dofs: int, period_s: float) -> tuple[Ruckig, InputParameter, RuckigTrajectory]:
    """Reusable ruckig objects per (dofs, period): building them costs more than a solve."""
    return Ruckig(dofs, period_s), InputParameter(dofs), RuckigTrajectory(dofs)


def _input_table(*inputs: np.ndarray | None) -> np.ndarray:
    """(9, dofs) float64 rows: start, end, v_max, a_max, j_max, then the start / end velocity
    and the start / end acceleration (None: 0) of :func:`plan_segment`, each flattened.

    Raises:
        TrajectoryError: the inputs do not all have the start's number of entries.
    """
    start = np.asarray(inputs[0], dtype=np.float64).ravel()
    rest = np.zeros(start.size)
    rows = [start, *inputs[1:5], *(rest if x is None else x for x in inputs[5:])]
    try:
        table = np.array(rows, dtype=np.float64)  # one conversion when every row is (dofs,)
    except ValueError:
        table = None
    if table is None or table.shape != (9, start.size):
        flat = [np.asarray(x, dtype=np.float64).ravel() for x in rows]
        if any(x.size != start.size for x in flat):
            raise TrajectoryError(f"segment inputs must all have {start.size} entries")
        table = np.array(flat)
    return table


def _solve(
    start: np.ndarray, end: np.ndarray, v_max: np.ndarray, a_max: np.ndarray, j_max: np.ndarray, period_s: float,
    start_velocity: np.ndarray | None, end_velocity: np.ndarray | None, start_acceleration: np.ndarray | None,
    end_acceleration: np.ndarray | None, discrete: bool, minimum_duration_s: float | None,
) -> tuple[np.ndarray, RuckigTrajectory]:
    """The checked input table (:func:`_input_table`) and ruckig's trajectory for the arguments of
    :func:`plan_segment` (the shared solver's: valid until its next solve).

    Raises:
        TrajectoryError: as :func:`plan_segment`.
    """
    values = _input_table(start, end, v_max, a_max, j_max, start_velocity, end_velocity, start_acceleration,
                          end_acceleration)
    if not np.isfinite(values).all():
        raise TrajectoryError("segment inputs must be finite")
    cur_p, tgt_p, v_lim, a_lim, j_lim, cur_v, tgt_v, cur_a, tgt_a = values.tolist()
    otg, inp, traj = _solver(values.shape[1], float(period_s))
    inp.current_position, inp.current_velocity, inp.current_acceleration = cur_p, cur_v, cur_a
    inp.target_position, inp.target_velocity, inp.target_acceleration = tgt_p, tgt_v, tgt_a
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = v_lim, a_lim, j_lim
    inp.duration_discretization = DurationDiscretization.Discrete if discrete else DurationDiscretization.Continuous
    inp.minimum_duration = minimum_duration_s
    try:
        result = otg.calculate(inp, traj)
    except RuckigError as exc:
        raise TrajectoryError(f"ruckig rejected the segment: {exc}") from exc
    except ValueError as exc:  # a result code the binding's enum lacks (e.g. -101, duration out of range)
        raise TrajectoryError(f"ruckig could not plan the segment: {exc}") from exc
    if result != Result.Working and result != Result.Finished:
        raise TrajectoryError(f"ruckig could not plan the segment: {result}")
    if any(p.brake.duration > 0 for p in traj.profiles[0]):
        raise TrajectoryError("segment starts outside the limits (ruckig needed a brake phase)")
    return values, traj


def segment_duration(
    start: np.ndarray, end: np.ndarray, v_max: np.ndarray, a_max: np.ndarray, j_max: np.ndarray, period_s: float,
    start_velocity: np.ndarray | None = None, end_velocity: np.ndarray | None = None,
    start_acceleration: np.ndarray | None = None, end_acceleration: np.ndarray | None = None,
    discrete: bool = True,
) -> float:
    """The duration (s) of :func:`plan_segment` with the same arguments, without its phase tables
    (reading them from ruckig costs about three times the solve): for ranking candidates.

    Raises:
        TrajectoryError: as :func:`plan_segment`.
    """
    return float(_solve(start, end, v_max, a_max, j_max, period_s, start_velocity, end_velocity,
                        start_acceleration, end_acceleration, discrete, None)[1].duration)


def plan_segment(
    start: np.ndarray,
    end: np.ndarray,
    v_max: np.ndarray,
    a_max: np.ndarray,
    j_max: np.ndarray,
    period_s: float,
    start_velocity: np.ndarray | None = None,
    end_velocity: np.ndarray | None = None,
    start_acceleration: np.ndarray | None = None,
    end_acceleration: np.ndarray | None = None,
    discrete: bool = True,
    minimum_duration_s: float | None = None,
) -> Segment:
    """Time-optimal jerk-limited segment from state ``start`` to state ``end``.

    Args:
        start, end: (dofs,) positions (mm or rad).
        v_max, a_max, j_max: (dofs,) limits, > 0 (same units per s, s^2, s^3).
        period_s: with ``discrete`` the duration is rounded up to a whole number of these, s.
        start_velocity, end_velocity: (dofs,) pass-through velocities (default rest); must be
            within ``v_max``.
        start_acceleration, end_acceleration: (dofs,) boundary accelerations (default 0).
        discrete: round the duration up to whole periods (``DurationDiscretization.Discrete``);
            False keeps the time-optimal duration (segments chained inside a 1-DOF law, a
            move's legs and travel).
        minimum_duration_s: lower bound on the duration (ruckig ``minimum_duration``), s.

    Raises:
        TrajectoryError: on malformed input (sizes, non-finite values) or a ruckig failure.
    """
    values, traj = _solve(start, end, v_max, a_max, j_max, period_s, start_velocity, end_velocity,
                          start_acceleration, end_acceleration, discrete, minimum_duration_s)
    dofs = values.shape[1]
    profiles = traj.profiles[0]
    # per DOF: the P phase durations and jerks, then position, velocity, acceleration at the P + 1 phase starts
    timing = np.array([p.t + p.j for p in profiles], dtype=np.float64)
    phases = timing.shape[1] // 2
    states = np.array([p.p + p.v + p.a for p in profiles], dtype=np.float64).reshape(dofs, 3, phases + 1)
    phase_start = np.zeros((dofs, phases + 1))
    np.cumsum(timing[:, :phases], axis=1, out=phase_start[:, 1:])
    return Segment(float(traj.duration), values[0], values[1], phase_start, states.transpose(0, 2, 1).copy(),
                   timing[:, phases:].copy())
