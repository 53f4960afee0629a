"""The paper's ant colony over contour centres, exactly as specified, then its start-point rule.

- m ants on random cities, pheromone tau_ij = Q everywhere at start;
- ant at i moves to allowed j (tabu list) with P_ij ~ tau_ij^alpha * eta_ij^beta, eta = 1/d_ij,
  by roulette wheel;
- ant-cycle update after all ants finish: tau <- (1 - rho) tau + rho * Delta,
  Delta_ij = sum over ants using edge ij (either direction) of Q / L_k;
- keep the best tour over the iterations.

Tours are cyclic over the centres (the paper's S, without the tool start); ``history`` holds the
best S (mm) after each iteration. Vectorised: one Python loop over construction steps, every ant
at once.
"""

from __future__ import annotations

import logging

import numpy as np
from scipy.spatial.distance import cdist

from planning.ordering.entry_rule import paper_solution
from planning.ordering.problem import OrderingProblem, Solution, check_float, check_int

log = logging.getLogger(__name__)


def cyclic_lengths(dist: np.ndarray, tours: np.ndarray) -> np.ndarray:
    """Closed-tour length of each row of ``tours`` (m, n) over the matrix ``dist``, mm."""
    return dist[tours, np.roll(tours, -1, axis=1)].sum(axis=1)


def pheromone_update(
    tau: np.ndarray, tours: np.ndarray, lengths: np.ndarray, rho: float, q: float
) -> np.ndarray:
    """Ant-cycle update: (1 - rho) tau + rho * Delta, Delta_ij = sum_k Q / L_k over ants using ij.

    Symmetric: an ant using i->j deposits on both ij and ji. Returns a new matrix.
    """
    delta = np.zeros_like(tau)
    a = tours.reshape(-1)
    b = np.roll(tours, -1, axis=1).reshape(-1)
    w = np.repeat(q / lengths, tours.shape[1])
    np.add.at(delta, (a, b), w)
    np.add.at(delta, (b, a), w)
    return (1.0 - rho) * tau + rho * delta


def construct(
    weights: np.ndarray, starts: np.ndarray, rng: np.random.Generator
) -> np.ndarray:
    """Roulette-wheel tours of all ants at once: (m, n) city indices.

    ``weights`` (n, n) = tau^alpha * eta^beta; ``starts`` (m,) the ants' first cities.
    """
    m, n = len(starts), weights.shape[0]
    tours = np.empty((m, n), dtype=np.int64)
    tours[:, 0] = starts
    allowed = np.ones((m, n), dtype=bool)
    rows = np.arange(m)
    allowed[rows, starts] = False
    cur = starts
    for step in range(1, n):
        w = weights[cur] * allowed  # (m, n)
        cum = np.cumsum(w, axis=1)
        total = cum[:, -1]
        r = rng.random(m) * total
        nxt = np.argmax(cum > r[:, None], axis=1)
        # Degenerate rows (all weights underflowed to 0): take the first allowed city.
        dead = total <= 0.0
        if np.any(dead):
            nxt[dead] = np.argmax(allowed[dead], axis=1)
        tours[:, step] = nxt
        allowed[rows, nxt] = False
        cur = nxt
    return tours


def solve_aco_paper(
    problem: OrderingProblem,
    seed: int,
    ants: int = 50,
    iterations: int = 100,
    alpha: float = 1.0,
    beta: float = 5.0,
    rho: float = 0.1,
    q: float = 1.0,
) -> Solution:
    """Paper ACO (Table 2 defaults) over centres + the paper's start-point rule."""
    ants = check_int("ants", ants, 1)
    iterations = check_int("iterations", iterations, 1)
    alpha = check_float("alpha", alpha, 0.0)
    beta = check_float("beta", beta, 0.0)
    rho = check_float("rho", rho, 0.0, 1.0, low_open=True)
    q = check_float("q", q, 0.0, low_open=True)
    rng = np.random.default_rng(seed)
    cities = problem.centroids()
    n = len(cities)
    dist = cdist(cities, cities)
    with np.errstate(divide="ignore"):
        eta = np.where(dist > 0, 1.0 / np.maximum(dist, 1e-300), 0.0)
    # Coincident centres: make them the most attractive pair instead of unreachable.
    eta[(dist == 0) & ~np.eye(n, dtype=bool)] = 1.0 / max(float(dist[dist > 0].min(initial=1.0)), 1e-9)
    eta_b = eta**beta
    tau = np.full((n, n), q)
    best_tour = np.arange(n)
    best_len = np.inf
    history: list[float] = []
    for _ in range(iterations):
        tours = construct(tau**alpha * eta_b, rng.integers(0, n, size=ants), rng)
        lengths = cyclic_lengths(dist, tours)
        k = int(np.argmin(lengths))
        if lengths[k] < best_len:
            best_len, best_tour = float(lengths[k]), tours[k].copy()
        tau = pheromone_update(tau, tours, np.maximum(lengths, 1e-12), rho, q)
        history.append(best_len)
    log.debug("aco-paper: n=%d best centroid tour %.1f mm", n, best_len)
    return paper_solution(problem, best_tour, history)
