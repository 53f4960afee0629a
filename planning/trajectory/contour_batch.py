"""Draw every contour of a job and plan the move into it, on one or two cores.

Per contour, in tour order: the drawing (spline, IK, joint path), the move that brings the tool
to its entry (from home, or lifting off the previous contour's exit) and the contour's fitted
time law, whose limit check runs the stencils across the contour's start over the move's own
last samples (so that junction is checked as it will be streamed; the one at the contour's end
is left to the law's gentler end, see :mod:`.drawing`, and to the validator).
Each contour's IK is seeded with the joint state the arm leaves the previous contour in (its
last raw IK sample: the pose at the previous contour's last point), and its move starts there;
that is the only link between contours.

For ``workers`` = 2 the tour is cut in two halves of about equal work (:func:`work_mm`: a fixed
share per contour plus its length; a point count would leave the half with many small contours
far behind, as their moves and per-contour steps cost the most). A forked process
(``os.fork``) draws the second half while this one draws the first: it first finds its seed by
chaining single-pose IK through the end points of the first half's contours (cheap, and
normally the very joint state the first half ends in; done there, so that this process starts
drawing at once, and counted in the cut), then draws from it. The estimate is only an estimate
(a contour's limit fit may take one round or thirty), so the halves are not fixed: each process
claims a contour before drawing it, and one that has drawn its share takes over the later part
(by estimated work) of the other's unclaimed contours, seeded by the same chain from the last
state it knows (:class:`_Claims`, :func:`draw_claimed`). The whole job's check that comes
before any contour's (``precheck``: the reachability of every point) runs on the forked process
before its chain, while this one starts drawing; its error stops both and is the job's first.
What the forked process drew, or its planning error as itself, comes back pickled through a
pipe (a worker lost without a result, e.g. killed by the kernel, only means that the check is
run here and its contours are drawn here). Every contour's starting state is then checked
against the state the contour before it really ends in; from the first that differs the rest
is drawn again here, so the plan (or the first error, in tour order) is always the one a single
process makes. Forking is only done where it is safe and useful (:func:`planning.forked.second_core`);
otherwise, and for small jobs, the contours are drawn here, one after the other.
"""

from __future__ import annotations

import logging
import mmap
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from planning.errors import UnreachableError
from planning.forked import Forked, ForkedWorkerError, second_core
from planning.internal import where
from planning.trajectory.differences import STENCIL_PAD
from planning.trajectory.drawing import ContourDrawer
from planning.trajectory.limits_fit import fit_contour
from planning.trajectory.singularity import check_manipulability
from planning.trajectory.transitions import Transit, TransitPlanner

log = logging.getLogger(__name__)

CONTOUR_WORK_MM = 25.0
"""The fixed part of one contour's work (its move, IK calls and fits), in millimetres of drawing:
the trajectory stage's CPU time per contour fits 14 ms + 0.6 ms/mm of contour length (rms 5 ms;
392 contours of text, scattered rings, a logo and a spiral on jaka-zu7), i.e. about 25 mm."""
CHAIN_WORK_MM = 1.5
"""The work of one step of the second half's seed chain (:func:`exit_states`: one single-pose IK
per contour of the first half, about 0.8 ms of CPU), in the same millimetres."""
MIN_WORK_TO_SPLIT_MM = 200.0
"""Below this much work in the job (:func:`work_mm`, about 0.1 s of CPU), forking the second
half costs more than it saves."""


@dataclass(frozen=True)
class DrawnContour:
    """What the job keeps of one drawn contour (angles rad, times s).

    Attributes:
        q_entry, q_exit: (6,) joint state at the contour's first and last point (at rest).
        q: (M, 6) drawing samples every period from t = 0 (rest at the entry) to the exit.
        speed_mm_s: the highest window cap of the law, mm/s.
        speed_factor: nominal duration at the requested speed / actual duration (<= 1).
        raw, spline_raw: Table 4's raw motions (times, angles): IK of the contour's own points
            and of the Cartesian spline samples (:meth:`ContourDrawer.raw_motion`,
            :meth:`ContourDrawer.spline_motion`).
        move_in: the move from the previous contour's exit (or home) to ``q_entry``.
    """

    q_entry: np.ndarray
    q_exit: np.ndarray
    q: np.ndarray
    speed_mm_s: float
    speed_factor: float
    raw: tuple[np.ndarray, np.ndarray]
    spline_raw: tuple[np.ndarray, np.ndarray]
    move_in: Transit


@dataclass(frozen=True)
class JobPlanners:
    """The job's drawer and mover (one robot, plane, limits and parameters)."""

    drawer: ContourDrawer
    mover: TransitPlanner


