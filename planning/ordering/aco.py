"""The default: an improved ant colony on the real free travel (order + entries + directions).

1. Start: the greedy tour (nearest neighbour on entry points), *polished*: 2-opt + Or-opt with
   neighbour lists on the real objective (:mod:`local_search`), then the exact DP over candidate
   entry points for that order plus entry refinement (:mod:`entry_dp`), repeated while it helps.
2. Colony, until the time budget (or ``iterations``) is spent: each iteration, ``ants`` ants
   rebuild one window of ``window`` consecutive contours of the best tour between its two fixed
   neighbours. All ants move at once (one numpy step per window contour): an ant at an exit point
   chooses the next contour *and its entry state* (a candidate point of a closed contour, either
   end of an open one) with probability ~ tau^alpha * (1 / d)^beta, d the real leg length, tau
   the pheromone of the contour pair (MAX-MIN: normalised to [tau_min, 1], pairs off the
   neighbour lists at tau_min). The best ant's window replaces the old one, local search repairs
   the region (don't-look bits off only there) and the result is kept if the free travel got
   shorter. Pheromone evaporates by ``rho`` and is deposited on the best tour's pairs every
   iteration. Every ``dp_every`` iterations and at the end the entries are re-optimised for the
   whole order (DP) and the search re-polished.
3. The result is never longer than the greedy tour (the colony only accepts improvements of it).

``history``: best free travel (mm) after each colony iteration (the first value: after polish).
"""

from __future__ import annotations

import logging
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


