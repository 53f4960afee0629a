"""Local search on the real free travel: 2-opt, Or-opt, segment swap and entry moves.

Every contour is a node with two ends, A and B (the same point for a closed contour, its current
entry; first and last point of an open one) and an orientation (0: enter at A, leave at B; 1: the
reverse). The tool start is a node too: a closed one at the start point when the tour returns
there, else an "open" one whose A end is a phantom at distance 0 from everything (the free last
leg) and whose B end is the start point. The tour is a cycle of nodes; reversing a segment flips
its nodes' orientation, so an open contour is drawn in whichever direction is shorter and the
objective is symmetric: 2-opt and Or-opt moves (segments of 1-3 nodes, inserted either way round)
are exact on it.

Order and entries are improved together: a closed contour may be re-entered at its best point
between its tour neighbours (*entry move*), or taken out and re-inserted next to a neighbour
contour at the best (place, entry point) pair (*re-insertion*: all candidate places against up
to ``REINSERT_POINTS`` spread points in one numpy pass), so a move that only pays with a new entry
point is found.

Moves are scanned around nodes whose don't-look bit is off (a queue), towards their ``k`` nearest
contours (cKDTree over the ends); the first improving move is applied. Pure Python on lists for
the scalar inner loop (faster than numpy scalars), numpy for set-up and the point-wise moves.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from planning.ordering.problem import OrderingProblem

EPS = 1e-9
"""Smallest accepted improvement, mm."""
REINSERT_POINTS = 32
"""Most points of a contour scored per re-insertion (evenly spread)."""
ENTRY_MEMO_POINTS = 128
"""A closed contour with at least this many points has its best entry between two neighbour ends
memoised for the whole solve (:func:`_entry_move`: the search asks the same again and again, and
each answer is a pass over every point; the memo gives back the very same floats)."""
ENTRY_MEMO_SIZE = 20_000
"""Most entries the memo holds before it starts again (a bound on its memory: about 9 MB, 450
bytes an entry)."""


@dataclass
class LocalTour:
    """Mutable cyclic tour over nodes 0..n-1 (contours) and n (the start), for the local search.

    ``x``/``y``: coordinates of end 2c (A) and 2c+1 (B) of node c, mm. ``phantom``: end id at
    distance 0 from everything (-1 if none). ``t``: node at each position; ``pos``: position of
    each node; ``f``: orientation of each node. ``entry``: current entry index of each closed
    contour. ``points``: (2, k) x and y rows of the points of each closed contour (None for open
    ones and the start): the entry moves choose among them. ``circles``: (x, y, radius) of a
    circle around those points (same None pattern), mm: a cheap bound that prunes re-insertions.
    ``entry_memo``: the best entries found by :func:`_entry_move`, shared by every copy (like
    ``points``).
    """

    x: list[float]
    y: list[float]
    phantom: int
    t: list[int]
    pos: list[int]
    f: list[int]
    entry: list[int]
    points: list[np.ndarray | None]
    circles: list[tuple[float, float, float] | None]
    entry_memo: dict[tuple[int, tuple[float, float] | None, tuple[float, float] | None], tuple[int, float]] = field(
        default_factory=dict)

    @property
    def size(self) -> int:
        """Number of nodes (contours + the start)."""
        return len(self.t)

    def copy(self) -> LocalTour:
        """Independent copy (the contour points are shared: they are never mutated)."""
        return LocalTour(self.x[:], self.y[:], self.phantom, self.t[:], self.pos[:], self.f[:],
                         self.entry[:], self.points, self.circles, self.entry_memo)

    def set_entry(self, c: int, index: int) -> None:
        """Enter closed contour c at its point ``index`` (both ends move there)."""
        px, py = self.points[c][:, index]
        self.entry[c] = index
        self.x[2 * c] = self.x[2 * c + 1] = float(px)
        self.y[2 * c] = self.y[2 * c + 1] = float(py)

    def d(self, u: int, v: int) -> float:
        """Distance between ends u and v, mm."""
        if u == self.phantom or v == self.phantom:
            return 0.0
        return math.hypot(self.x[u] - self.x[v], self.y[u] - self.y[v])

    def end_in(self, p: int) -> int:
        """Entry end of the node at position p (cyclic)."""
        c = self.t[p % len(self.t)]
        return 2 * c + self.f[c]

    def end_out(self, p: int) -> int:
        """Exit end of the node at position p (cyclic)."""
        c = self.t[p % len(self.t)]
        return 2 * c + 1 - self.f[c]

    def length(self) -> float:
        """Free travel of the cycle, mm."""
        n = len(self.t)
        return sum(self.d(self.end_out(p), self.end_in(p + 1)) for p in range(n))

    def reverse(self, i: int, j: int) -> None:
        """Reverse the cyclic positions i..j (inclusive, forward from i), flipping orientations."""
        n = len(self.t)
        t, pos, f = self.t, self.pos, self.f
        count = (j - i) % n + 1
        for k in range(count // 2):
            a, b = (i + k) % n, (j - k) % n
            t[a], t[b] = t[b], t[a]
            pos[t[a]] = a
            pos[t[b]] = b
        for k in range(count):
            c = t[(i + k) % n]
            f[c] ^= 1

    def two_opt(self, i: int, j: int) -> None:
        """Apply the 2-opt move reversing positions i+1..j (or, equivalently, the shorter side)."""
        n = len(self.t)
        if (j - i) % n <= n // 2:
            self.reverse(i + 1, j)
        else:
            self.reverse(j + 1, i)

    def swap_segments(self, i: int, j: int, k: int) -> None:
        """Or-3opt: swap the segments at cyclic positions i+1..j and j+1..k (i, j, k in tour order)."""
        n = len(self.t)
        t, pos = self.t, self.pos
        if not i < j < k:  # rotate so that i comes first (positions change, the cycle does not)
            t[:] = t[i:] + t[:i]
            for p, c in enumerate(t):
                pos[c] = p
            i, j, k = 0, (j - i) % n, (k - i) % n
        t[i + 1 : k + 1] = t[j + 1 : k + 1] + t[i + 1 : j + 1]
        for p in range(i + 1, k + 1):
            pos[t[p]] = p

    def or_move(self, s: int, e: int, p: int, flipped: bool) -> None:
        """Move the segment at positions s..e between positions p and p+1 (``flipped``: reversed)."""
        n = len(self.t)
        seg = (e - s) % n + 1
        len_b = (p - e) % n
        len_c = n - seg - len_b
        if len_b <= len_c:
            self.reverse(s, p)  # S B -> B^r S^r
            if len_b:
                self.reverse(s, s + len_b - 1)  # B^r -> B
            if not flipped:
                self.reverse(s + len_b, p)  # S^r -> S
        else:
            self.reverse(p + 1, e)  # C S -> S^r C^r
            if len_c:
                self.reverse(p + 1 + seg, e)  # C^r -> C
            if not flipped:
                self.reverse(p + 1, p + seg)  # S^r -> S


def build_local_tour(
    problem: OrderingProblem, order: np.ndarray, entries: np.ndarray, reversed_: np.ndarray
) -> LocalTour:
    """The local-search form of a tour (entries fixed as given)."""
    n = problem.n
    x = np.empty(2 * n + 2)
    y = np.empty(2 * n + 2)
    f = [0] * (n + 1)
    entry = [0] * n
    points: list[np.ndarray | None] = [
        np.ascontiguousarray(c.points.T) if c.closed and c.n_points > 1 else None
        for c in problem.contours
    ] + [None]
    for k, c in enumerate(order):
        contour = problem.contours[int(c)]
        e = int(entries[k])
        if contour.closed:
            a = b = contour.points[e]
            entry[int(c)] = e
        else:
            a, b = contour.points[0], contour.points[-1]
            f[int(c)] = int(bool(reversed_[k]))
        x[2 * c], y[2 * c] = a
        x[2 * c + 1], y[2 * c + 1] = b
    x[2 * n : 2 * n + 2] = problem.start[0]
    y[2 * n : 2 * n + 2] = problem.start[1]
    phantom = -1 if problem.return_to_start else 2 * n
    t = [n] + [int(c) for c in order]
    pos = [0] * (n + 1)
    for p, c in enumerate(t):
        pos[c] = p
    return LocalTour(x.tolist(), y.tolist(), phantom, t, pos, f, entry, points,
                     [None if p is None else _circle(p) for p in points])


def _circle(points: np.ndarray) -> tuple[float, float, float]:
    """(x, y, radius) of a circle around the (2, k) points: centred on their mean, mm."""
    cx, cy = points.mean(axis=1)
    return float(cx), float(cy), float(np.hypot(points[0] - cx, points[1] - cy).max())


def read_tour(problem: OrderingProblem, lt: LocalTour) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(order, entries, reversed) of a local tour, read from the start node."""
    n = problem.n
    ps = lt.pos[n]
    # Without return the start must be left through its real end (B): else read backwards.
    backwards = lt.phantom >= 0 and lt.f[n] == 1
    step = -1 if backwards else 1
    order = np.array([lt.t[(ps + step * k) % (n + 1)] for k in range(1, n + 1)], dtype=np.int64)
    entries = np.empty(n, dtype=np.int64)
    rev = np.zeros(n, dtype=bool)
    for k, c in enumerate(order):
        contour = problem.contours[int(c)]
        if contour.closed:
            entries[k] = lt.entry[int(c)]
        else:
            rev[k] = bool(lt.f[int(c)] ^ backwards)
            entries[k] = contour.n_points - 1 if rev[k] else 0
    return order, entries, rev