def draw_one(planners: JobPlanners, points: np.ndarray, closed: bool, q_from: np.ndarray,
             xy_from: np.ndarray | None, label: str) -> DrawnContour:
    """One contour (``points`` (n, 2) mm in drawing order): spline, IK in the configuration of
    ``q_from`` (rad, the state the arm is in before it), joint path, the move from ``q_from``
    (lifting off plane point ``xy_from``, mm; None: from home) to its entry, and the fitted law,
    its stencils across the start run over the move's last samples.

    Raises:
        UnreachableError, TrajectoryError: as :meth:`ContourDrawer.prepare`, :func:`fit_contour`
            and :meth:`TransitPlanner.plan`.
        SingularityError: the move's or the drawing's samples come near a singularity
            (:func:`.singularity.check_manipulability`).
    """
    drawer = planners.drawer
    prepared = drawer.prepare(points, closed, q_from)
    move_in = planners.mover.plan(q_from, prepared.q_raw[0], xy_from, points[0])
    # the junction is checked on the move's own last samples (the move was fitted with rest
    # after it): the contour's start may then use the whole joint jerk
    lead_in = np.vstack([np.repeat(np.asarray(q_from, dtype=np.float64)[None], STENCIL_PAD, axis=0), move_in.q[:-1]])
    fitted = fit_contour(drawer, prepared, drawer.limits, drawer.params, label, lead_in=lead_in[-STENCIL_PAD:])
    check_manipulability(drawer.kin, drawer.plane, [
        (f"the move {'from home ' if xy_from is None else ''}into {label}", move_in.q), (label, fitted.sampled.q)])
    return DrawnContour(
        prepared.q_raw[0], exit_state(drawer, points, q_from, prepared.q_raw[-1], label), fitted.sampled.q,
        float(fitted.caps.max()), fitted.speed_factor,
        drawer.raw_motion(prepared, fitted.sampled), drawer.spline_motion(prepared, fitted.sampled), move_in,
    )


EXIT_TOL_RAD = 1e-9
"""How far (rad, any joint) the path IK's last sample may be from the single-pose IK of the same
point for the two to be one state (the path's unwrapping and shifts round differently)."""


def exit_state(drawer: ContourDrawer, points: np.ndarray, q_from: np.ndarray, q_end: np.ndarray,
               label: str) -> np.ndarray:
    """The state (rad) the arm leaves a contour (``points`` (n, 2) mm, drawing order) in, for the
    next contour's IK seed and move: the one step of the :func:`exit_states` chain from the state
    the contour was drawn from, ``q_from`` (rad; the single-pose IK of its last point, to the last
    bit what the chain finds), where that is the path's last sample ``q_end`` (rad) within
    :data:`EXIT_TOL_RAD`; else ``q_end`` (the path took another turn of a joint)."""
    single = exit_states(drawer, [points], q_from, [label])[0]
    return single if float(np.max(np.abs(single - q_end))) <= EXIT_TOL_RAD else np.asarray(q_end, dtype=np.float64)


def contour_label(contour: int) -> str:
    """How messages name the job's contour with index ``contour``."""
    return f"contour {contour}"


def draw_run(planners: JobPlanners, drawn: Sequence[np.ndarray], closed: Sequence[bool], contour_ids: Sequence[int],
             q_from: np.ndarray, xy_from: np.ndarray | None) -> list[DrawnContour]:
    """Contours one after the other from state ``q_from`` (rad) at plane point ``xy_from`` (mm;
    None: home), each starting where the previous one ends; ``contour_ids`` are their indices
    in the job (an unexpected error leaves tagged with the contour it happened on)."""
    out: list[DrawnContour] = []
    for pts, is_closed, ci in zip(drawn, closed, contour_ids):
        with where(contour=ci):
            out.append(draw_one(planners, pts, is_closed, q_from, xy_from, contour_label(ci)))
        q_from, xy_from = out[-1].q_exit, pts[-1]
    return out


def exit_states(drawer: ContourDrawer, drawn: Sequence[np.ndarray], q_seed: np.ndarray,
                labels: Sequence[str]) -> list[np.ndarray]:
    """The joint state the arm leaves each of ``drawn`` (named ``labels`` in messages) in, by
    single-pose IK at each contour's last point chained from ``q_seed`` (rad)."""
    q = np.asarray(q_seed, dtype=np.float64)
    states = []
    for pts, label in zip(drawn, labels):
        # one pose at a time: a batch of poses may round differently, and each step must be the
        # very one exit_state takes
        pose = drawer.plane.tool_poses(np.asarray(pts[-1:], dtype=np.float64), drawer.params.draw_height_mm)[0]
        res = drawer.kin.ik(pose, q)
        if res.first_failure() is not None:
            raise UnreachableError(0, pose[:3, 3], f"the last point of {label} has no IK solution")
        q = res.q[0]
        states.append(q)
    return states


