"""The default: an improved ant colony on the real free travel (order + entries + directions).

1. Start: the greedy tour (nearest neighbour on entry points), *polished*: local search on the
   real objective (:mod:`local_search`: 2-opt, Or-opt, segment swap, and moves that re-choose a
   closed contour's entry point, alone or while re-inserting it elsewhere), then the exact DP over
   candidate entry points for that order plus entry refinement (:mod:`entry_dp`), repeated while
   it helps.
2. Colony, for ``iterations`` iterations (default :func:`default_iterations`: a count, not a
   time, so that a seeded plan repeats exactly on any machine; an optional ``time_budget_s``
   caps the wall time on top of it, at the cost of that reproducibility). Each iteration perturbs the best
   tour, repairs it with local search started from the perturbed contours only (don't-look bits
   off there: a repair costs little, not a full O(n) pass) and keeps the result if the free
   travel got shorter (iterated local search with the colony as its main perturbation):
   - every ``ant_every``-th iteration, *the ants* ruin and recreate: a random contour and its
     nearest contours in the plane (its candidate list; ``window`` contours at most) are taken
     out of the tour wherever they are; ``ants`` ants (all at once, one numpy step per contour) build a path
     through them from the seed's kept predecessor to its kept successor, an ant at an exit point
     choosing the next contour *and its entry state* (a candidate point of a closed contour,
     either end of an open one) with probability ~ tau^alpha * (1 / d)^beta, d the real leg
     length, tau the pheromone of the contour pair (MAX-MIN: normalised to [tau_min, 1], pairs
     off the neighbour lists at tau_min); the best ant's path is put back as one run;
   - the other iterations, a random *kick*: a double bridge on a short stretch (two adjacent
     segments of 1..``window`` contours swapped), which the ants' sequential paths cannot make.
   Pheromone evaporates by ``rho`` and is deposited on the best tour's pairs every iteration.
   Every ``dp_every`` iterations and at the end the entries are re-optimised for the whole order
   (DP) and the search re-polished from the contours whose entry changed.
3. The result is never longer than the greedy tour (every step only accepts improvements of it).

Measured on badge, logo, rand100 and rand500 (3 seeds each, equal CPU time): the alternation ends
shorter on average, and never far off, than ants alone (``ant_every=1``) or kicks alone.

``history``: best free travel (mm) after each colony iteration (the first value: after polish).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass

import numpy as np

from planning.errors import OrderingError
from planning.ordering.entry_dp import candidate_entries, improve_entries
from planning.ordering.greedy import greedy_order
from planning.ordering.local_search import (
    LocalTour,
    build_local_tour,
    local_search,
    neighbour_lists,
    read_tour,
)
from planning.ordering.problem import (
    OrderingProblem,
    Solution,
    check_float,
    check_int,
    exit_index,
    free_travel_length,
)

log = logging.getLogger(__name__)


def default_iterations(n: int) -> int:
    """Default colony iterations for ``n`` contours: 80 up to 100 contours, 100 at 200, 160 at
    500, 400 from 1,700 on. Measured on 2 cores: ~0.3 s at 200 and ~3 s at 2,000, within 0.6 %
    of the LKH-based reference on the bench's instances up to 500 (more iterations gained < 1 %)."""
    return int(min(400, max(80, 60 + 0.2 * n)))


@dataclass(frozen=True)
class _States:
    """Candidate entry states of every contour, padded to S: entry/exit (n, S, 2), index, valid."""

    entry_xy: np.ndarray
    exit_xy: np.ndarray
    index: np.ndarray
    valid: np.ndarray


def _candidate_states(problem: OrderingProblem, per_contour: int) -> _States:
    cands = [candidate_entries(c, per_contour) for c in problem.contours]
    s = max(len(c) for c in cands)
    n = problem.n
    entry_xy = np.zeros((n, s, 2))
    exit_xy = np.zeros((n, s, 2))
    index = np.zeros((n, s), dtype=np.int64)
    valid = np.zeros((n, s), dtype=bool)
    for i, (c, idx) in enumerate(zip(problem.contours, cands)):
        k = len(idx)
        index[i, :k] = idx
        valid[i, :k] = True
        entry_xy[i, :k] = c.points[idx]
        exit_xy[i, :k] = c.points[[exit_index(c, int(e)) for e in idx]]
    return _States(entry_xy, exit_xy, index, valid)