def neighbour_lists(lt: LocalTour, k: int) -> list[list[int]]:
    """The ``k`` nearest other nodes of each node, nearest first (distance between nearest ends)."""
    size = lt.size
    ends = np.array([e for e in range(2 * size) if e != lt.phantom])
    xy = np.column_stack([np.asarray(lt.x)[ends], np.asarray(lt.y)[ends]])
    owner = ends // 2
    q = min(len(ends), 2 * k + 3)
    dist, idx = cKDTree(xy).query(xy, k=q)
    rows = np.repeat(owner, q)
    cols = owner[np.asarray(idx).reshape(-1)]
    dist = np.asarray(dist).reshape(-1)
    keep = rows != cols
    rows, cols, dist = rows[keep], cols[keep], dist[keep]
    sort = np.lexsort((dist, rows))
    rows, cols = rows[sort], cols[sort]
    # each other node once per row, at its nearest end (the first of its pair in this order)
    first = np.zeros(len(rows), dtype=bool)
    first[np.unique(rows * size + cols, return_index=True)[1]] = True
    rows, cols = rows[first], cols[first]
    # then the k nearest of each row
    rank = np.arange(len(rows)) - np.searchsorted(rows, rows, side="left")
    rows, cols = rows[rank < k], cols[rank < k]
    bounds = np.searchsorted(rows, np.arange(size + 1), side="left")
    flat = cols.tolist()
    return [flat[bounds[r]: bounds[r + 1]] for r in range(size)]


