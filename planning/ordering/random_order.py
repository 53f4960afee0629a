"""The paper's baseline (the "hand-taught" order): a random order.

Entries by nearest-point selection from the tool start (each contour entered at its point nearest
to where the tool is; an open contour at its nearer end), so the random baseline differs from the
other methods by its order only. ``history`` = the free travel (mm) of the one shuffle.
"""

from __future__ import annotations

import numpy as np

from planning.ordering.entry_rule import nearest_point_entries
from planning.ordering.problem import (
    OrderingProblem,
    Solution,
    check_int,
    free_travel_length,
    validate_problem,
)


def solve_random(problem: OrderingProblem, seed: int) -> Solution:
    """One seeded random order with nearest-point entries."""
    order = np.random.default_rng(seed).permutation(problem.n)
    entries, rev = nearest_point_entries(problem, order, problem.start)
    return Solution(order, entries, rev, [free_travel_length(problem, order, entries, rev)])


def random_baseline(problem: OrderingProblem, seed: int = 0, shuffles: int = 20) -> tuple[float, float]:
    """Mean and (population) standard deviation of the free travel (mm) of random orders.

    ``shuffles`` seeded random orders (seeds ``seed``, ``seed + 1``, ...), each with nearest-point
    entries from the tool start, as :func:`solve_random`: the paper's L_0.
    """
    validate_problem(problem)
    shuffles = check_int("shuffles", shuffles, 1)
    lengths = [solve_random(problem, seed + s).history[0] for s in range(shuffles)]  # its free travel
    return float(np.mean(lengths)), float(np.std(lengths))
