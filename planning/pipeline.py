"""The whole planner as one call: a picture (or polylines) in, a validated plan out.

Stages (each timed, in seconds, in :attr:`PlanResult.timings_s`): ``contours`` (picture ->
contours in mm on the work plane), ``ordering`` (drawing order and entry points, and the random
orders the plan's ``random_free_travel_mm`` averages),
``trajectory`` (splines, IK, quintic B-splines, Ruckig transitions: one joint trajectory at the
servo period) and ``validation`` (the gate: a plan whose report did not pass is never streamed).
:attr:`PlanResult.cpu_s` has each stage's CPU time (this process and the trajectory stage's
forked worker), which other work on the cores does not inflate. Every stage raises a
:class:`~planning.errors.PlanningError` subclass on bad input; the
validation verdict is returned, not raised (:meth:`PlanResult.require_valid` raises it). Any other
exception is a bug and leaves :func:`plan` as a :class:`~planning.internal.InternalError` naming
the stage (``robot`` for loading the robot model, then the four above) and, in the trajectory
stage, the contour.
"""

from __future__ import annotations

import importlib.util
import json
import logging
import os
import resource
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from planning.contour import Contour
from planning.contours import (
    ContourReport,
    ExtractionOptions,
    Polyline,
    contours_from_polylines,
)
from planning.defaults import OFFLINE_ROBOT
from planning.errors import InvalidContoursError, ValidationFailedError
from planning.forked import Forked, ForkedWorkerError, second_core
from planning.internal import where
from planning.kinematics import Kinematics, RobotModel, load_robot
from planning.ordering import OrderingProblem, Tour, random_baseline, solve
from planning.placement import Placement
from planning.readers.dispatch import contours_from_drawing
from planning.readers.options import DrawingOptions
from planning.trajectory import Trajectory, TrajectoryParams, build_trajectory
from planning.validation import ValidationReport, validate
from planning.workplane import WorkPlane

log = logging.getLogger(__name__)

PLAN_FILE = "plan.json"
TRAJECTORY_FILE = "trajectory.csv"


@dataclass(frozen=True)
class PlanRequest:
    """Everything one plan needs.

    Attributes:
        picture: PNG/JPEG, SVG or DXF bytes or a path; exclusive with ``polylines``.
        polylines: contours given directly, mm in the work-plane frame (see
            :func:`planning.contours.contours_from_polylines`); exclusive with ``picture``.
        placement: how a raster picture is scaled and placed on the plane.
        extraction: thresholding, filtering, simplification and size limits.
        drawing: raster mode (outline, centerline, fill), vector tolerance, DXF layers, scale.
        method: ordering method (see :data:`planning.ordering.METHODS`).
        seed: random seed of the ordering method (plans are reproducible).
        start_mm: (x, y) mm in the plane frame the tool starts above (at the clearance height:
            the trajectory's first state); None = at home (the ordering then starts from the
            point of the plane below the home pose).
        return_to_start: whether the trajectory ends back at its start state (else at rest
            at the clearance height above the last contour's exit).
        random_shuffles: random orders averaged for the ``random_free_travel_mm`` baseline.
        robot: a loaded robot model, or a robot preset (``config/robots/``) or robot TOML path
            to load (:func:`planning.kinematics.load_robot`).
        work_plane: where the picture's plane lies in the robot base frame; None = the robot's
            default work plane.
        preview: plan the whole job in the air: on the work plane lifted by the clearance height
            along its normal (the same motion shifted, every stage and the validation on it).
        trajectory: drawing speed, heights, Cartesian limits and the other trajectory settings.
    """

    picture: bytes | str | os.PathLike[str] | None = None
    polylines: Sequence[Polyline] | None = None
    placement: Placement = field(default_factory=Placement)
    extraction: ExtractionOptions = field(default_factory=ExtractionOptions)
    drawing: DrawingOptions = field(default_factory=DrawingOptions)
    method: str = "aco"
    seed: int = 0
    start_mm: tuple[float, float] | None = None
    return_to_start: bool = True
    random_shuffles: int = 20
    robot: str | RobotModel = OFFLINE_ROBOT
    work_plane: WorkPlane | None = None
    preview: bool = False
    trajectory: TrajectoryParams = field(default_factory=TrajectoryParams)