class _Claims:
    """Which contours of the tour each of the two processes draws, in memory both share (one
    lock): process 0 (this one) from the start, process 1 (the forked one) from the cut, each
    claiming its next contour before drawing it. A process that runs out of contours takes the
    later part of the other's unclaimed ones, cut where their estimated work (:func:`work_mm`)
    halves; ``stop`` (the first contour that failed) ends every claim at or after it."""

    def __init__(self, work: np.ndarray, cut: int) -> None:
        import multiprocessing  # only for its lock (a semaphore that survives the fork)

        self._lock = multiprocessing.get_context("fork").Lock()
        self._memory = mmap.mmap(-1, 5 * 8)  # anonymous and shared with the forked child
        self._state = np.frombuffer(self._memory, dtype=np.int64)  # next_0, end_0, next_1, end_1, stop
        self._state[:] = (0, cut, cut, len(work), len(work))
        self._work_before = np.r_[0.0, np.cumsum(work)]

    def claim(self, side: int, index: int) -> bool:
        """Whether contour ``index`` is still process ``side``'s to draw (it is then claimed)."""
        with self._lock:
            state = self._state
            if index < state[2 * side + 1] and index < state[4]:
                state[2 * side] = index + 1
                return True
            return False

    def take_over(self, side: int) -> int | None:
        """For process ``side``, which has drawn its share: the later part of the other's
        unclaimed contours (at least one, leaving it at least one); the first index taken (it
        then draws up to the other's old end), or None when fewer than two are left."""
        with self._lock:
            state, other = self._state, 1 - side
            lo, hi = int(state[2 * other]), int(min(state[2 * other + 1], state[4]))
            if hi - lo < 2:
                return None
            half = 0.5 * (self._work_before[lo] + self._work_before[hi])
            first = int(np.clip(np.searchsorted(self._work_before, half), lo + 1, hi - 1))
            state[2 * other + 1] = first
            state[2 * side], state[2 * side + 1] = first, hi
            return first

    def stop(self, index: int) -> None:
        """Contour ``index`` failed: nothing at or after it is drawn any more."""
        with self._lock:
            self._state[4] = min(int(self._state[4]), index)


_Share = tuple[dict[int, tuple[np.ndarray, "DrawnContour"]], "tuple[int, Exception, np.ndarray | None] | None", int]
"""What one process drew: {tour index: (the state it started from, rad; the contour)}, the first
failure (tour index, error, the state that contour started from) if any, and how many times it
took over contours of the other."""


def draw_claimed(planners: JobPlanners, drawn: Sequence[np.ndarray], closed: Sequence[bool],
                 contour_ids: Sequence[int], claims: _Claims, side: int, first: int,
                 known: dict[int, np.ndarray]) -> _Share:
    """Process ``side``'s contours from tour index ``first`` on, each claimed before it is drawn,
    then those it takes over from the other; ``known``: {tour index: the joint state the arm is
    in before that contour, rad}, grown as contours are drawn; a contour without one starts from
    the :func:`exit_states` chain off the nearest earlier state known. Stops at the first
    failure (reported, not raised: the caller raises the first in tour order)."""
    out: dict[int, tuple[np.ndarray, DrawnContour]] = {}
    taken = 0
    index: int | None = first
    while index is not None:
        if not claims.claim(side, index):
            index = claims.take_over(side)
            taken += index is not None
            continue
        try:
            if index not in known:
                start = max(k for k in known if k < index)
                states = exit_states(planners.drawer, drawn[start:index], known[start],
                                     [contour_label(ci) for ci in contour_ids[start:index]])
                known.update(zip(range(start + 1, index + 1), states))
            with where(contour=contour_ids[index]):
                drawing = draw_one(planners, drawn[index], closed[index], known[index],
                                   None if index == 0 else drawn[index - 1][-1], contour_label(contour_ids[index]))
        except Exception as exc:  # noqa: BLE001 (reported in tour order by the caller)
            claims.stop(index)
            return out, (index, exc, known.get(index)), taken
        out[index] = (known[index], drawing)
        known[index + 1] = drawing.q_exit
        index += 1
    return out, None, taken