def default_time_budget(n: int) -> float:
    """Default wall-time budget for ``n`` contours, s (0.35 s at 200, ~2.6 s at 2000, <= 4 s)."""
    return min(4.0, 0.1 + 0.00125 * n)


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
    problem: OrderingProblem, order: np.ndarray, entries: np.ndarray, rev: np.ndarray,
    neighbours: int, deadline: float, max_rounds: int = 4,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Alternate local search (fixed entries) and the entry DP while it helps (never worse)."""
    best = free_travel_length(problem, order, entries, rev)
    for _ in range(max_rounds):
        lt = build_local_tour(problem, order, entries, rev)
        local_search(lt, neighbour_lists(lt, neighbours))
        o, e, r = read_tour(problem, lt)
        e, r = improve_entries(problem, o, e)
        length = free_travel_length(problem, o, e, r)
        if length >= best - 1e-9:
            break
        order, entries, rev, best = o, e, r, length
        if time.perf_counter() > deadline:
            break
    return order, entries, rev, best


class _Colony:
    """Window-rebuilding ants over a :class:`LocalTour` (see the module docstring)."""

    def __init__(
        self, problem: OrderingProblem, lt: LocalTour, length: float, states: _States,
        neighbours: int, ants: int, window: int, alpha: float, beta: float, rho: float,
        tau_min: float, rng: np.random.Generator,
    ) -> None:
        self.problem, self.lt, self.length, self.states = problem, lt, length, states
        self.ants, self.window, self.alpha, self.beta, self.rho = ants, window, alpha, beta, rho
        self.tau_min, self.rng, self.k = tau_min, rng, neighbours
        self.near = neighbour_lists(lt, neighbours)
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
        """Continue from a better tour (e.g. after an entry DP), keeping the pheromone."""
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
        """One colony iteration; True if the best tour improved."""
        lt, n = self.lt, self.lt.size
        start = self.problem.n
        w = min(self.window, n - 3)
        p0 = (lt.pos[start] + 1 + int(self.rng.integers(0, n - w - 2))) % n
        positions = [(p0 + 1 + k) % n for k in range(w)]
        nodes = np.array([lt.t[p] for p in positions])
        before_out = lt.end_out(p0)
        after_in = lt.end_in(p0 + w + 1)
        old_cost = sum(lt.d(lt.end_out(p), lt.end_in(p + 1)) for p in [p0] + positions)
        seq_nodes, seq_states, cost = self._construct(nodes, before_out, after_in, p0)
        trial = lt.copy()
        trial.x, trial.y, trial.entry = lt.x[:], lt.y[:], lt.entry[:]
        for p, c, s in zip(positions, seq_nodes, seq_states):
            self._set_state(trial, int(c), int(s))
            trial.t[p] = int(c)
            trial.pos[int(c)] = p
        active = list(nodes) + [lt.t[p0], lt.t[(p0 + w + 1) % n]]
        gain = local_search(trial, self.near, active)
        new_length = self.length - (old_cost - cost) - gain
        if new_length < self.length - 1e-9:
            self.lt, self.length = trial, new_length
            self._deposit()
            return True
        self._deposit()
        return False

    def _set_state(self, lt: LocalTour, c: int, s: int) -> None:
        """Give node c the candidate state s (closed: entry point; open: direction)."""
        st = self.states
        contour = self.problem.contours[c]
        if contour.closed:
            lt.entry[c] = int(st.index[c, s])
            lt.x[2 * c] = lt.x[2 * c + 1] = float(st.entry_xy[c, s, 0])
            lt.y[2 * c] = lt.y[2 * c + 1] = float(st.entry_xy[c, s, 1])
            lt.f[c] = 0
        else:
            lt.f[c] = 0 if st.index[c, s] == 0 else 1

    def _construct(
        self, nodes: np.ndarray, before_out: int, after_in: int, p0: int
    ) -> tuple[np.ndarray, np.ndarray, float]:
        """All ants rebuild the window at once; returns the best ant's nodes, states and cost, mm."""
        lt, st, m, w = self.lt, self.states, self.ants, len(nodes)
        ent, ext, valid = st.entry_xy[nodes], st.exit_xy[nodes], st.valid[nodes]  # (w, S, ...)
        rows = np.concatenate([[lt.t[p0]], nodes])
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
    alpha: float = 1.0,
    beta: float = 3.0,
    rho: float = 0.1,
    tau_min: float = 0.05,
    neighbours: int = 8,
    entry_candidates: int = 8,
    dp_every: int = 50,
) -> Solution:
    """Improved ACO on the real objective (see the module docstring); budget in seconds."""
    t0 = time.perf_counter()
    budget = default_time_budget(problem.n) if time_budget_s is None else check_float(
        "time_budget_s", time_budget_s, 0.0)
    if iterations is not None:
        iterations = check_int("iterations", iterations, 0)
    ants = check_int("ants", ants, 1)
    window = check_int("window", window, 2)
    alpha = check_float("alpha", alpha, 0.0)
    beta = check_float("beta", beta, 0.0)
    rho = check_float("rho", rho, 0.0, 1.0, low_open=True)
    tau_min = check_float("tau_min", tau_min, 0.0, 1.0, low_open=True)
    neighbours = check_int("neighbours", neighbours, 1)
    entry_candidates = check_int("entry_candidates", entry_candidates, 1)
    dp_every = check_int("dp_every", dp_every, 1)
    if tau_min >= 1.0:
        raise OrderingError("parameter tau_min must be below 1 (the normalised tau_max)")
    deadline = t0 + budget
    rng = np.random.default_rng(seed)
    order, entries, rev = greedy_order(problem)
    greedy_len = free_travel_length(problem, order, entries, rev)
    order, entries, rev, best = _polish(problem, order, entries, rev, neighbours, deadline)
    history = [best]
    states = _candidate_states(problem, entry_candidates)
    lt = build_local_tour(problem, order, entries, rev)
    colony = _Colony(problem, lt, best, states, neighbours, ants, window, alpha, beta, rho,
                     tau_min, rng)
    it = 0
    while colony.can_iterate and (
        (iterations is None and time.perf_counter() < deadline)
        or (iterations is not None and it < iterations)
    ):
        colony.iterate()
        it += 1
        if it % dp_every == 0:
            o, e, r = read_tour(problem, colony.lt)
            o, e, r, length = _polish(problem, o, e, r, neighbours, deadline, max_rounds=1)
            if length < colony.length - 1e-9:
                colony.replace(build_local_tour(problem, o, e, r), length)
        history.append(colony.length)
    o, e, r = read_tour(problem, colony.lt)
    o, e, r, length = _polish(problem, o, e, r, neighbours, deadline + 1e9, max_rounds=2)
    if length <= best:
        order, entries, rev, best = o, e, r, length
    history.append(best)
    log.debug("aco: n=%d greedy %.1f -> %.1f mm in %d iterations", problem.n, greedy_len, best, it)
    return Solution(order, entries, rev, history)
