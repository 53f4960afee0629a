"""Best entry points for a fixed drawing order.

Each contour gets a few candidate *states* (entry point, exit point): a closed contour one per
candidate point (entry = exit), an open contour two (drawn forward or reversed). For a fixed order
the free travel is a shortest path through these layers, solved exactly by dynamic programming
(one vectorised layer per contour). Closed contours are restricted to at most ``max_candidates``
evenly spaced points plus the points in ``keep`` (e.g. the current entries, so the result is never
worse); :func:`refine_closed_entries` then moves each closed contour's entry to its best point
among *all* its points given its neighbours' exit/entry (coordinate descent, never worse).
"""

from __future__ import annotations

from bisect import bisect_left
from functools import lru_cache

import numpy as np
from scipy.spatial.distance import cdist

from planning.contour import Contour
from planning.ordering.problem import OrderingProblem, exit_index, reversed_flags

DEFAULT_CANDIDATES = 16
"""Candidate points per closed contour in the DP."""


def candidate_entries(contour: Contour, max_candidates: int, keep: int | None = None) -> np.ndarray:
    """Candidate entry indices: both ends (open) or <= max_candidates spread points (+ keep)."""
    n = contour.n_points
    if not contour.closed:
        return _ends(n)
    idx = _spread(n, max_candidates)
    if keep is not None:
        at = bisect_left(idx, keep)
        if at == len(idx) or idx[at] != keep:
            return np.insert(idx, at, keep)
    return idx


@lru_cache(maxsize=256)
def _ends(n_points: int) -> np.ndarray:
    """Both end indices of an open contour of n_points points (one if it has one point; shared:
    read-only)."""
    idx = np.unique([0, n_points - 1])
    idx.setflags(write=False)
    return idx


@lru_cache(maxsize=256)
def _spread(n_points: int, max_candidates: int) -> np.ndarray:
    """min(n_points, max_candidates) evenly spread indices of a closed contour's n_points points,
    sorted and unique (shared: read-only)."""
    idx = np.unique(np.linspace(0, n_points, num=min(n_points, max_candidates), endpoint=False).astype(np.int64))
    idx.setflags(write=False)
    return idx


def _states(contour: Contour, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Entry and exit coordinates (k, 2) of the candidate entry indices ``idx`` (a closed contour
    is left where it is entered; an open one at its other end)."""
    exits = idx if contour.closed else (contour.n_points - 1) - idx
    return contour.points[idx], contour.points[exits]


def optimal_entries(
    problem: OrderingProblem,
    order: np.ndarray,
    candidates: list[np.ndarray],
) -> tuple[np.ndarray, np.ndarray, float]:
    """Exact best entries for ``order`` over per-contour candidate entry indices.

    ``candidates[k]`` are the allowed entry indices of the k-th drawn contour. Returns (entries,
    reversed, free travel mm).
    """
    start = problem.start[None, :]
    back: list[np.ndarray] = []
    contour = problem.contours[int(order[0])]
    ins, outs = _states(contour, candidates[0])
    cost = np.linalg.norm(ins - start, axis=1)
    for k in range(1, len(order)):
        contour = problem.contours[int(order[k])]
        new_ins, new_outs = _states(contour, candidates[k])
        total = cost[:, None] + cdist(outs, new_ins)  # (prev states, states)
        arg = total.argmin(axis=0)
        back.append(arg)
        cost = total[arg, np.arange(total.shape[1])]
        outs = new_outs
    if problem.return_to_start:
        cost = cost + np.linalg.norm(outs - start, axis=1)
    s = int(np.argmin(cost))
    best = float(cost[s])
    chosen = [s]
    for arg in reversed(back):
        s = int(arg[s])
        chosen.append(s)
    chosen.reverse()
    entries = np.array([candidates[k][s] for k, s in enumerate(chosen)], dtype=np.int64)
    return entries, reversed_flags(problem, order, entries), best


def refine_closed_entries(
    problem: OrderingProblem, order: np.ndarray, entries: np.ndarray, sweeps: int = 2
) -> np.ndarray:
    """Move each closed contour's entry to its best point given its neighbours (never worse)."""
    entries = entries.copy()
    contours = [problem.contours[int(i)] for i in order]
    n = len(order)
    for _ in range(sweeps):
        changed = False
        for k, c in enumerate(contours):
            if not c.closed:
                continue
            prev = problem.start if k == 0 else contours[k - 1].points[exit_index(contours[k - 1], int(entries[k - 1]))]
            d = _distances(c.points, prev)
            if k + 1 < n:
                d += _distances(c.points, contours[k + 1].points[int(entries[k + 1])])
            elif problem.return_to_start:
                d += _distances(c.points, problem.start)
            best = int(d.argmin())
            if d[best] < d[int(entries[k])] - 1e-12:
                entries[k] = best
                changed = True
        if not changed:
            break
    return entries


def _distances(points: np.ndarray, p: np.ndarray) -> np.ndarray:
    """(m,) distances (mm) of ``points`` (m, 2) from ``p`` (2,): ``np.linalg.norm(points - p,
    axis=1)`` to the last bit, without its per-call overhead (the refinement's hot loop)."""
    diff = points - p
    return np.sqrt(np.add.reduce(diff * diff, axis=1))


def improve_entries(
    problem: OrderingProblem,
    order: np.ndarray,
    entries: np.ndarray,
    max_candidates: int = DEFAULT_CANDIDATES,
) -> tuple[np.ndarray, np.ndarray]:
    """DP over spread candidates (+ the current entries), then refinement: never worse."""
    cands = [
        candidate_entries(problem.contours[int(i)], max_candidates, keep=int(e))
        for i, e in zip(order, entries)
    ]
    new_entries, _, _ = optimal_entries(problem, order, cands)
    new_entries = refine_closed_entries(problem, order, new_entries)
    return new_entries, reversed_flags(problem, order, new_entries)