def local_search(lt: LocalTour, neighbours: list[list[int]], active: Iterable[int] | None = None) -> float:
    """Improve ``lt`` in place until no move helps; returns the total gain, mm.

    ``active``: nodes whose don't-look bit starts off (default: all).
    """
    n = lt.size
    if n < 3:
        return _flip_only(lt)
    queue = deque(range(n) if active is None else active)
    queued = [False] * n
    for c in queue:
        queued[c] = True
    gain = 0.0
    while queue:
        a = queue.popleft()
        queued[a] = False
        touched = _improve_node(lt, a, neighbours)
        if touched:
            gain += touched[0]
            for c in touched[1]:
                if not queued[c]:
                    queued[c] = True
                    queue.append(c)
    return gain


def _flip_only(lt: LocalTour) -> float:
    """Tours of <= 2 nodes: only orientations can change."""
    before = lt.length()
    for c in range(lt.size):
        old = lt.length()
        lt.f[c] ^= 1
        if lt.length() >= old - EPS:
            lt.f[c] ^= 1
    return before - lt.length()


def _improve_node(
    lt: LocalTour, a: int, near_of: list[list[int]]
) -> tuple[float, list[int]] | None:
    """Apply the first improving move around node a: (gain, nodes to re-activate) or None.

    Neighbour moves are pruned by the gain criterion: the first new edge must be shorter than the
    edge it replaces. The scalar code is inlined on purpose (it is the hot loop).
    """
    n = lt.size
    t, pos, f, x, y, ph = lt.t, lt.pos, lt.f, lt.x, lt.y, lt.phantom
    hypot = math.hypot

    def d(u: int, v: int) -> float:
        if u == ph or v == ph:
            return 0.0
        return hypot(x[u] - x[v], y[u] - y[v])

    def end_in(p: int) -> int:
        c = t[p % n]
        return 2 * c + f[c]

    def end_out(p: int) -> int:
        c = t[p % n]
        return 2 * c + 1 - f[c]

    near = near_of[a]
    pa = pos[a]
    a_in, a_out = 2 * a + f[a], 2 * a + 1 - f[a]
    succ_in, pred_out = end_in(pa + 1), end_out(pa - 1)
    g_succ, g_pred = d(a_out, succ_in), d(pred_out, a_in)
    if lt.points[a] is not None:
        moved = _entry_move(lt, a, pred_out, succ_in, g_pred + g_succ)
        if moved is None:
            moved = _reinsert(lt, a, near, g_pred + g_succ - d(pred_out, succ_in))
        if moved is not None:
            return moved
    # 2-opt: new edge out(a)-out(c) (reverse pa+1..pc) or in(a)-in(c) (reverse pa..pc-1).
    for c in near:
        pc = pos[c]
        c_in, c_out = 2 * c + f[c], 2 * c + 1 - f[c]
        g1 = d(a_out, c_out)
        if g1 < g_succ and pc != pa:
            i, j = pa, pc
            ij1 = end_in(j + 1)
            delta = g1 + d(succ_in, ij1) - g_succ - d(c_out, ij1)
            if delta < -EPS:
                nodes = [a, t[(i + 1) % n], c, t[(j + 1) % n]]
                lt.two_opt(i, j)
                return -delta, nodes
        g1 = d(a_in, c_in)
        if g1 < g_pred and pc != pa:
            i, j = (pa - 1) % n, (pc - 1) % n
            oj = end_out(j)
            delta = d(pred_out, oj) + g1 - g_pred - d(oj, c_in)
            if delta < -EPS:
                nodes = [t[i], a, t[j], c]
                lt.two_opt(i, j)
                return -delta, nodes
    # Or-opt: segments of 1-3 nodes starting or ending at a, moved next to a neighbour.
    # (A closed contour alone was already tried by the re-insertion, a superset of that move.)
    for seg in (1, 2, 3) if lt.points[a] is None else (2, 3):
        if seg > n - 3:
            break
        for s in {pa, (pa - seg + 1) % n}:
            e = (s + seg - 1) % n
            prev, nxt = (s - 1) % n, (e + 1) % n
            o_prev, i_s, o_e, i_next = end_out(prev), end_in(s), end_out(e), end_in(nxt)
            removed = d(o_prev, i_s) + d(o_e, i_next) - d(o_prev, i_next)
            if removed <= EPS:
                continue
            for c in near:
                pc = pos[c]
                c_in, c_out = 2 * c + f[c], 2 * c + 1 - f[c]
                # c before the segment (p = pc) or after it (p = pc - 1).
                for p, op, ip1 in ((pc, c_out, None), ((pc - 1) % n, None, c_in)):
                    if (p - s) % n < seg or p == prev:
                        continue
                    if op is None:
                        op = end_out(p)
                        link = min(d(o_e, ip1), d(i_s, ip1))
                    else:
                        ip1 = end_in(p + 1)
                        link = min(d(op, i_s), d(op, o_e))
                    if link >= removed:
                        continue
                    base = d(op, ip1)
                    fwd = d(op, i_s) + d(o_e, ip1) - base
                    bwd = d(op, o_e) + d(i_s, ip1) - base
                    best = min(fwd, bwd)
                    if best - removed < -EPS:
                        nodes = [t[prev], t[nxt], t[p], t[(p + 1) % n], t[s], t[e]]
                        lt.or_move(s, e, p, flipped=bwd < fwd)
                        return removed - best, nodes
    # Or-3opt (segment swap): i = pa; new edges out(i)-in(j+1), out(k)-in(i+1), out(j)-in(k+1).
    succ = t[(pa + 1) % n]
    for c1 in near_of[succ] if n >= 6 else []:
        k = pos[c1]
        dk = (k - pa) % n
        if dk < 2:
            continue
        o_k = 2 * c1 + 1 - f[c1]
        g_k = d(o_k, succ_in)
        if g_k >= g_succ:
            continue
        i_k1 = end_in(k + 1)
        base_k = g_succ + d(o_k, i_k1)
        for c2 in near:
            j1 = pos[c2]
            dj = (j1 - 1 - pa) % n
            if dj < 1 or dj >= dk:
                continue
            j = (j1 - 1) % n
            o_j = end_out(j)
            c2_in = 2 * c2 + f[c2]
            delta = d(a_out, c2_in) + g_k + d(o_j, i_k1) - base_k - d(o_j, c2_in)
            if delta < -EPS:
                nodes = [a, succ, t[j], c2, c1, t[(k + 1) % n]]
                lt.swap_segments(pa, j, k)
                return -delta, nodes
    return None


