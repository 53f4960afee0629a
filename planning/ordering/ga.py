"""The paper's genetic algorithm baseline over contour centres, then its start-point rule.

Population 50, 100 generations (paper); fitness = cyclic centroid tour length S (mm); roulette
selection on 1 / S; sequential (one-point) crossover repaired into a permutation: the child keeps
parent A's cities before the cut, then the remaining cities in parent B's order; inversion mutation
(reverse a random stretch) with probability ``mutation`` per child (the paper names no operator
or rate: ours); elitism keeps the
``elite`` best. ``history`` holds the best S after each generation. Vectorised over the
population (no Python loop over individuals).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.distance import cdist

from planning.errors import OrderingError
from planning.ordering.aco_paper import cyclic_lengths
from planning.ordering.entry_rule import paper_solution
from planning.ordering.problem import OrderingProblem, Solution, check_float, check_int


def one_point_crossover(a: np.ndarray, b: np.ndarray, cuts: np.ndarray) -> np.ndarray:
    """Children (P, n): a[:cut] then the other cities in b's order (always a permutation)."""
    p, n = a.shape
    rows = np.arange(p)[:, None]
    pos_a = np.empty_like(a)
    pos_a[rows, a] = np.arange(n)[None, :]
    pos_b = np.empty_like(b)
    pos_b[rows, b] = np.arange(n)[None, :]
    in_prefix = pos_a < cuts[:, None]
    key = np.where(in_prefix, pos_a, n + pos_b)  # key per city
    return np.argsort(key, axis=1, kind="stable")


def invert(tours: np.ndarray, which: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Reverse a random stretch i..j of the rows of ``tours`` selected by ``which`` (vectorised)."""
    m, n = tours.shape
    i, j = np.sort(rng.integers(0, n, size=(2, m)), axis=0)
    j = np.where(which, j, i)  # rows not selected: empty stretch
    ar = np.arange(n)[None, :]
    inside = (ar >= i[:, None]) & (ar <= j[:, None])
    idx = np.where(inside, i[:, None] + j[:, None] - ar, ar)
    return np.take_along_axis(tours, idx, axis=1)


def solve_ga(
    problem: OrderingProblem,
    seed: int,
    population: int = 50,
    generations: int = 100,
    mutation: float = 0.2,
    elite: int = 2,
) -> Solution:
    """Paper GA over centres + the paper's start-point rule."""
    population = check_int("population", population, 2)
    generations = check_int("generations", generations, 1)
    mutation = check_float("mutation", mutation, 0.0, 1.0)
    elite = check_int("elite", elite, 0)
    if elite >= population:
        raise OrderingError(f"parameter elite ({elite}) must be smaller than population ({population})")
    rng = np.random.default_rng(seed)
    cities = problem.centroids()
    n = len(cities)
    dist = cdist(cities, cities)
    pop = np.argsort(rng.random((population, n)), axis=1)
    lengths = cyclic_lengths(dist, pop)
    history: list[float] = []
    for _ in range(generations):
        fit = 1.0 / np.maximum(lengths, 1e-12)
        parents = rng.choice(population, size=(population - elite, 2), p=fit / fit.sum())
        children = one_point_crossover(
            pop[parents[:, 0]], pop[parents[:, 1]], rng.integers(0, n + 1, size=population - elite)
        )
        children = invert(children, rng.random(len(children)) < mutation, rng)
        keep = np.argsort(lengths)[:elite]
        pop = np.vstack([pop[keep], children])
        lengths = cyclic_lengths(dist, pop)
        history.append(float(lengths.min()))
    return paper_solution(problem, pop[int(np.argmin(lengths))], history)
