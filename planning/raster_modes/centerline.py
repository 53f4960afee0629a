"""Centre lines of raster ink: skeleton -> pixel graph -> spurs pruned -> strokes.

1. ``skimage.morphology.skeletonize`` thins the ink to one-pixel-wide lines on its medial axis.
2. The skeleton pixels form a graph under *m-adjacency* (4-neighbours always; a diagonal
   neighbour only when no 4-neighbour is shared), which removes the little triangles that plain
   8-adjacency makes at every staircase step, so a node of degree != 2 is a real end or junction.
3. Edges (pixel chains between ends and junctions) are traced; an edge from a junction to a free
   end that is shorter than the ink's local width there (twice the distance-transform radius at
   the junction, at least ``MIN_SPUR_PX``) is a spur of the thinning and is removed, repeatedly.
4. At each junction, edges are paired into straight-through continuations (smallest turn
   first), so strokes run through crossings; chains that close on themselves are closed contours.
5. Each stroke's pixel centres are smoothed (moving average over ``SMOOTH_PX`` pixels, ends
   fixed), mapped to mm by the placement and simplified by ``SIMPLIFY_PX`` pixels, so the
   pixel staircase never reaches the trajectory stage. Strokes shorter than
   ``ExtractionOptions.min_length_mm`` are dropped and counted.
"""

from __future__ import annotations

import logging
from collections import Counter

import cv2
import numpy as np
from skimage.morphology import skeletonize

from planning.cleaning import CleaningCounts
from planning.contour import Contour
from planning.contours import (
    DROP_DEGENERATE,
    DROP_LENGTH,
    ContourReport,
    ExtractionOptions,
    check_limits,
    contour_report,
    clean_given,
)
from planning.errors import NoContoursError
from planning.placement import Placement

log = logging.getLogger(__name__)

MIN_SPUR_PX = 3.0
"""Spurs shorter than this are always pruned, px."""
SMOOTH_PX = 5
"""Moving-average window along a stroke, pixels (odd)."""
SIMPLIFY_PX = 0.25
"""Douglas-Peucker tolerance after smoothing, px."""

_N4 = ((0, 1), (1, 0), (0, -1), (-1, 0))
_DIAG = ((1, 1), (1, -1), (-1, 1), (-1, -1))


def _neighbours(pixels: set[tuple[int, int]]) -> dict[tuple[int, int], list[tuple[int, int]]]:
    """m-adjacency of skeleton pixels (row, col)."""
    adj: dict[tuple[int, int], list[tuple[int, int]]] = {}
    for r, c in pixels:
        out = [(r + dr, c + dc) for dr, dc in _N4 if (r + dr, c + dc) in pixels]
        for dr, dc in _DIAG:
            q = (r + dr, c + dc)
            if q in pixels and (r + dr, c) not in pixels and (r, c + dc) not in pixels:
                out.append(q)
        adj[(r, c)] = out
    return adj


def _edges(adj: dict[tuple[int, int], list[tuple[int, int]]]) -> tuple[list[list[tuple[int, int]]], list[list[tuple[int, int]]]]:
    """(edges between nodes, closed loops without nodes), each a list of pixels."""
    nodes = {p for p, n in adj.items() if len(n) != 2}
    seen: set[frozenset[tuple[int, int]]] = set()
    edges: list[list[tuple[int, int]]] = []
    on_edge: set[tuple[int, int]] = set()
    for node in nodes:
        for first in adj[node]:
            step = frozenset((node, first))
            if step in seen:
                continue
            chain, prev, cur = [node, first], node, first
            seen.add(step)
            while cur not in nodes:
                nxt = next((q for q in adj[cur] if q != prev), None)
                if nxt is None:
                    break
                seen.add(frozenset((cur, nxt)))
                prev, cur = cur, nxt
                chain.append(cur)
                if cur == node:
                    break
            edges.append(chain)
            on_edge.update(chain)
    loops = []
    for start in adj:
        if start in on_edge or start in nodes:
            continue
        chain, prev, cur = [start], None, start
        on_edge.add(start)
        while True:
            nxt = next((q for q in adj[cur] if q != prev and q not in on_edge), None)
            if nxt is None:
                break
            on_edge.add(nxt)
            chain.append(nxt)
            prev, cur = cur, nxt
        loops.append(chain)
    return edges, loops


def _chain_length(chain: list[tuple[int, int]]) -> float:
    a = np.asarray(chain, dtype=float)
    return float(np.linalg.norm(np.diff(a, axis=0), axis=1).sum())


def _prune(edges: list[list[tuple[int, int]]], radius: np.ndarray) -> list[list[tuple[int, int]]]:
    """Remove spurs (junction -> free end edges shorter than the local ink width), repeatedly."""
    while True:
        degree: Counter[tuple[int, int]] = Counter()
        for e in edges:
            degree[e[0]] += 1
            degree[e[-1]] += 1
        keep = []
        removed = False
        for e in edges:
            a, b = e[0], e[-1]
            tip_a, tip_b = degree[a] == 1, degree[b] == 1
            if tip_a != tip_b:
                junction = b if tip_a else a
                limit = max(MIN_SPUR_PX, 2.0 * float(radius[junction]))
                if _chain_length(e) < limit and degree[junction] >= 3:
                    removed = True
                    continue
            keep.append(e)
        edges = keep
        if not removed:
            return edges


def _direction(chain: list[tuple[int, int]], at_start: bool, reach: int = 6) -> np.ndarray:
    """Unit direction leaving the chain's start (or its end) into the chain."""
    a = np.asarray(chain if at_start else chain[::-1], dtype=float)
    d = a[min(reach, len(a) - 1)] - a[0]
    n = float(np.linalg.norm(d))
    return d / n if n > 0 else d


