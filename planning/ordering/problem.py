"""The ordering problem, its solution (a :class:`Tour`) and the objective.

Units: millimetres (work-plane frame) and seconds.

The objective is the *free travel*: the tool starts at ``problem.start``, moves (lifted) to the
entry point of the first contour, draws it, moves from its exit point to the entry of the next
one, ... and, when ``return_to_start``, from the last exit back to the start. A closed contour is
left where it was entered (exit = entry); an open contour is drawn from one end to the other:
from its first point (entry index 0) or, reversed, from its last point (entry index n-1).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from planning.contour import Contour
from planning.errors import OrderingError


@dataclass(frozen=True)
class OrderingProblem:
    """Contours to order, and where the tool starts.

    Attributes:
        contours: the contours to draw (mm, work-plane frame).
        start: (2,) mm, work-plane frame: where the tool is before the first contour.
        return_to_start: True if the tool goes back to ``start`` after the last contour (the leg
            counts as free travel).
    """

    contours: Sequence[Contour]
    start: np.ndarray
    return_to_start: bool = True

    def __post_init__(self) -> None:
        start = np.asarray(self.start, dtype=np.float64).reshape(-1)
        object.__setattr__(self, "start", start)

    @property
    def n(self) -> int:
        """Number of contours."""
        return len(self.contours)

    def centroids(self) -> np.ndarray:
        """(n, 2) contour centres, mm (the paper's cities)."""
        return np.array([c.centroid for c in self.contours], dtype=np.float64).reshape(-1, 2)


def validate_problem(problem: OrderingProblem) -> None:
    """Raise :class:`OrderingError` with an actionable message if ``problem`` cannot be solved."""
    if not isinstance(problem, OrderingProblem):
        raise OrderingError(f"expected an OrderingProblem, got {type(problem).__name__}")
    if problem.start.shape != (2,) or not np.all(np.isfinite(problem.start)):
        raise OrderingError(
            f"start must be a finite (x, y) point in mm, got {problem.start.tolist()!r}"
        )
    if problem.n == 0:
        raise OrderingError("the problem has no contours: nothing to order (check the picture)")
    for i, c in enumerate(problem.contours):
        if not isinstance(c, Contour):
            raise OrderingError(f"contour {i} is a {type(c).__name__}, expected a Contour")
        pts = c.points
        if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] < 1:
            raise OrderingError(f"contour {i} must hold (n, 2) points in mm, got {pts.shape}")
        if not np.all(np.isfinite(pts)):
            raise OrderingError(f"contour {i} has NaN or infinite coordinates")


def exit_index(contour: Contour, entry: int) -> int:
    """Index of the point where the tool leaves ``contour`` after entering at ``entry``."""
    if contour.closed:
        return entry
    return contour.n_points - 1 if entry == 0 else 0


def entry_index(contour: Contour, reverse: bool, point: int = 0) -> int:
    """Entry index of ``contour``: ``point`` if closed, else 0 or n-1 depending on ``reverse``."""
    if contour.closed:
        return point
    return contour.n_points - 1 if reverse else 0


def reversed_flags(problem: OrderingProblem, order: np.ndarray, entries: np.ndarray) -> np.ndarray:
    """(n,) bool in drawing order: open contours entered at their last point."""
    return np.array(
        [not problem.contours[int(i)].closed and int(e) != 0 for i, e in zip(order, entries)],
        dtype=bool,
    )


def validate_tour(
    problem: OrderingProblem, order: np.ndarray, entries: np.ndarray, reversed_: np.ndarray
) -> None:
    """Raise :class:`OrderingError` unless (order, entries, reversed) is a valid tour of problem."""
    n = problem.n
    if order.shape != (n,) or not np.array_equal(np.sort(order), np.arange(n)):
        raise OrderingError(f"order must be a permutation of 0..{n - 1}")
    if entries.shape != (n,) or reversed_.shape != (n,):
        raise OrderingError(f"entries and reversed must have {n} elements, in drawing order")
    for k, i in enumerate(order):
        c = problem.contours[int(i)]
        e = int(entries[k])
        if not 0 <= e < c.n_points:
            raise OrderingError(f"entry {e} of contour {i} is outside 0..{c.n_points - 1}")
        if c.closed and reversed_[k]:
            raise OrderingError(f"contour {i} is closed: it cannot be drawn reversed")
        if not c.closed and e != entry_index(c, bool(reversed_[k])):
            raise OrderingError(
                f"open contour {i} must be entered at its first point (or its last if reversed)"
            )


def free_travel_length(
    problem: OrderingProblem, order: np.ndarray, entries: np.ndarray, reversed_: np.ndarray
) -> float:
    """The objective: free (tool lifted) travel of a tour, mm.

    start -> entry_1, exit_k -> entry_{k+1}, and last exit -> start if ``return_to_start``.
    ``entries`` and ``reversed_`` are in drawing order. Straightforward reference implementation.
    """
    order = np.asarray(order, dtype=np.int64)
    entries = np.asarray(entries, dtype=np.int64)
    reversed_ = np.asarray(reversed_, dtype=bool)
    validate_tour(problem, order, entries, reversed_)
    ins = np.array([problem.contours[i].points[e] for i, e in zip(order, entries)])
    outs = np.array(
        [problem.contours[i].points[exit_index(problem.contours[i], e)] for i, e in zip(order, entries)]
    )
    total = float(np.linalg.norm(ins[0] - problem.start))
    total += float(np.linalg.norm(ins[1:] - outs[:-1], axis=1).sum())
    if problem.return_to_start:
        total += float(np.linalg.norm(outs[-1] - problem.start))
    return total