def _polish(
    problem: OrderingProblem, lt: LocalTour, length: float, neighbours: int,
    deadline: float, max_rounds: int,
) -> tuple[LocalTour, float]:
    """Alternate the exact entry DP (fixed order) and local search while it helps (never worse).

    ``lt`` must be a local optimum: the search after a DP starts from the contours whose entry it
    changed only (the others keep their don't-look bits). The neighbour lists are rebuilt after
    each DP: they depend on the entry points.
    """
    for _ in range(max_rounds):
        order, entries, _ = read_tour(problem, lt)
        new_entries, rev = improve_entries(problem, order, entries)
        new_length = free_travel_length(problem, order, new_entries, rev)
        if new_length >= length - 1e-9:
            break
        changed = [int(c) for c, old, new in zip(order, entries, new_entries) if old != new]
        lt = build_local_tour(problem, order, new_entries, rev)
        length = new_length - local_search(lt, neighbour_lists(lt, neighbours), changed)
        if time.perf_counter() > deadline:
            break
    return lt, length


def _edges_cost(lt: LocalTour, nodes: set[int], leaving: set[int]) -> float:
    """Length of the tour edges that touch ``nodes`` or leave a node of ``leaving``, mm."""
    n = lt.size
    starts = {(lt.pos[c] - 1) % n for c in nodes} | {lt.pos[c] for c in nodes | leaving}
    return sum(lt.d(lt.end_out(p), lt.end_in(p + 1)) for p in starts)


