"""Contour cleaning: the chain a contour is drawn along, without steps that lead nowhere.

Boundary chains of real pictures (``cv2.findContours`` on photos, scans and line art) are not
simple polygons. A stroke one pixel wide is traced out and back over the same pixels; a one-pixel
spur is a step there and straight back; where a region touches itself at a pixel corner the chain
passes the same pixel twice around a loop of two or three pixels; and given polylines can repeat
a point. None of these can be drawn as a smooth path (each is a 180-degree cusp or a loop far
below the pen's width), and downstream they make coincident spline knots.

:func:`clean_chain` guarantees, for its output: no two consecutive points are equal (the closing
step of a closed chain included), and no point comes back within :data:`MAX_LOOP_STEPS` steps
(so no spur, no out-and-back retrace, no loop of at most that many steps). It reports what it
removed, which :mod:`planning.contours` adds up in the contour report.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MAX_LOOP_STEPS = 4
"""Longest loop (in steps along the chain) cut out where the chain comes back to a point it
visited: 2 is a one-point spur or an out-and-back retrace (A B A), 3-4 a loop around one pixel
at a junction (its enclosed area is at most one pixel)."""


@dataclass(frozen=True)
class CleaningCounts:
    """What :func:`clean_chain` removed from one chain.

    Attributes:
        repeated_points: points equal to the point before them (zero-length steps).
        retrace_points: points removed as spurs and out-and-back retraces (loops of 2 steps).
        loop_points: points removed as tiny loops (3 .. :data:`MAX_LOOP_STEPS` steps).
    """

    repeated_points: int = 0
    retrace_points: int = 0
    loop_points: int = 0

    def __add__(self, other: CleaningCounts) -> CleaningCounts:
        return CleaningCounts(self.repeated_points + other.repeated_points,
                              self.retrace_points + other.retrace_points,
                              self.loop_points + other.loop_points)

    def to_dict(self) -> dict[str, int]:
        """JSON-ready form."""
        return {"repeated_points": self.repeated_points, "retrace_points": self.retrace_points,
                "loop_points": self.loop_points}


def _cut_loops(rows: list[bytes], max_steps: int) -> tuple[list[int], CleaningCounts]:
    """One pass along ``rows`` (points as bytes): the indices kept and what was removed. A point
    equal to the last kept one is dropped; a point equal to a kept one at most ``max_steps``
    back cuts the loop after that one. Cuts only shorten the kept tail, so
    two kept points never come closer than they were when the later one was kept."""
    kept: list[int] = []
    where: dict[bytes, list[int]] = {}  # point -> its positions in ``kept``
    repeated = retrace = loop = 0
    for i, row in enumerate(rows):
        seen = where.get(row)
        at = seen[-1] if seen else -1
        if at >= 0 and at == len(kept) - 1:
            repeated += 1
            continue
        if at >= 0 and len(kept) - at <= max_steps:
            steps = len(kept) - at  # the loop closes here after this many steps
            for j in kept[at + 1:]:
                where[rows[j]].pop()
            del kept[at + 1:]
            if steps == 2:
                retrace += steps
            else:
                loop += steps
            continue
        where.setdefault(row, []).append(len(kept))
        kept.append(i)
    return kept, CleaningCounts(repeated, retrace, loop)


def clean_chain(points: np.ndarray, closed: bool,
                max_loop_steps: int = MAX_LOOP_STEPS) -> tuple[np.ndarray, CleaningCounts]:
    """``points`` (n, 2) in drawing order without zero-length steps, spurs, out-and-back retraces
    and loops of at most ``max_loop_steps`` steps (exact comparison: integer pixel centres or
    given coordinates). Pixel chains use :data:`MAX_LOOP_STEPS`; given polylines 2 (their steps
    can be long: only exact retraces, which are cusps, go).

    Guarantee: in the result no point equals the one before it (nor, closed, the last the
    first), and no point recurs within ``max_loop_steps`` steps (cyclically when ``closed``).
    The result is a subsequence of ``points`` in their order, starting at the first surviving
    point; it may have fewer than 3 points (the caller drops such a contour).
    """
    pts = np.ascontiguousarray(points)
    rows = [r.tobytes() for r in pts]
    order = list(range(len(rows)))
    total = CleaningCounts()
    quiet = 0  # consecutive passes (each from another start) that removed nothing
    while order:
        kept, counts = _cut_loops([rows[i] for i in order], max_loop_steps)
        order = [order[k] for k in kept]
        if closed:
            while len(order) > 1 and rows[order[-1]] == rows[order[0]]:
                order.pop()
                counts += CleaningCounts(repeated_points=1)
        total += counts
        removed = counts.repeated_points + counts.retrace_points + counts.loop_points
        quiet = 0 if removed else quiet + 1
        # Open: one pass sees every pair. Closed: a loop across the seam is inside the chain
        # once it starts half-way round (a short chain: from each of its points in turn).
        starts = 1 if not closed else (2 if len(order) > 2 * max_loop_steps + 1 else len(order))
        if quiet >= starts:
            break
        if closed:
            shift = len(order) // 2 if starts == 2 else 1
            order = order[shift:] + order[:shift]
    if closed and order:  # start where the original did (its first surviving point)
        first = order.index(min(order))
        order = order[first:] + order[:first]
    return pts[np.asarray(order, dtype=np.intp)], total
