"""The ordering stage's random baseline, computed on the second core while the tour is solved
(planning/pipeline.py): the same value as computed in the process, a lost worker's share computed
here, and a failed solve that leaves no worker behind."""

from __future__ import annotations

import logging
import os

import numpy as np
import pytest

import planning.pipeline as pipeline
from planning.contours import contours_from_polylines
from planning.errors import OrderingError
from planning.forked import Forked, second_core
from planning.ordering import OrderingProblem, random_baseline
from planning.pipeline import BASELINE_FORK_MIN, PlanRequest, plan

RINGS = [
    np.c_[cx + r * np.cos(a), cy + r * np.sin(a)]
    for cx, cy, r in np.random.default_rng(5).uniform([-50, -50, 1], [50, 50, 4], (40, 3))
    for a in [np.linspace(0.0, 2 * np.pi, 24, endpoint=False)]
]
"""40 rings of 1-4 mm radius scattered over 100 x 100 mm: 40 x 20 shuffles, over the fork's bar."""


@pytest.fixture()
def forks(monkeypatch) -> list[Forked]:
    """Every worker the pipeline forks (the real ones, recorded)."""
    made: list[Forked] = []

    def recording(fn, *args):
        made.append(Forked(fn, *args))
        return made[-1]

    monkeypatch.setattr(pipeline, "Forked", recording)
    return made


def problem_and_request() -> tuple[OrderingProblem, PlanRequest]:
    request = PlanRequest(polylines=RINGS, robot="paper-arm")
    contours, _ = contours_from_polylines(RINGS, request.extraction)
    return OrderingProblem(contours=contours, start=np.zeros(2), return_to_start=True), request


def test_the_baseline_beside_the_solve_is_the_one_computed_here(forks) -> None:
    assert second_core() and len(RINGS) * PlanRequest().random_shuffles >= BASELINE_FORK_MIN
    result = plan(PlanRequest(polylines=RINGS, robot="paper-arm"))
    assert len(forks) == 1
    here = random_baseline(result.problem, seed=result.request.seed, shuffles=result.request.random_shuffles)[0]
    assert result.random_free_travel_mm == here
    assert result.validation.passed
    with pytest.raises(ChildProcessError):
        os.waitpid(forks[0].pid, os.WNOHANG)  # reaped


def test_a_lost_baseline_worker_is_made_up_for_here(forks, monkeypatch, caplog) -> None:
    problem, request = problem_and_request()
    parent = os.getpid()
    real = pipeline.random_baseline

    def dies_in_the_child(*args, **kwargs):
        if os.getpid() != parent:
            os._exit(3)  # killed, no result
        return real(*args, **kwargs)

    monkeypatch.setattr(pipeline, "random_baseline", dies_in_the_child)
    with caplog.at_level(logging.WARNING, logger=pipeline.__name__):
        tour, mean = pipeline._tour_and_baseline(problem, request)
    assert len(forks) == 1 and "forked random baseline lost" in caplog.text
    assert mean == real(problem, seed=request.seed, shuffles=request.random_shuffles)[0]
    assert len(tour.order) == problem.n


def test_a_failed_solve_is_the_error_and_leaves_no_worker(forks, monkeypatch) -> None:
    problem, request = problem_and_request()

    def fails(*args, **kwargs):
        raise OrderingError("no tour today")

    monkeypatch.setattr(pipeline, "solve", fails)
    with pytest.raises(OrderingError, match="no tour today"):
        pipeline._tour_and_baseline(problem, request)
    assert len(forks) == 1
    with pytest.raises(ChildProcessError):
        os.waitpid(forks[0].pid, os.WNOHANG)  # killed and reaped


def test_a_small_job_does_not_fork(forks) -> None:
    result = plan(PlanRequest(polylines=RINGS[:3], robot="paper-arm"))
    assert forks == [] and result.random_free_travel_mm == random_baseline(result.problem, seed=0, shuffles=20)[0]
