"""Contour ordering: which contour to draw next, where to enter it, which way round.

``solve(problem, method, seed, **params) -> Tour``. Methods (all seeded and reproducible):

- ``random``: the paper's baseline, a random order with nearest-point entries.
- ``aco-paper``: the paper's ant colony over centres + its start-point rule.
- ``ga``, ``pso``: the paper's comparison methods over centres + the same rule.
- ``greedy``: nearest neighbour on the real entry points.
- ``aco`` (default): improved ant colony on the real free travel (order, entries, directions).

Units: mm, s.
"""

from __future__ import annotations

import inspect
import logging
import time
from collections.abc import Callable, Mapping
from types import MappingProxyType
from typing import Any

from planning.errors import OrderingError
from planning.ordering.aco import solve_aco
from planning.ordering.aco_paper import solve_aco_paper
from planning.ordering.ga import solve_ga
from planning.ordering.greedy import solve_greedy
from planning.ordering.problem import (
    OrderingProblem,
    Solution,
    Tour,
    centroid_path_length,
    free_travel_length,
    make_tour,
    validate_problem,
)
from planning.ordering.pso import solve_pso
from planning.ordering.random_order import random_baseline, solve_random

log = logging.getLogger(__name__)

DEFAULT_METHOD = "aco"

_IMPLEMENTATIONS: dict[str, Callable[..., Solution]] = {
    "random": solve_random,
    "aco-paper": solve_aco_paper,
    "ga": solve_ga,
    "pso": solve_pso,
    "greedy": solve_greedy,
    "aco": solve_aco,
}


def _runner(name: str, impl: Callable[..., Solution]) -> Callable[..., Tour]:
    accepted = [p for p in inspect.signature(impl).parameters if p not in ("problem", "seed")]

    def run(problem: OrderingProblem, seed: int = 0, **params: Any) -> Tour:
        validate_problem(problem)
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise OrderingError(f"seed must be a non-negative integer, got {seed!r}")
        unknown = sorted(set(params) - set(accepted))
        if unknown:
            raise OrderingError(
                f"method {name!r} has no parameter {', '.join(unknown)}; "
                f"accepted: {', '.join(accepted) or 'none'}"
            )
        t0 = time.perf_counter()
        sol = impl(problem, seed, **params)
        tour = make_tour(problem, name, seed, sol, time.perf_counter() - t0)
        log.info("%s: %d contours, free travel %.1f mm in %.3f s", name, problem.n,
                 tour.free_travel_mm, tour.runtime_s)
        return tour

    run.__name__ = f"solve_{name.replace('-', '_')}"
    run.__doc__ = impl.__doc__
    return run


METHODS: Mapping[str, Callable[..., Tour]] = MappingProxyType(
    {name: _runner(name, impl) for name, impl in _IMPLEMENTATIONS.items()}
)
"""Every method by name: ``METHODS[name](problem, seed=0, **params) -> Tour``."""


def solve(problem: OrderingProblem, method: str = DEFAULT_METHOD, seed: int = 0, **params: Any) -> Tour:
    """Order the contours of ``problem`` with ``method``; raises OrderingError on bad input."""
    if method not in METHODS:
        raise OrderingError(f"unknown ordering method {method!r}; choose one of {', '.join(METHODS)}")
    return METHODS[method](problem, seed, **params)


__all__ = [
    "DEFAULT_METHOD",
    "METHODS",
    "OrderingProblem",
    "Tour",
    "centroid_path_length",
    "free_travel_length",
    "random_baseline",
    "solve",
]