def centroid_path_length(problem: OrderingProblem, order: np.ndarray) -> float:
    """The paper's L for an order, mm: start -> c_1 -> ... -> c_n (-> start if return_to_start).

    c_k is the centroid (mean of the points) of the k-th drawn contour.
    """
    pts = problem.centroids()[np.asarray(order, dtype=np.int64)]
    path = [problem.start[None, :], pts]
    if problem.return_to_start:
        path.append(problem.start[None, :])
    seq = np.vstack(path)
    return float(np.linalg.norm(np.diff(seq, axis=0), axis=1).sum())


@dataclass(frozen=True)
class Tour:
    """A solution of an :class:`OrderingProblem`.

    Attributes:
        method: name of the method that produced it.
        seed: random seed used.
        order: (n,) int, indices into ``problem.contours``, in drawing order.
        entries: (n,) int, in drawing order: index of the entry point in that contour's points.
        reversed: (n,) bool, in drawing order: an open contour drawn from its last point
            (entry = n_points - 1); always False for closed contours.
        free_travel_mm: the objective (see :func:`free_travel_length`), mm.
        centroid_path_mm: the paper's L for the same order (see :func:`centroid_path_length`), mm.
        runtime_s: wall time of the method, s.
        history: best length after each iteration, mm; which length is documented per method
            (free travel, or the centroid tour length for the paper's centroid methods).
        iterations_to_converge: first iteration (1-based) whose history value equals the final best.
    """

    method: str
    seed: int
    order: np.ndarray
    entries: np.ndarray
    reversed: np.ndarray
    free_travel_mm: float
    centroid_path_mm: float
    runtime_s: float
    history: tuple[float, ...]
    iterations_to_converge: int

    def entry_points(self, problem: OrderingProblem) -> np.ndarray:
        """(n, 2) entry points in drawing order, mm."""
        return np.array(
            [problem.contours[i].points[e] for i, e in zip(self.order, self.entries)]
        ).reshape(-1, 2)

    def to_dict(self, problem: OrderingProblem) -> dict[str, Any]:
        """JSON-ready summary: order, entries as [x, y] mm, reversed flags and metrics."""
        return {
            "method": self.method,
            "seed": self.seed,
            "order": [int(i) for i in self.order],
            "entries": [[float(x), float(y)] for x, y in self.entry_points(problem)],
            "entry_indices": [int(e) for e in self.entries],
            "reversed": [bool(r) for r in self.reversed],
            "start": [float(v) for v in problem.start],
            "return_to_start": bool(problem.return_to_start),
            "metrics": {
                "free_travel_mm": self.free_travel_mm,
                "centroid_path_mm": self.centroid_path_mm,
                "ordering_time_s": self.runtime_s,
                "iterations": len(self.history),
                "iterations_to_converge": self.iterations_to_converge,
            },
        }


@dataclass(frozen=True)
class Solution:
    """What a method computes; :func:`make_tour` turns it into a :class:`Tour`.

    ``entries`` / ``reversed_`` are in drawing order; ``history`` as in :class:`Tour`.
    """

    order: np.ndarray
    entries: np.ndarray
    reversed_: np.ndarray
    history: Sequence[float]


def iterations_to_converge(history: Sequence[float], rel_tol: float = 1e-9) -> int:
    """First 1-based iteration whose value is within ``rel_tol`` of the final best (0 if empty)."""
    if not history:
        return 0
    best = min(history)
    for k, h in enumerate(history):
        if h <= best * (1.0 + rel_tol) + 1e-12:
            return k + 1
    return len(history)


def make_tour(
    problem: OrderingProblem, method: str, seed: int, sol: Solution, runtime_s: float
) -> Tour:
    """Validate a method's solution, compute its metrics and freeze it into a :class:`Tour`."""
    order = np.asarray(sol.order, dtype=np.int64)
    entries = np.asarray(sol.entries, dtype=np.int64)
    rev = np.asarray(sol.reversed_, dtype=bool)
    for a in (order, entries, rev):
        a.setflags(write=False)
    history = tuple(float(h) for h in sol.history)
    return Tour(
        method=method,
        seed=seed,
        order=order,
        entries=entries,
        reversed=rev,
        free_travel_mm=free_travel_length(problem, order, entries, rev),
        centroid_path_mm=centroid_path_length(problem, order),
        runtime_s=float(runtime_s),
        history=history,
        iterations_to_converge=iterations_to_converge(history),
    )


def check_int(name: str, value: Any, minimum: int) -> int:
    """``value`` as an int >= ``minimum``, else :class:`OrderingError` naming the parameter."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise OrderingError(f"parameter {name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def check_float(
    name: str, value: Any, low: float, high: float = math.inf, low_open: bool = False
) -> float:
    """``value`` as a finite float in [low, high] (or (low, high] if ``low_open``)."""
    ok = (
        not isinstance(value, bool)
        and isinstance(value, (int, float, np.floating, np.integer))
        and math.isfinite(float(value))
        and (float(value) > low if low_open else float(value) >= low)
        and float(value) <= high
    )
    if not ok:
        bracket = "(" if low_open else "["
        raise OrderingError(
            f"parameter {name} must be a number in {bracket}{low}, {high}], got {value!r}"
        )
    return float(value)
