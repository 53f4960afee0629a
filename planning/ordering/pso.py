"""The paper's particle swarm baseline over contour centres, then its start-point rule.

50 particles, 100 iterations, c1 = c2 = 2 (paper); v = w v + c1 r1 (pbest - x) + c2 r2 (gbest - x)
over a random-key encoding: a particle is a vector of n reals and its tour is their argsort, so
every position is a valid permutation. The paper gives no inertia: ``w`` = 0.729 (Clerc);
velocities are clamped to +-``v_max`` (keys live in [0, 1]). Fitness = cyclic centroid tour
length S (mm); ``history`` holds the best S after each iteration. Vectorised over the swarm.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.distance import cdist

from planning.ordering.aco_paper import cyclic_lengths
from planning.ordering.entry_rule import paper_solution
from planning.ordering.problem import OrderingProblem, Solution, check_float, check_int


def solve_pso(
    problem: OrderingProblem,
    seed: int,
    particles: int = 50,
    iterations: int = 100,
    c1: float = 2.0,
    c2: float = 2.0,
    w: float = 0.729,
    v_max: float = 0.5,
) -> Solution:
    """Paper PSO (random keys) over centres + the paper's start-point rule."""
    particles = check_int("particles", particles, 1)
    iterations = check_int("iterations", iterations, 1)
    c1 = check_float("c1", c1, 0.0)
    c2 = check_float("c2", c2, 0.0)
    w = check_float("w", w, 0.0)
    v_max = check_float("v_max", v_max, 0.0, low_open=True)
    rng = np.random.default_rng(seed)
    cities = problem.centroids()
    n = len(cities)
    dist = cdist(cities, cities)
    x = rng.random((particles, n))
    v = rng.uniform(-v_max, v_max, size=(particles, n))
    f = cyclic_lengths(dist, np.argsort(x, axis=1))
    pbest, pbest_f = x.copy(), f.copy()
    g = int(np.argmin(f))
    gbest, gbest_f = x[g].copy(), float(f[g])
    history: list[float] = []
    for _ in range(iterations):
        r1, r2 = rng.random((2, particles, n))
        v = np.clip(w * v + c1 * r1 * (pbest - x) + c2 * r2 * (gbest - x), -v_max, v_max)
        x = x + v
        f = cyclic_lengths(dist, np.argsort(x, axis=1))
        better = f < pbest_f
        pbest[better], pbest_f[better] = x[better], f[better]
        g = int(np.argmin(pbest_f))
        if pbest_f[g] < gbest_f:
            gbest, gbest_f = pbest[g].copy(), float(pbest_f[g])
        history.append(gbest_f)
    return paper_solution(problem, np.argsort(gbest), history)