def _legs(lt: LocalTour, pts: np.ndarray, ends: list[int]) -> np.ndarray:
    """(len(ends), k) distances from the ends to the (2, k) points (0 from the phantom), mm."""
    ex = np.array([lt.x[e] for e in ends])
    ey = np.array([lt.y[e] for e in ends])
    leg = np.hypot(pts[0] - ex[:, None], pts[1] - ey[:, None])
    if lt.phantom in ends:
        leg[np.asarray(ends) == lt.phantom] = 0.0
    return leg


def _entry_move(
    lt: LocalTour, a: int, pred_out: int, succ_in: int, current: float
) -> tuple[float, list[int]] | None:
    """Re-enter closed contour a at its best point between its tour neighbours, if shorter."""
    points = lt.points[a]
    memo, key = None, None
    if points.shape[1] >= ENTRY_MEMO_POINTS:
        memo = lt.entry_memo
        key = (a, None if pred_out == lt.phantom else (lt.x[pred_out], lt.y[pred_out]),
               None if succ_in == lt.phantom else (lt.x[succ_in], lt.y[succ_in]))
    found = None if memo is None else memo.get(key)
    if found is None:
        cost = _legs(lt, points, [pred_out, succ_in]).sum(axis=0)
        best = int(cost.argmin())
        found = (best, float(cost[best]))
        if memo is not None:
            if len(memo) >= ENTRY_MEMO_SIZE:
                memo.clear()
            memo[key] = found
    best, best_cost = found
    if best_cost >= current - EPS:
        return None
    lt.set_entry(a, best)
    n, pa = lt.size, lt.pos[a]
    return current - best_cost, [a, lt.t[(pa - 1) % n], lt.t[(pa + 1) % n]]


