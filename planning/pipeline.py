"""The whole planner as one call: a picture (or polylines) in, a plan out.

Stages (each timed, in seconds, in :attr:`PlanResult.timings_s`):
``contours`` (picture -> contours in mm on the plane), ``ordering`` (drawing order and entry
points), then the trajectory stages once a robot is involved. Every stage raises a
:class:`~planning.errors.PlanningError` subclass on bad input; nothing here catches them.
"""

from __future__ import annotations

import json
import logging
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from planning.contour import Contour
from planning.contours import (
    ContourReport,
    ExtractionOptions,
    Polyline,
    contours_from_picture,
    contours_from_polylines,
)
from planning.errors import InvalidContoursError
from planning.ordering import OrderingProblem, Tour, random_baseline, solve
from planning.placement import Placement

log = logging.getLogger(__name__)

PLAN_FILE = "plan.json"


@dataclass(frozen=True)
class PlanRequest:
    """Everything one plan needs.

    Attributes:
        picture: PNG/JPEG bytes or a path; exclusive with ``polylines``.
        polylines: contours given directly, mm in the work-plane frame (see
            :func:`planning.contours.contours_from_polylines`); exclusive with ``picture``.
        placement: how a raster picture is scaled and placed on the plane.
        extraction: thresholding, filtering, simplification and size limits.
        method: ordering method (see :data:`planning.ordering.METHODS`).
        seed: random seed of the ordering method (plans are reproducible).
        start_mm: (x, y) mm in the plane frame where the tool starts; None = the plane origin.
        return_to_start: whether the free travel ends back at the start.
        random_shuffles: random orders averaged for the ``random_free_travel_mm`` baseline.
    """

    picture: bytes | str | os.PathLike[str] | None = None
    polylines: Sequence[Polyline] | None = None
    placement: Placement = field(default_factory=Placement)
    extraction: ExtractionOptions = field(default_factory=ExtractionOptions)
    method: str = "aco"
    seed: int = 0
    start_mm: tuple[float, float] | None = None
    return_to_start: bool = True
    random_shuffles: int = 20


@dataclass(frozen=True)
class PlanResult:
    """A finished plan: contours, their order, and what each stage measured."""

    request: PlanRequest
    contours: list[Contour]
    contour_report: ContourReport
    problem: OrderingProblem
    tour: Tour
    random_free_travel_mm: float
    timings_s: dict[str, float]

    def to_dict(self) -> dict[str, Any]:
        """The ``plan.json`` document (lengths mm, times s, plane frame)."""
        tour = self.tour.to_dict(self.problem)
        metrics = {
            **tour.pop("metrics"),
            "random_free_travel_mm": self.random_free_travel_mm,
            "draw_length_mm": float(sum(c.length_mm for c in self.contours)),
            "planning_time_s": float(sum(self.timings_s.values())),
            "stage_times_s": dict(self.timings_s),
        }
        return {
            "contours": [
                {"points": c.points.tolist(), "closed": bool(c.closed)} for c in self.contours
            ],
            **tour,
            "picture": self.contour_report.to_dict(),
            "metrics": metrics,
        }

    def summary(self) -> str:
        """A few human-readable lines about the plan."""
        r, m = self.contour_report, self.to_dict()["metrics"]
        w, h = r.picture_size_mm
        saved = 1.0 - m["free_travel_mm"] / m["random_free_travel_mm"] if m["random_free_travel_mm"] else 0.0
        dropped = ", ".join(f"{k} {v}" for k, v in sorted(r.dropped.items())) or "none"
        return "\n".join(
            [
                f"picture     {w:.1f} x {h:.1f} mm, {r.kept} contours ({r.found} found, dropped: {dropped}), "
                f"{r.total_points} points, {m['draw_length_mm']:.1f} mm to draw",
                f"ordering    {self.tour.method} seed {self.tour.seed}: free travel {m['free_travel_mm']:.1f} mm "
                f"vs random {m['random_free_travel_mm']:.1f} mm ({saved:.0%} shorter), "
                f"in {m['ordering_time_s']:.3f} s",
                f"planning    {m['planning_time_s']:.3f} s ("
                + ", ".join(f"{k} {v:.3f}" for k, v in self.timings_s.items())
                + ")",
            ]
        )


def _contours(request: PlanRequest) -> tuple[list[Contour], ContourReport]:
    if (request.picture is None) == (request.polylines is None):
        raise InvalidContoursError("give exactly one of a picture or polylines to plan")
    if request.picture is not None:
        return contours_from_picture(request.picture, request.placement, request.extraction)
    return contours_from_polylines(request.polylines, request.extraction)


def plan(request: PlanRequest) -> PlanResult:
    """Run every stage for ``request``; raises a :class:`PlanningError` on bad input."""
    timings: dict[str, float] = {}

    t0 = time.perf_counter()
    contours, report = _contours(request)
    timings["contours"] = time.perf_counter() - t0

    start = np.zeros(2) if request.start_mm is None else np.asarray(request.start_mm, dtype=float)
    problem = OrderingProblem(contours=contours, start=start, return_to_start=request.return_to_start)
    t0 = time.perf_counter()
    tour = solve(problem, method=request.method, seed=request.seed)
    timings["ordering"] = time.perf_counter() - t0
    random_mean, _ = random_baseline(problem, seed=request.seed, shuffles=request.random_shuffles)

    result = PlanResult(
        request=request,
        contours=contours,
        contour_report=report,
        problem=problem,
        tour=tour,
        random_free_travel_mm=float(random_mean),
        timings_s=timings,
    )
    log.info("planned %d contours with %s in %.3f s", len(contours), tour.method, sum(timings.values()))
    return result


def write_plan(result: PlanResult, out_dir: str | os.PathLike[str]) -> Path:
    """Write ``plan.json`` into ``out_dir`` (created if needed); returns its path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / PLAN_FILE
    path.write_text(json.dumps(result.to_dict(), indent=1))
    return path