def _strokes(edges: list[list[tuple[int, int]]]) -> list[tuple[list[tuple[int, int]], bool]]:
    """Join edges through their nodes into strokes: (pixels, closed)."""
    ends: dict[tuple[int, int], list[tuple[int, bool]]] = {}
    for i, e in enumerate(edges):
        ends.setdefault(e[0], []).append((i, True))
        ends.setdefault(e[-1], []).append((i, False))
    partner: dict[tuple[int, bool], tuple[int, bool]] = {}
    for node, incident in ends.items():
        pairs = []
        for x in range(len(incident)):
            for y in range(x + 1, len(incident)):
                (i, si), (j, sj) = incident[x], incident[y]
                if i == j:
                    continue
                straightness = -float(np.dot(_direction(edges[i], si), _direction(edges[j], sj)))
                pairs.append((-straightness, incident[x], incident[y]))
        used: set[tuple[int, bool]] = set()
        for _, u, v in sorted(pairs):
            if u not in used and v not in used:
                used.update((u, v))
                partner[u], partner[v] = v, u
    done = [False] * len(edges)
    strokes: list[tuple[list[tuple[int, int]], bool]] = []

    def walk(i: int, from_start: bool) -> tuple[list[tuple[int, int]], bool]:
        pixels: list[tuple[int, int]] = []
        first = (i, from_start)
        while True:
            done[i] = True
            chain = edges[i] if from_start else edges[i][::-1]
            pixels.extend(chain if not pixels else chain[1:])
            far_end = (i, not from_start)
            nxt = partner.get(far_end)
            if nxt is None:
                return pixels, False
            if nxt == first:
                return pixels[:-1], True
            if done[nxt[0]]:
                return pixels, False
            i, from_start = nxt

    for i in range(len(edges)):  # start at free ends first so open strokes are walked whole
        for from_start in (True, False):
            if not done[i] and (i, from_start) not in partner:
                strokes.append(walk(i, from_start))
    for i in range(len(edges)):
        if not done[i]:
            strokes.append(walk(i, True))
    return strokes


def _smooth(points: np.ndarray, closed: bool) -> np.ndarray:
    if len(points) < SMOOTH_PX:
        return points
    kernel = np.ones(SMOOTH_PX) / SMOOTH_PX
    half = SMOOTH_PX // 2
    if closed:
        padded = np.vstack([points[-half:], points, points[:half]])
        return np.column_stack([np.convolve(padded[:, k], kernel, mode="valid") for k in range(2)])
    out = points.copy()
    inner = np.column_stack([np.convolve(points[:, k], kernel, mode="valid") for k in range(2)])
    out[half:-half] = inner
    return out


def centerline_strokes(mask: np.ndarray) -> tuple[list[tuple[np.ndarray, bool]], int]:
    """Strokes of the mask's centre lines in pixel coordinates ``[col, row]`` (smoothed,
    not simplified) and the number of one-pixel dots dropped."""
    ink = mask > 0
    skeleton = skeletonize(ink)
    radius = cv2.distanceTransform(ink.astype(np.uint8), cv2.DIST_L2, 5)
    rows, cols = np.nonzero(skeleton)
    pixels = set(zip(rows.tolist(), cols.tolist()))
    adj = _neighbours(pixels)
    dots = sum(1 for n in adj.values() if not n)
    edges, loops = _edges(adj)
    edges = _prune(edges, radius)
    out: list[tuple[np.ndarray, bool]] = []
    for chain, closed in [*_strokes(edges), *((loop, True) for loop in loops)]:
        pts = np.asarray(chain, dtype=float)[:, ::-1]  # (row, col) -> [col, row]
        if closed and len(pts) > 1 and np.array_equal(pts[0], pts[-1]):
            pts = pts[:-1]
        out.append((_smooth(pts, closed), closed))
    return out, dots


def contours_from_centerline(
    mask: np.ndarray, placement: Placement, options: ExtractionOptions
) -> tuple[list[Contour], ContourReport]:
    """Centre-line strokes (open, or closed for rings) of the ink ``mask`` in mm on the plane.

    Raises:
        NoContoursError: no ink, or every stroke shorter than ``min_length_mm``.
        TooManyContoursError, TooManyPointsError: over the limits.
    """
    shape = mask.shape
    scale = placement.scale(shape)
    strokes, dots = centerline_strokes(mask)
    dropped: Counter[str] = Counter()
    if dots:
        dropped[DROP_DEGENERATE] += dots
    contours: list[Contour] = []
    cleaned = CleaningCounts()
    for pts_px, closed in strokes:
        plane = placement.to_plane(pts_px, shape)
        plane, counts, reason = clean_given(plane, closed, max(SIMPLIFY_PX * scale, options.simplify_tol_mm))
        length = Contour(plane, closed).length_mm if reason is None else 0.0
        if reason is not None:
            dropped[reason] += 1
        elif length < options.min_length_mm:
            dropped[DROP_LENGTH] += 1
        else:
            cleaned += counts
            contours.append(Contour(plane, closed=closed))
    if not contours:
        raise NoContoursError(
            f"the {shape[1]} x {shape[0]} px picture has no centre line of at least "
            f"{options.min_length_mm} mm ({sum(dropped.values())} strokes dropped); place it larger "
            "(width_mm), lower min_length_mm, or check the threshold"
        )
    check_limits(contours, options)
    report = contour_report("picture", (shape[1], shape[0]), scale, placement.size_mm(shape),
                     len(strokes) + dots, contours, dropped, cleaned)
    log.info("centre lines: %d strokes kept of %d, %.1f mm", report.kept, report.found, report.total_length_mm)
    return contours, report
