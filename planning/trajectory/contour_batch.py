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
drawing at once, and counted in the cut), then draws from it; its seed and result, or its
planning error as itself, comes back pickled through a pipe. If the first half does end in
another state, the second half is drawn again here from that state, so the plan is always the
one a single process makes. Forking is only done where it is safe: ``os.fork`` exists and this
process runs a single thread (a fork copies locks held by other threads); otherwise, and for
small jobs, the contours are drawn here, one after the other.
"""

from __future__ import annotations

import ctypes
import logging
import os
import pickle
import signal
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

import numpy as np

from planning.errors import UnreachableError
from planning.internal import where
from planning.trajectory.differences import STENCIL_PAD
from planning.trajectory.drawing import ContourDrawer
from planning.trajectory.limits_fit import fit_contour
from planning.trajectory.transitions import Transit, TransitPlanner

log = logging.getLogger(__name__)

CONTOUR_WORK_MM = 25.0
"""The fixed part of one contour's work (its move, IK calls and fits), in millimetres of drawing:
the trajectory stage's CPU time per contour fits 14 ms + 0.6 ms/mm of contour length (rms 5 ms;
392 contours of text, scattered rings, a logo and a spiral on jaka-zu7), i.e. about 25 mm."""
CHAIN_WORK_MM = 1.5
"""The work of one step of the second half's seed chain (:func:`exit_seed`: one single-pose IK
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
    """
    drawer = planners.drawer
    prepared = drawer.prepare(points, closed, q_from)
    move_in = planners.mover.plan(q_from, prepared.q_raw[0], xy_from, points[0])
    # the junction is checked on the move's own last samples (the move was fitted with rest
    # after it): the contour's start may then use the whole joint jerk
    lead_in = np.vstack([np.repeat(np.asarray(q_from, dtype=np.float64)[None], STENCIL_PAD, axis=0), move_in.q[:-1]])
    fitted = fit_contour(drawer, prepared, drawer.limits, drawer.params, label, lead_in=lead_in[-STENCIL_PAD:])
    return DrawnContour(
        prepared.q_raw[0], prepared.q_raw[-1], fitted.sampled.q, float(fitted.caps.max()), fitted.speed_factor,
        drawer.raw_motion(prepared, fitted.sampled), drawer.spline_motion(prepared, fitted.sampled), move_in,
    )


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


def exit_seed(drawer: ContourDrawer, drawn: Sequence[np.ndarray], q_seed: np.ndarray, contour_ids: Sequence[int]) -> np.ndarray:
    """The joint state the arm leaves the last of ``drawn`` (the job's contours ``contour_ids``)
    in, by single-pose IK at each contour's last point chained from ``q_seed`` (rad)."""
    ends = np.array([pts[-1] for pts in drawn], dtype=np.float64)
    poses = drawer.plane.tool_poses(ends, drawer.params.draw_height_mm)
    q = np.asarray(q_seed, dtype=np.float64)
    for pose, ci in zip(poses, contour_ids):
        res = drawer.kin.ik(pose, q)
        if res.first_failure() is not None:
            raise UnreachableError(0, pose[:3, 3], f"the last point of {contour_label(ci)} has no IK solution")
        q = res.q[0]
    return q


def seeded_run(planners: JobPlanners, first: Sequence[np.ndarray], first_ids: Sequence[int], q_home: np.ndarray,
               drawn: Sequence[np.ndarray], closed: Sequence[bool], contour_ids: Sequence[int]) -> tuple[np.ndarray, list[DrawnContour]]:
    """The second half of a split tour: its seed (rad) by :func:`exit_seed` through the ``first``
    half's contours (the job's ``first_ids``) from ``q_home``, and :func:`draw_run` of ``drawn``
    from it, lifting off the first half's last point."""
    seed = exit_seed(planners.drawer, first, q_home, first_ids)
    return seed, draw_run(planners, drawn, closed, contour_ids, seed, first[-1][-1])


def can_fork() -> bool:
    """Whether a forked worker is safe here: ``os.fork`` exists and this process runs a single
    thread (a fork copies locks other threads may hold)."""
    return hasattr(os, "fork") and threading.active_count() == 1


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


class ForkedWorkerError(RuntimeError):
    """The forked worker failed in a way that is not a planning error (it died, or raised
    something that cannot cross the process boundary)."""


T = TypeVar("T")
_PR_SET_PDEATHSIG = 1


def _die_with_parent() -> None:
    """Ask Linux to kill this (forked) process when its parent dies, e.g. when the daemon
    terminates a planner whose job was cancelled; elsewhere the child simply finishes first."""
    try:
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
    except (OSError, AttributeError):
        log.debug("no prctl here: a forked contour worker outlives a killed parent until it finishes")


class _Forked(Generic[T]):
    """One forked child computing ``fn(*args)``; the pickled result (or exception) comes back
    through a pipe. ``os.fork`` itself, not ``multiprocessing``: the daemon's planner runs in a
    daemonic process, which multiprocessing does not let have children."""

    def __init__(self, fn: Callable[..., T], *args: Any) -> None:
        self._read, write = os.pipe()
        self.pid = os.fork()
        if self.pid == 0:  # the child: compute, send, leave without running the parent's exit code
            os.close(self._read)
            try:
                _die_with_parent()
                try:
                    payload = pickle.dumps((True, fn(*args)))
                except BaseException as exc:  # noqa: BLE001 (everything goes back to the parent)
                    try:
                        payload = pickle.dumps((False, exc))
                    except Exception:  # noqa: BLE001
                        payload = pickle.dumps((False, ForkedWorkerError(f"{type(exc).__name__}: {exc}")))
                with os.fdopen(write, "wb") as pipe:
                    pipe.write(payload)
            finally:
                os._exit(0)
        os.close(write)

    def result(self) -> T:
        """Wait for the child; its return value, or its exception raised here."""
        try:
            with os.fdopen(self._read, "rb") as pipe:
                payload = pipe.read()
        finally:
            os.waitpid(self.pid, 0)
        if not payload:
            raise ForkedWorkerError("the forked contour worker died without a result")
        ok, value = pickle.loads(payload)
        if not ok:
            raise value
        return value

    def abandon(self) -> None:
        """Kill the child and reap it (the caller failed first)."""
        os.kill(self.pid, signal.SIGKILL)
        os.close(self._read)
        os.waitpid(self.pid, 0)


def draw_all(planners: JobPlanners, drawn: Sequence[np.ndarray], closed: Sequence[bool], contour_ids: Sequence[int],
             q_home: np.ndarray, workers: int) -> list[DrawnContour]:
    """Every contour of the tour (``drawn`` in drawing order, the job's contours ``contour_ids``)
    and the move into it, from rest at ``q_home`` (rad), on ``workers`` (1 or 2) processes (see
    the module docstring).

    Raises:
        UnreachableError, TrajectoryError: the first contour that fails, in tour order.
    """
    work = work_mm(drawn)
    if workers < 2 or len(drawn) < 2 or work.sum() < MIN_WORK_TO_SPLIT_MM or not can_fork() or len(os.sched_getaffinity(0)) < 2:
        return draw_run(planners, drawn, closed, contour_ids, q_home, None)
    cut = split_index(work, CHAIN_WORK_MM)
    second = _Forked(seeded_run, planners, list(drawn[:cut]), list(contour_ids[:cut]), q_home,
                     list(drawn[cut:]), list(closed[cut:]), list(contour_ids[cut:]))
    try:
        first = draw_run(planners, drawn[:cut], closed[:cut], contour_ids[:cut], q_home, None)
    except BaseException:
        second.abandon()
        raise
    seed, rest = second.result()
    if not np.array_equal(first[-1].q_exit, seed):
        log.info("the first half ends in another joint state than its IK chain; drawing the second half again")
        rest = draw_run(planners, drawn[cut:], closed[cut:], contour_ids[cut:], first[-1].q_exit, drawn[cut - 1][-1])
    log.debug("drew %d + %d contours on two processes", cut, len(drawn) - cut)
    return first + rest