@dataclass(frozen=True)
class PlanResult:
    """A finished plan: contours, their order, the trajectory, its validation and timings."""

    request: PlanRequest
    robot: RobotModel
    work_plane: WorkPlane
    contours: list[Contour]
    contour_report: ContourReport
    problem: OrderingProblem
    tour: Tour
    random_free_travel_mm: float
    trajectory: Trajectory
    validation: ValidationReport
    timings_s: dict[str, float]
    cpu_s: dict[str, float] = field(default_factory=dict)

    def require_valid(self) -> None:
        """Raise :class:`ValidationFailedError` unless the plan passed validation."""
        if not self.validation.passed:
            counts = ", ".join(f"{k} {v}" for k, v in sorted(self.validation.failure_counts.items()))
            raise ValidationFailedError(
                f"the plan failed validation ({counts}); it is never streamed", self.validation
            )

    def to_dict(self, trajectory_file: str | None = None) -> dict[str, Any]:
        """The ``plan.json`` document (lengths mm, angles rad, times s; plane and base frames)."""
        tour = self.tour.to_dict(self.problem)
        params = self.request.trajectory
        traj = self.trajectory.summary()
        metrics = {
            **tour.pop("metrics"),
            "random_free_travel_mm": self.random_free_travel_mm,
            "draw_length_mm": float(sum(c.length_mm for c in self.contours)),
            "cycle_time_s": traj.pop("cycle_time_s"),
            "draw_time_s": traj.pop("draw_time_s"),
            "transit_time_s": traj.pop("transit_time_s"),
            "planning_time_s": float(sum(self.timings_s.values())),
            "stage_times_s": dict(self.timings_s),
            "stage_cpu_s": dict(self.cpu_s),
            "max_deviation_mm": self.validation.max_deviation_mm,
            "limit_usage": self.validation.limit_usage,
            "smoothness": traj.pop("smoothness"),
            "slowed_contours": traj.pop("slowed_contours"),
        }
        robot = self.robot.to_dict()
        return {
            "contours": [
                {"points": c.points.tolist(), "closed": bool(c.closed)} for c in self.contours
            ],
            **tour,
            "picture": self.contour_report.to_dict(),
            "robot": robot,
            "tool_offset_mm": robot.pop("tool_offset_mm"),
            "work_plane": self.work_plane.to_dict(),
            "preview_lift_mm": params.clearance_mm if self.request.preview else None,
            "draw_height_mm": params.draw_height_mm,
            "clearance_mm": params.clearance_mm,
            "period_s": self.trajectory.period_s,
            "draw_speed_mm_s": params.draw_speed_mm_s,
            "trajectory_params": params.model_dump(mode="json"),
            "metrics": metrics,
            "validation": self.validation.to_dict(),
            "trajectory": traj,
            "trajectory_file": trajectory_file,
        }

    def summary(self) -> str:
        """A few human-readable lines about the plan."""
        r, m = self.contour_report, self.to_dict()["metrics"]
        w, h = r.picture_size_mm
        saved = 1.0 - m["free_travel_mm"] / m["random_free_travel_mm"] if m["random_free_travel_mm"] else 0.0
        dropped = ", ".join(f"{k} {v}" for k, v in sorted(r.dropped.items())) or "none"
        v = self.validation
        usage = max(max(row) for row in v.limit_usage.values()) if v.limit_usage else float("nan")
        return "\n".join(
            [
                f"picture     {w:.1f} x {h:.1f} mm, {r.kept} contours ({r.found} found, dropped: {dropped}), "
                f"{r.total_points} points, {m['draw_length_mm']:.1f} mm to draw",
                f"ordering    {self.tour.method} seed {self.tour.seed}: free travel {m['free_travel_mm']:.1f} mm "
                f"vs random {m['random_free_travel_mm']:.1f} mm ({saved:.0%} shorter), "
                f"in {m['ordering_time_s']:.3f} s",
                f"trajectory  {self.robot.name}: cycle {m['cycle_time_s']:.1f} s (drawing "
                f"{m['draw_time_s']:.1f} s, moves {m['transit_time_s']:.1f} s), "
                f"{self.trajectory.t.size} setpoints at {self.trajectory.period_s * 1e3:.0f} ms, "
                f"{len(m['slowed_contours'])} contours slowed to fit the joint limits",
                f"validation  {'passed' if v.passed else 'FAILED'}: max deviation "
                f"{v.max_deviation_mm:.3f} mm, highest limit usage {usage:.0%}"
                + ("" if v.passed else f", failures {dict(v.failure_counts)}"),
                f"planning    {m['planning_time_s']:.3f} s ("
                + ", ".join(f"{k} {t:.3f}" for k, t in self.timings_s.items())
                + ")",
            ]
        )


def _contours(request: PlanRequest) -> tuple[list[Contour], ContourReport]:
    if (request.picture is None) == (request.polylines is None):
        raise InvalidContoursError("give exactly one of a picture or polylines to plan")
    if request.picture is not None:
        return contours_from_drawing(request.picture, request.placement, request.extraction, request.drawing)
    return contours_from_polylines(request.polylines, request.extraction)


def home_point_on_plane(kinematics: Kinematics, home_q: np.ndarray, work_plane: WorkPlane) -> np.ndarray:
    """(x, y) mm in the plane frame of the tool centre point at ``home_q``, projected on the plane."""
    tcp = kinematics.fk(home_q)[:3, 3]
    return work_plane.to_plane(tcp[None, :])[0, :2]


def cpu_time_s() -> float:
    """CPU seconds used so far by this process and its reaped children (the trajectory stage's
    forked worker), s (getrusage: microseconds, where os.times counts clock ticks)."""
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


BASELINE_FORK_MIN = 600
"""Contours x random shuffles from which the random baseline is computed on the second core while
the tour is solved: about 10 ms of work (14 us per contour and shuffle, measured on the logo),
what a fork and its result's way back cost."""