def _to(lt: LocalTour, end: int, x: float, y: float) -> float:
    """Distance from end ``end`` to (x, y) (0 from the phantom), mm."""
    return 0.0 if end == lt.phantom else math.hypot(lt.x[end] - x, lt.y[end] - y)


def _reinsert(
    lt: LocalTour, a: int, near: list[int], removed: float
) -> tuple[float, list[int]] | None:
    """Or-opt of closed contour a next to a neighbour, re-choosing its entry point there.

    ``removed``: what taking a out of the tour saves, mm. The insertion edges p -> p+1 beside a
    neighbour are first bounded through a's enclosing circle; those left are scored against a's
    current entry and every ``stride``-th point (at most REINSERT_POINTS of them) in one numpy
    pass (so the move covers the plain Or-opt of a alone); the entry move later fine-tunes the
    entry among all points.
    """
    if removed <= EPS or lt.size < 4:
        return None
    n, pa, pos = lt.size, lt.pos[a], lt.pos
    cx, cy, radius = lt.circles[a]
    places, u, v, base = [], [], [], []
    for p in sorted({p % n for c in near for p in (pos[c], pos[c] - 1)} - {pa, (pa - 1) % n}):
        i, j = lt.end_out(p), lt.end_in(p + 1)
        dij = lt.d(i, j)
        # Lower bound over every point of a: via its circle's centre, less the radius each way.
        if _to(lt, i, cx, cy) + _to(lt, j, cx, cy) - 2.0 * radius - dij < removed - EPS:
            places.append(p)
            u.append(i)
            v.append(j)
            base.append(dij)
    if not places:
        return None
    count = lt.points[a].shape[1]
    index = np.append(np.arange(0, count, -(-count // REINSERT_POINTS)), lt.entry[a])
    pts = lt.points[a][:, index]
    cost = _legs(lt, pts, u) + _legs(lt, pts, v) - np.array(base)[:, None]
    e, k = np.unravel_index(int(cost.argmin()), cost.shape)
    if cost[e, k] >= removed - EPS:
        return None
    p = places[e]
    nodes = [a, lt.t[(pa - 1) % n], lt.t[(pa + 1) % n], lt.t[p], lt.t[(p + 1) % n]]
    lt.set_entry(a, int(index[k]))
    lt.or_move(pa, pa, p, flipped=False)
    return removed - float(cost[e, k]), nodes