class _Colony:
    """Window-rebuilding ants over a :class:`LocalTour` (see the module docstring)."""

    def __init__(
        self, problem: OrderingProblem, lt: LocalTour, length: float, states: _States,
        neighbours: int, ants: int, window: int, ant_every: int, alpha: float, beta: float,
        rho: float, tau_min: float, rng: np.random.Generator,
    ) -> None:
        self.problem, self.lt, self.length, self.states = problem, lt, length, states
        self.ants, self.window, self.alpha, self.beta, self.rho = ants, window, alpha, beta, rho
        self.tau_min, self.rng = tau_min, rng
        self.near = neighbour_lists(lt, neighbours)
        self.iteration, self.ant_every = 0, ant_every
        size = lt.size
        self.near_arr = np.full((size, neighbours), -1, dtype=np.int64)
        for c, lst in enumerate(self.near):
            self.near_arr[c, : len(lst)] = lst
        self.tau = np.full((size, neighbours), tau_min)
        self._deposit()

    def _deposit(self) -> None:
        """MAX-MIN update on the best tour: evaporate, add rho on its pairs, clamp to [tau_min, 1]."""
        t = np.asarray(self.lt.t)
        succ = np.roll(t, -1)
        self.tau *= 1.0 - self.rho
        for a, b in ((t, succ), (succ, t)):
            r, k = np.nonzero(self.near_arr[a] == b[:, None])
            self.tau[a[r], k] += self.rho
        np.clip(self.tau, self.tau_min, 1.0, out=self.tau)

    def replace(self, lt: LocalTour, length: float) -> None:
        """Continue from a tour at least as good (e.g. after an entry DP), keeping the pheromone."""
        self.lt, self.length = lt, length

    def _pair_tau(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """Pheromone (len(rows), len(cols)) of the pairs rows x cols (tau_min off the lists)."""
        match = self.near_arr[rows][:, None, :] == cols[None, :, None]
        vals = np.where(match, self.tau[rows][:, None, :], 0.0).max(axis=2)
        return np.maximum(vals, self.tau_min)

    @property
    def can_iterate(self) -> bool:
        """Whether the tour is long enough for a window of >= 2 contours between fixed neighbours."""
        return min(self.window, self.lt.size - 3) >= 2

    def iterate(self) -> bool:
        """One iteration (ants every ``ant_every``-th, else a kick); True if the tour improved."""
        self.iteration += 1
        ants_turn = self.iteration % self.ant_every == 0
        trial, delta, active = self._ant_window() if ants_turn else self._kick()
        new_length = self.length + delta - local_search(trial, self.near, active)
        improved = new_length < self.length - 1e-9
        if improved:
            self.lt, self.length = trial, new_length
        self._deposit()
        return improved

    def _kick(self) -> tuple[LocalTour, float, list[int]]:
        """Double bridge on a short stretch: swap two adjacent segments of 1..window contours.

        Returns the kicked copy, its length change (mm) and the nodes at the six cut ends (only
        their don't-look bits are reset, so the repair costs little).
        """
        lt, n = self.lt, self.lt.size
        span = min(self.window, (n - 2) // 2)
        len1, len2 = (int(v) for v in self.rng.integers(1, span + 1, 2))
        i = int(self.rng.integers(0, n))
        j, k = (i + len1) % n, (i + len1 + len2) % n
        ends = [(lt.end_out(p), lt.end_in(p + 1)) for p in (i, j, k)]
        delta = (lt.d(ends[0][0], ends[1][1]) + lt.d(ends[2][0], ends[0][1])
                 + lt.d(ends[1][0], ends[2][1]) - sum(lt.d(u, v) for u, v in ends))
        active = [lt.t[p % n] for p in (i, i + 1, j, j + 1, k, k + 1)]
        trial = lt.copy()
        trial.swap_segments(i, j, k)
        return trial, delta, active

    def _ant_window(self) -> tuple[LocalTour, float, list[int]]:
        """Ruin and recreate by the ants: (new tour, length change mm, nodes to re-examine).

        The window is a random contour and its nearest contours *in the plane* (its candidate
        list), wherever they are in the tour: they are taken out, and the best ant's path through
        them is put back as one run after the seed's first kept predecessor.
        """
        lt, n = self.lt, self.lt.size
        seed = int(self.rng.integers(0, self.problem.n))
        window = [seed] + [c for c in self.near[seed] if c != self.problem.n]
        window = window[: min(self.window, n - 3)]
        removed = set(window)
        anchor = lt.pos[seed]
        while lt.t[anchor % n] in removed:
            anchor -= 1
        kept = [c for c in lt.t[anchor % n + 1 :] + lt.t[: anchor % n + 1] if c not in removed]
        before, after = kept[-1], kept[0]  # the run goes between them
        seq_nodes, seq_states, _ = self._construct(
            np.array(window), lt.end_out(lt.pos[before]), lt.end_in(lt.pos[after]), before)
        trial = lt.copy()
        for c, s in zip(seq_nodes, seq_states):
            self._set_state(trial, int(c), int(s))
        trial.t = [int(c) for c in seq_nodes] + kept
        for p, c in enumerate(trial.t):
            trial.pos[c] = p
        closing = {c for c in kept if lt.t[(lt.pos[c] + 1) % n] in removed}  # new successor
        delta = _edges_cost(trial, removed, closing) - _edges_cost(lt, removed, set())
        gaps = {lt.t[(lt.pos[c] + k) % n] for c in window for k in (-1, 1)} - removed
        return trial, delta, window + [before, after, *gaps]

    def _set_state(self, lt: LocalTour, c: int, s: int) -> None:
        """Give node c the candidate state s (closed: entry point; open: direction)."""
        st = self.states
        contour = self.problem.contours[c]
        if contour.closed:
            if lt.points[c] is not None:
                lt.set_entry(c, int(st.index[c, s]))
            lt.f[c] = 0
        else:
            lt.f[c] = 0 if st.index[c, s] == 0 else 1

    def _construct(
        self, nodes: np.ndarray, before_out: int, after_in: int, before: int
    ) -> tuple[np.ndarray, np.ndarray, float]:
        """All ants build a path through ``nodes`` from end ``before_out`` (of node ``before``)
        to end ``after_in``; returns the best ant's nodes, states and cost, mm."""
        lt, st, m, w = self.lt, self.states, self.ants, len(nodes)
        ent, ext, valid = st.entry_xy[nodes], st.exit_xy[nodes], st.valid[nodes]  # (w, S, ...)
        rows = np.concatenate([[before], nodes])
        tau_w = self._pair_tau(rows, nodes) ** self.alpha  # (w + 1, w)
        cur = np.tile([lt.x[before_out], lt.y[before_out]], (m, 1))
        prev_row = np.zeros(m, dtype=np.int64)
        allowed = np.ones((m, w), dtype=bool)
        cost = np.zeros(m)
        seq_n = np.empty((m, w), dtype=np.int64)
        seq_s = np.empty((m, w), dtype=np.int64)
        ants = np.arange(m)
        s_count = ent.shape[1]
        for step in range(w):
            dist = np.linalg.norm(ent[None] - cur[:, None, None, :], axis=3)  # (m, w, S)
            weight = (1.0 / (dist + 1e-6)) ** self.beta
            weight *= tau_w[prev_row][:, :, None] * (allowed[:, :, None] & valid[None])
            flat = weight.reshape(m, -1)
            cum = np.cumsum(flat, axis=1)
            pick = np.argmax(cum > (self.rng.random(m) * cum[:, -1])[:, None], axis=1)
            j, s = pick // s_count, pick % s_count
            cost += dist[ants, j, s]
            cur = ext[j, s]
            allowed[ants, j] = False
            prev_row = j + 1
            seq_n[:, step], seq_s[:, step] = nodes[j], s
        cost += np.linalg.norm(cur - [lt.x[after_in], lt.y[after_in]], axis=1)
        best = int(np.argmin(cost))
        return seq_n[best], seq_s[best], float(cost[best])


def solve_aco(
    problem: OrderingProblem,
    seed: int,
    time_budget_s: float | None = None,
    iterations: int | None = None,
    ants: int = 16,
    window: int = 10,
    ant_every: int = 2,
    alpha: float = 1.0,
    beta: float = 3.0,
    rho: float = 0.1,
    tau_min: float = 0.05,
    neighbours: int = 8,
    entry_candidates: int = 8,
    dp_every: int = 50,
) -> Solution:
    """Improved ACO on the real objective (see the module docstring).

    ``iterations``: colony iterations (default :func:`default_iterations`); ``time_budget_s``:
    an optional wall-time cap, s (None: none, and the run is exactly reproducible).
    """
    t0 = time.perf_counter()
    iterations = default_iterations(problem.n) if iterations is None else check_int(
        "iterations", iterations, 0)
    budget = math.inf if time_budget_s is None else check_float("time_budget_s", time_budget_s, 0.0)
    ants = check_int("ants", ants, 1)
    window = check_int("window", window, 2)
    ant_every = check_int("ant_every", ant_every, 1)
    alpha = check_float("alpha", alpha, 0.0)
    beta = check_float("beta", beta, 0.0)
    rho = check_float("rho", rho, 0.0, 1.0, low_open=True)
    tau_min = check_float("tau_min", tau_min, 0.0, 1.0, low_open=True)
    neighbours = check_int("neighbours", neighbours, 1)
    entry_candidates = check_int("entry_candidates", entry_candidates, 1)
    dp_every = check_int("dp_every", dp_every, 1)
    if tau_min >= 1.0:
        raise OrderingError("parameter tau_min must be below 1 (the normalised tau_max)")
    # Without a time cap nothing depends on time: the run is exactly reproducible.
    deadline = t0 + budget
    rng = np.random.default_rng(seed)
    order, entries, rev = greedy_order(problem)
    greedy_len = free_travel_length(problem, order, entries, rev)
    lt = build_local_tour(problem, order, entries, rev)
    length = greedy_len - local_search(lt, neighbour_lists(lt, neighbours))
    lt, length = _polish(problem, lt, length, neighbours, deadline, max_rounds=4)
    history = [length]
    states = _candidate_states(problem, entry_candidates)
    colony = _Colony(problem, lt, length, states, neighbours, ants, window, ant_every, alpha, beta,
                     rho, tau_min, rng)
    it = 0
    while colony.can_iterate and it < iterations and time.perf_counter() < deadline:
        colony.iterate()
        it += 1
        if it % dp_every == 0:
            colony.replace(*_polish(problem, colony.lt, colony.length, neighbours, deadline, 1))
        history.append(colony.length)
    lt, length = _polish(problem, colony.lt, colony.length, neighbours, math.inf, max_rounds=2)
    order, entries, rev = read_tour(problem, lt)
    history.append(length)
    log.debug("aco: n=%d greedy %.1f -> %.1f mm in %d iterations", problem.n, greedy_len, length, it)
    return Solution(order, entries, rev, history)
