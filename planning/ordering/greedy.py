"""Nearest neighbour on the real entry points.

From the tool start, repeatedly go to the nearest entry point of a contour not drawn yet (any
point of a closed contour, either end of an open one), draw that contour and continue from its
exit. A cKDTree over all candidate entry points is queried with a growing k, and rebuilt over the
remaining points once half of it is used up. ``history`` = the free travel (mm) of the tour.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from planning.ordering.problem import (
    OrderingProblem,
    Solution,
    exit_index,
    free_travel_length,
    reversed_flags,
)


def entry_candidates(problem: OrderingProblem) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every possible entry point: coordinates (P, 2) mm, owner contour (P,), point index (P,)."""
    xy, owner, index = [], [], []
    for i, c in enumerate(problem.contours):
        idx = np.arange(c.n_points) if c.closed else np.unique([0, c.n_points - 1])
        xy.append(c.points[idx])
        owner.append(np.full(len(idx), i))
        index.append(idx)
    return np.vstack(xy), np.concatenate(owner), np.concatenate(index)


def greedy_order(problem: OrderingProblem) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Nearest-neighbour tour: (order, entries, reversed) in drawing order."""
    xy, owner, index = entry_candidates(problem)
    n = problem.n
    visited = np.zeros(n, dtype=bool)
    live = np.arange(len(xy))
    tree = cKDTree(xy)
    dead_in_tree = 0
    pos = problem.start
    order = np.empty(n, dtype=np.int64)
    entries = np.empty(n, dtype=np.int64)
    for k in range(n):
        q = 8
        while True:
            q = min(q, len(live))
            _, hits = tree.query(pos, k=q)
            hits = np.atleast_1d(hits)
            ok = hits[~visited[owner[live[hits]]]]
            if len(ok) or q == len(live):
                break
            q *= 4
        p = live[ok[0]]
        c = int(owner[p])
        order[k], entries[k] = c, index[p]
        visited[c] = True
        contour = problem.contours[c]
        pos = contour.points[exit_index(contour, int(index[p]))]
        dead_in_tree += contour.n_points if contour.closed else len(np.unique([0, contour.n_points - 1]))
        if k + 1 < n and dead_in_tree * 2 > len(live):
            live = live[~visited[owner[live]]]
            tree = cKDTree(xy[live])
            dead_in_tree = 0
    return order, entries, reversed_flags(problem, order, entries)


def solve_greedy(problem: OrderingProblem, seed: int) -> Solution:
    """Nearest neighbour on entry/exit points (deterministic: ``seed`` is unused)."""
    order, entries, rev = greedy_order(problem)
    return Solution(order, entries, rev, [free_travel_length(problem, order, entries, rev)])
