"""The paper's start-point rule and nearest-point entry selection.

Paper, method step 3: (a) each contour's smallest enclosing circle (``cv2.minEnclosingCircle``);
(b) the drawing starts on the outermost (largest) circle's contour, at its point whose radial line
(from the circle centre through that point) crosses the most other contours; (c) from there, the
entry of each next contour is its point nearest to the current contour's exit ("nearest-point
selection").

Our reading where the paper is vague:
- the centroid tour of the paper's methods is cyclic; it is rotated to begin at the outermost
  contour and walked in the direction (of the two) with the shorter free travel;
- the drawing order is the optimiser's order; "decreasing circle size" only picks the first
  contour (the outermost);
- "crosses" counts distinct contours hit by the segment from the circle centre to the candidate
  point; ties go to the lowest point index. At most ``MAX_RAYS`` evenly spaced candidate points
  of the outer contour are tried.
- An open contour's "nearest point" is the nearer of its two ends (it must be drawn end to end).
"""

from __future__ import annotations

import cv2
import numpy as np

from planning.contour import Contour
from planning.ordering.problem import OrderingProblem, Solution, exit_index, free_travel_length

MAX_RAYS = 360
"""Most candidate start points tried on the outermost contour."""

CHUNK_ELEMENTS = 2_000_000
"""Rays x edges evaluated at once in the crossing test (bounds memory)."""


def enclosing_circles(contours: list[Contour] | tuple[Contour, ...]) -> tuple[np.ndarray, np.ndarray]:
    """Smallest enclosing circle of each contour: centres (n, 2) mm and radii (n,) mm."""
    centres = np.empty((len(contours), 2))
    radii = np.empty(len(contours))
    for i, c in enumerate(contours):
        (x, y), r = cv2.minEnclosingCircle(c.points.astype(np.float32))
        centres[i] = (x, y)
        radii[i] = r
    return centres, radii


def _segments(contours: list[Contour], skip: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Edges of every contour but ``skip``: starts (E, 2), ends (E, 2) and owner index (E,)."""
    a, b, owner = [], [], []
    for i, c in enumerate(contours):
        if i == skip or c.n_points < 2:
            continue
        p = c.points
        q = np.roll(p, -1, axis=0) if c.closed else p[1:]
        p = p if c.closed else p[:-1]
        a.append(p)
        b.append(q)
        owner.append(np.full(len(p), i))
    if not a:
        return np.empty((0, 2)), np.empty((0, 2)), np.empty(0, dtype=np.int64)
    return np.vstack(a), np.vstack(b), np.concatenate(owner)


def crossing_counts(
    centre: np.ndarray, targets: np.ndarray, contours: list[Contour], skip: int
) -> np.ndarray:
    """For each target point, how many contours (other than ``skip``) the segment centre->target crosses."""
    a, b, owner = _segments(contours, skip)
    if len(a) == 0:
        return np.zeros(len(targets), dtype=np.int64)
    counts = np.empty(len(targets), dtype=np.int64)
    chunk = max(1, CHUNK_ELEMENTS // len(a))
    for lo in range(0, len(targets), chunk):
        counts[lo : lo + chunk] = _count_hits(centre, targets[lo : lo + chunk], a, b, owner, len(contours))
    return counts


def _count_hits(
    centre: np.ndarray, targets: np.ndarray, a: np.ndarray, b: np.ndarray, owner: np.ndarray, n: int
) -> np.ndarray:
    """Distinct owners of the edges a->b that each segment centre->target intersects."""
    d = targets - centre  # (R, 2) ray vectors
    e = b - a  # (E, 2) edge vectors
    w = a - centre  # (E, 2)
    denom = d[:, None, 0] * e[None, :, 1] - d[:, None, 1] * e[None, :, 0]  # (R, E)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (w[None, :, 0] * e[None, :, 1] - w[None, :, 1] * e[None, :, 0]) / denom
        u = (w[None, :, 0] * d[:, None, 1] - w[None, :, 1] * d[:, None, 0]) / denom
    hit = (denom != 0) & (t >= 0) & (t <= 1) & (u >= 0) & (u <= 1)
    per_contour = np.zeros((len(targets), n), dtype=bool)
    rows, cols = np.nonzero(hit)
    per_contour[rows, owner[cols]] = True
    return per_contour.sum(axis=1)


def start_point(problem: OrderingProblem) -> tuple[int, int]:
    """The paper's overall start: (contour index of the outermost circle, entry point index)."""
    contours = list(problem.contours)
    centres, radii = enclosing_circles(contours)
    outer = int(np.argmax(radii))
    c = contours[outer]
    if not c.closed:
        ends = np.array([0, c.n_points - 1])
        counts = crossing_counts(centres[outer], c.points[ends], contours, outer)
        return outer, int(ends[int(np.argmax(counts))])
    step = max(1, int(np.ceil(c.n_points / MAX_RAYS)))
    cand = np.arange(0, c.n_points, step)
    counts = crossing_counts(centres[outer], c.points[cand], contours, outer)
    return outer, int(cand[int(np.argmax(counts))])


def nearest_point(contour: Contour, position: np.ndarray) -> int:
    """Entry index of ``contour`` nearest to ``position`` (an end for an open contour)."""
    if contour.closed:
        return int(np.argmin(np.sum((contour.points - position) ** 2, axis=1)))
    ends = (0, contour.n_points - 1)
    d = [float(np.sum((contour.points[e] - position) ** 2)) for e in ends]
    return ends[int(np.argmin(d))]


def nearest_point_entries(
    problem: OrderingProblem, order: np.ndarray, position: np.ndarray, first_entry: int | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Nearest-point selection along ``order`` from ``position`` (mm).

    The first contour is entered at ``first_entry`` if given, else at its point nearest to
    ``position``. Returns (entries, reversed) in drawing order.
    """
    entries = np.empty(len(order), dtype=np.int64)
    rev = np.zeros(len(order), dtype=bool)
    pos = np.asarray(position, dtype=np.float64)
    for k, i in enumerate(order):
        c = problem.contours[int(i)]
        e = first_entry if (k == 0 and first_entry is not None) else nearest_point(c, pos)
        entries[k] = e
        rev[k] = (not c.closed) and e != 0
        pos = c.points[exit_index(c, e)]
    return entries, rev


def paper_solution(
    problem: OrderingProblem, cyclic_order: np.ndarray, history: list[float]
) -> Solution:
    """Turn a cyclic centroid tour into a drawing order with the paper's start-point rule."""
    outer, entry = start_point(problem)
    cyc = np.asarray(cyclic_order, dtype=np.int64)
    k = int(np.nonzero(cyc == outer)[0][0])
    candidates = []
    for order in (np.roll(cyc, -k), np.roll(cyc[::-1], -(len(cyc) - 1 - k))):
        entries, rev = nearest_point_entries(problem, order, problem.start, first_entry=entry)
        candidates.append((free_travel_length(problem, order, entries, rev), order, entries, rev))
    _, order, entries, rev = min(candidates, key=lambda c: c[0])
    return Solution(order, entries, rev, history)