def _forked_share(planners: JobPlanners, drawn: Sequence[np.ndarray], closed: Sequence[bool],
                  contour_ids: Sequence[int], claims: _Claims, cut: int, q_home: np.ndarray,
                  precheck: Callable[[], None]) -> _Share:
    """The forked process's contours, after ``precheck()`` (its error is the job's first, at tour
    index -1: nothing is drawn any more): from the cut, seeded by the :func:`exit_states` chain
    through the contours before it from ``q_home`` (rad; the chain's states are kept for taking
    over contours of this process's share later)."""
    try:
        precheck()
    except Exception as exc:  # noqa: BLE001 (reported in tour order by the caller)
        claims.stop(-1)
        return {}, (-1, exc, None), 0
    known = {0: np.asarray(q_home, dtype=np.float64)}
    labels = [contour_label(ci) for ci in contour_ids[:cut]]
    known.update(zip(range(1, cut + 1), exit_states(planners.drawer, drawn[:cut], q_home, labels)))
    return draw_claimed(planners, drawn, closed, contour_ids, claims, 1, cut, known)


def work_mm(drawn: Sequence[np.ndarray]) -> np.ndarray:
    """(n,) estimated work of drawing each contour (points (m, 2) mm) and the move into it, mm:
    :data:`CONTOUR_WORK_MM` plus its polyline length."""
    return np.array([CONTOUR_WORK_MM + float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()) for p in drawn])


def split_index(work: Sequence[float], chain_mm: float = 0.0) -> int:
    """Cut k (1 .. n - 1) of a run of n >= 2 contours with ``work`` each: the one where this
    process's half ``work[:k]`` and the forked one's ``chain_mm`` x k (its seed chain) plus
    ``work[k:]`` differ least (by at most the largest single work plus ``chain_mm``)."""
    before = np.cumsum(work)[:-1]  # work of the first half for k = 1 .. n - 1
    k = np.arange(1, len(before) + 1)
    return int(np.argmin(np.abs(2.0 * before - np.sum(work) - chain_mm * k))) + 1


def draw_all(planners: JobPlanners, drawn: Sequence[np.ndarray], closed: Sequence[bool], contour_ids: Sequence[int],
             q_home: np.ndarray, workers: int, precheck: Callable[[], None] = lambda: None) -> list[DrawnContour]:
    """Every contour of the tour (``drawn`` in drawing order, the job's contours ``contour_ids``)
    and the move into it, from rest at ``q_home`` (rad), on ``workers`` (1 or 2) processes (see
    the module docstring), after ``precheck()`` (a check of the whole job whose error comes
    before any contour's: run first, or on the forked process while this one draws).

    Raises:
        UnreachableError, TrajectoryError: ``precheck``'s error, else the first contour that
            fails, in tour order.
    """
    work = work_mm(drawn)
    if workers < 2 or len(drawn) < 2 or work.sum() < MIN_WORK_TO_SPLIT_MM or not second_core():
        precheck()
        return draw_run(planners, drawn, closed, contour_ids, q_home, None)
    cut = split_index(work, CHAIN_WORK_MM)
    claims = _Claims(work, cut)
    forked = Forked(_forked_share, planners, list(drawn), list(closed), list(contour_ids), claims, cut, q_home, precheck)
    try:
        mine, my_failure, my_takes = draw_claimed(planners, drawn, closed, contour_ids, claims, 0, 0,
                                                  {0: np.asarray(q_home, dtype=np.float64)})
    except BaseException:
        forked.abandon()
        raise
    try:
        theirs, their_failure, their_takes = forked.result()
    except ForkedWorkerError as exc:
        # the worker died (e.g. killed by the kernel) or its error could not come back: what it
        # drew is lost, and the check below draws the rest here (raising that error as itself)
        log.warning("forked contour worker lost (%s); checking and drawing its contours here", exc)
        precheck()
        theirs, their_failure, their_takes = {}, None, 0
    log.debug("drew %d + %d contours on two processes (cut at %d; %d + %d take-overs)",
              len(mine), len(theirs), cut, my_takes, their_takes)
    failures = sorted((f for f in (my_failure, their_failure) if f is not None), key=lambda f: f[0])
    end = failures[0][0] if failures else len(drawn)
    parts = {**mine, **theirs}
    out: list[DrawnContour] = []
    for index in range(end + 1 if failures else end):
        start, drawing = (failures[0][2], None) if index == end else parts.get(index, (None, None))
        before = np.asarray(q_home, dtype=np.float64) if index == 0 else out[-1].q_exit
        if start is None or not np.array_equal(start, before):
            # drawn (or failed) from another state than the previous contour ends in: what one
            # process would have drawn from here on is drawn here
            log.info("contour %d was planned from another joint state than the arm is in before it; "
                     "planning the rest of the tour again here", index)
            return out + draw_run(planners, drawn[index:], closed[index:], contour_ids[index:], before,
                                  None if index == 0 else drawn[index - 1][-1])
        if drawing is not None:
            out.append(drawing)
    if failures:
        raise failures[0][1]
    return out
