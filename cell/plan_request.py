"""Turn a submitted job plus the cell's planning defaults into a :class:`PlanRequest`.

Runs in the planner process: building the placement or the trajectory parameters may raise a
:class:`~planning.errors.PlanningError` (e.g. ``invalid_placement``), which becomes the job's error.
"""

from __future__ import annotations

from cell.jobs import JobSpec, RasterPicture, VectorPicture
from cell.settings import PlanningSection
from planning.contours import ExtractionOptions
from planning.pipeline import PlanRequest
from planning.placement import Placement
from planning.readers.options import DrawingOptions
from planning.trajectory import TrajectoryParams


def plan_request(spec: JobSpec, defaults: PlanningSection, robot: str) -> PlanRequest:
    """The planner's request for ``spec``; what the job leaves out comes from ``defaults``."""
    trajectory = TrajectoryParams(
        period_s=defaults.period_s,
        draw_speed_mm_s=spec.drawing_speed_mm_s or defaults.drawing_speed_mm_s,
        clearance_mm=defaults.clearance_mm if spec.clearance_mm is None else spec.clearance_mm,
        draw_height_mm=defaults.draw_height_mm,
    )
    common = dict(
        robot=robot,
        trajectory=trajectory,
        method=spec.method or defaults.method,
        seed=defaults.seed if spec.seed is None else spec.seed,
        start_mm=spec.start_mm,
        preview=spec.preview,
        return_to_start=defaults.return_to_start if spec.return_to_start is None else spec.return_to_start,
        extraction=ExtractionOptions(
            max_pixels=defaults.max_pixels, max_contours=defaults.max_contours, max_points=defaults.max_points
        ),
    )
    if isinstance(spec.picture, (RasterPicture, VectorPicture)):
        p = spec.picture
        place = spec.placement
        sized = place.width_mm is not None or place.mm_per_px is not None
        scale = place.scale or ("document" if p.format == "dxf" and not sized else "width")
        placement = Placement(
            width_mm=place.width_mm if sized else defaults.width_mm,
            mm_per_px=place.mm_per_px,
            origin_mm=place.origin_mm,
            y_up=place.y_up,
        )
        vector = dict(tolerance_mm=p.tolerance_mm, layers=None if p.layers is None else tuple(p.layers), scale=scale) \
            if isinstance(p, VectorPicture) else {}
        drawing = DrawingOptions(mode=p.mode, fill_spacing_mm=p.fill_spacing_mm, fill_angle_deg=p.fill_angle_deg, **vector)
        return PlanRequest(picture=p.data(), placement=placement, drawing=drawing, **common)
    return PlanRequest(polylines=spec.picture.polylines(), **common)
