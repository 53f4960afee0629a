"""Turn a submitted job plus the cell's planning defaults into a :class:`PlanRequest`.

Runs in the planner process: building the placement or the trajectory parameters may raise a
:class:`~planning.errors.PlanningError` (e.g. ``invalid_placement``, or ``trajectory_error`` for a
job's ``clearance_mm`` not above the cell's ``draw_height_mm``), which becomes the job's error.
A job field left out (None) takes the cell's value; a given one (never 0 for the speed: the job
schema refuses it) replaces it.
"""

from __future__ import annotations

from cell.jobs import JobSpec, RasterPicture, VectorPicture
from cell.settings import PlanningSection
from planning.contours import ExtractionOptions
from planning.kinematics import RobotModel
from planning.pipeline import PlanRequest
from planning.placement import Placement
from planning.readers.options import DrawingOptions


def plan_request(spec: JobSpec, defaults: PlanningSection, robot: str | RobotModel) -> PlanRequest:
    """The planner's request for ``spec``; what the job leaves out comes from ``defaults``."""
    job_level = {"draw_speed_mm_s": spec.drawing_speed_mm_s, "clearance_mm": spec.clearance_mm}
    trajectory = defaults.trajectory.with_(**{k: v for k, v in job_level.items() if v is not None})
    common = dict(
        robot=robot,
        trajectory=trajectory,
        method=defaults.method if spec.method is None else spec.method,
        seed=defaults.seed if spec.seed is None else spec.seed,
        start_mm=spec.start_mm,
        preview=spec.preview,
        return_to_start=defaults.return_to_start if spec.return_to_start is None else spec.return_to_start,
        extraction=ExtractionOptions.checked(
            max_pixels=defaults.max_pixels, max_contours=defaults.max_contours, max_points=defaults.max_points
        ),
    )
    if isinstance(spec.picture, (RasterPicture, VectorPicture)):
        p = spec.picture
        place = spec.placement
        sized = place.width_mm is not None or place.mm_per_px is not None
        default_scale = "document" if p.format == "dxf" and not sized else "width"
        scale = default_scale if place.scale is None else place.scale
        placement = Placement(
            width_mm=place.width_mm if sized else defaults.width_mm,
            mm_per_px=place.mm_per_px,
            origin_mm=place.origin_mm,
            y_up=place.y_up,
        )
        vector = dict(tolerance_mm=p.tolerance_mm, layers=None if p.layers is None else tuple(p.layers), scale=scale) \
            if isinstance(p, VectorPicture) else {}
        drawing = DrawingOptions.checked(
            mode=p.mode, fill_spacing_mm=p.fill_spacing_mm, fill_angle_deg=p.fill_angle_deg, **vector
        )
        return PlanRequest(picture=p.data(), placement=placement, drawing=drawing, **common)
    return PlanRequest(polylines=spec.picture.polylines(), **common)