def _tour_and_baseline(problem: OrderingProblem, request: PlanRequest) -> tuple[Tour, float]:
    """The tour, and the mean free travel (mm) of the random baseline, computed on the second core
    while the tour is solved where that pays (:data:`BASELINE_FORK_MIN`, :func:`second_core`); the
    same values, and the same first error (the solve's), either way."""
    def baseline() -> float:
        return random_baseline(problem, seed=request.seed, shuffles=request.random_shuffles)[0]

    beside = Forked(baseline) if problem.n * request.random_shuffles >= BASELINE_FORK_MIN and second_core() else None
    try:
        tour = solve(problem, method=request.method, seed=request.seed)
    except BaseException:
        if beside is not None:
            beside.abandon()
        raise
    if beside is not None:
        try:
            return tour, beside.result()
        except ForkedWorkerError as exc:
            log.warning("forked random baseline lost (%s); computing it here", exc)
    return tour, baseline()


@contextmanager
def _stage(name: str, wall: dict[str, float], cpu: dict[str, float]) -> Iterator[None]:
    """Run one stage under :func:`planning.internal.where` ``name``; record its wall and CPU
    time, s (also when it raises)."""
    t0, c0 = time.perf_counter(), cpu_time_s()
    try:
        with where(name):
            yield
    finally:
        wall[name] = time.perf_counter() - t0
        cpu[name] = cpu_time_s() - c0


def plan(request: PlanRequest) -> PlanResult:
    """Run every stage for ``request``.

    Raises:
        PlanningError: bad input or an impossible job (its ``code`` says which).
        InternalError: a bug, with the stage and contour it happened in.
    """
    timings: dict[str, float] = {}
    cpu: dict[str, float] = {}
    with where("robot"):
        robot = request.robot if isinstance(request.robot, RobotModel) else load_robot(request.robot)
        kinematics = Kinematics(robot)
        work_plane = request.work_plane or robot.default_work_plane
        if request.preview:
            work_plane = work_plane.lifted(request.trajectory.clearance_mm)

    with _stage("contours", timings, cpu):
        contours, report = _contours(request)

    with _stage("ordering", timings, cpu):
        if request.start_mm is None:
            start = home_point_on_plane(kinematics, robot.home_q, work_plane)
        else:
            start = np.asarray(request.start_mm, dtype=float)
        problem = OrderingProblem(contours=contours, start=start, return_to_start=request.return_to_start)
        tour, random_mean = _tour_and_baseline(problem, request)

    with _stage("trajectory", timings, cpu):
        trajectory = build_trajectory(
            contours, tour, kinematics, work_plane, request.trajectory, robot.home_q,
            start_mm=request.start_mm, return_to_start=request.return_to_start,
        )

    with _stage("validation", timings, cpu):
        validation = validate(
            trajectory, kinematics, robot.limits, contours, tour, work_plane, request.trajectory
        )

    result = PlanResult(
        request=request,
        robot=robot,
        work_plane=work_plane,
        contours=contours,
        contour_report=report,
        problem=problem,
        tour=tour,
        random_free_travel_mm=float(random_mean),
        trajectory=trajectory,
        validation=validation,
        timings_s=timings,
        cpu_s=cpu,
    )
    log.info(
        "planned %d contours on %s in %.3f s: cycle %.1f s, validation %s",
        len(contours), robot.name, sum(timings.values()), trajectory.cycle_time_s,
        "passed" if validation.passed else "FAILED",
    )
    return result


def write_plan(result: PlanResult, out_dir: str | os.PathLike[str], plots: bool = True) -> Path:
    """Write ``plan.json`` and ``trajectory.csv`` (and the PNG plots when matplotlib is
    installed and ``plots``) into ``out_dir`` (created if needed); returns plan.json's path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    result.trajectory.to_csv(out / TRAJECTORY_FILE)
    path = out / PLAN_FILE
    path.write_text(json.dumps(result.to_dict(trajectory_file=TRAJECTORY_FILE), indent=1))
    if plots:
        write_plots(result, out)
    return path


def write_plots(result: PlanResult, out: Path) -> list[Path]:
    """The paper's figures as PNG in ``out``: joint motion (Fig. 11), tool path, order and
    convergence (Figs. 8-9). Returns the files written; none without matplotlib."""
    if importlib.util.find_spec("matplotlib") is None:
        log.info("matplotlib is not installed: no plots written")
        return []
    from planning.plots.ordering import plot_convergence, plot_order
    from planning.plots.trajectory import plot_joint_motion, plot_tool_path

    kinematics = Kinematics(result.robot)
    method = result.tour.method
    written = [out / "joints.png", out / "tool_path.png", out / "order.png", out / "convergence.png"]
    plot_joint_motion(result.trajectory, written[0])
    plot_tool_path(result.trajectory, kinematics, result.work_plane, written[1])
    plot_order(result.problem, {method: result.tour}, written[2])
    plot_convergence({method: result.tour.history}, written[3])
    return written
