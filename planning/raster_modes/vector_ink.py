"""Centre lines and fills of vector drawings: their closed shapes rendered as ink, then the
raster modes.

A filled SVG shape (text converted to outlines, a logo) has an area but no centre line; the
closed contours of a drawing, already placed on the plane, are filled into a mask of
``RASTER_MM_PER_PX`` pixels, each SVG element by its own fill rule (:mod:`.winding`: a glyph's
counters stay holes, overlapping elements are united; a DXF's closed outlines fill even-odd) (coarser if the drawing would
exceed ``ExtractionOptions.max_pixels``), and :mod:`.centerline` or :mod:`.fill` runs on it with a
placement that maps the mask back onto the same place. Open strokes, and closed paths an SVG
only strokes (a circle drawn with ``fill="none"``), are already lines: they are kept as they are.
"""

from __future__ import annotations

import logging
import math

import numpy as np

from planning.contour import Contour
from planning.contours import ContourReport, ExtractionOptions, check_limits
from planning.errors import NoContoursError
from planning.placement import Placement
from planning.raster_modes.winding import FillRule, paint
from planning.readers.options import DrawingOptions

log = logging.getLogger(__name__)

RASTER_MM_PER_PX = 0.05
"""Pixel size of the rendered ink, mm (a 0.3 mm pen line is 6 px wide)."""
MARGIN_PX = 4
"""Empty pixels around the rendered ink."""
DROP_NO_MODE_LINE = "shape_too_small_for_mode"
"""Dropped-reason of the shapes when none of them yields a centre line or fill line (the
drawing's strokes are then drawn alone)."""


def render_ink(
    contours: list[Contour], regions: list[tuple[int, FillRule]], max_pixels: int
) -> tuple[np.ndarray, Placement]:
    """The closed ``contours`` (mm on the plane) filled into a uint8 mask, and the placement that
    maps the mask's pixels back onto the plane.

    :param regions: per contour, the element it belongs to and that element's fill rule; the
        contours of one element fill together, elements are united.
    """
    every = np.vstack([c.points for c in contours])
    lo, hi = every.min(axis=0), every.max(axis=0)
    size = np.maximum(hi - lo, 1e-6)
    mm_px = max(RASTER_MM_PER_PX, math.sqrt(float(size[0] * size[1]) / (0.5 * max_pixels)))
    cols, rows = (np.ceil(size / mm_px).astype(int) + 2 * MARGIN_PX).tolist()
    origin = lo - MARGIN_PX * mm_px  # plane point at the mask's bottom-left corner
    elements: dict[int, tuple[FillRule, list[np.ndarray]]] = {}
    for c, (element, rule) in zip(contours, regions, strict=True):
        col = (c.points[:, 0] - origin[0]) / mm_px - 0.5
        row = rows - (c.points[:, 1] - origin[1]) / mm_px - 0.5
        elements.setdefault(element, (rule, []))[1].append(np.column_stack([col, row]))
    mask = np.zeros((rows, cols), np.uint8)
    for rule, polygons in elements.values():
        paint(mask, polygons, rule)
    centre = origin + np.array([cols, rows]) * mm_px / 2
    return mask, Placement(mm_per_px=mm_px, origin_mm=(float(centre[0]), float(centre[1])))


def vector_mode(
    contours: list[Contour],
    regions: list[tuple[int, FillRule | None]],
    report: ContourReport,
    extraction: ExtractionOptions,
    drawing: DrawingOptions,
) -> tuple[list[Contour], ContourReport]:
    """``drawing.mode`` (centerline or fill) applied to the filled closed shapes of a placed
    drawing; ``regions``: per contour, its element and fill rule, None for a stroke-only path
    (kept as the line it is, like every open stroke)."""
    from planning.raster_modes.centerline import contours_from_centerline
    from planning.raster_modes.fill import contours_from_fill

    filled = [c.closed and rule is not None for c, (_, rule) in zip(contours, regions, strict=True)]
    shapes = [c for c, f in zip(contours, filled) if f]
    shape_regions = [r for r, f in zip(regions, filled) if f]
    strokes = [c for c, f in zip(contours, filled) if not f]
    if not shapes:
        return contours, report
    mask, placement = render_ink(shapes, shape_regions, extraction.max_pixels)
    try:
        if drawing.mode == "centerline":
            made, inner = contours_from_centerline(mask, placement, extraction)
        else:
            made, inner = contours_from_fill(mask, placement, extraction, drawing.fill_spacing_mm, drawing.fill_angle_deg)
    except NoContoursError as exc:
        if not strokes:
            raise
        # every shape is too small for the mode (a dot has no centre line): the strokes still draw
        log.info("%s; the drawing's %d strokes are kept", exc, len(strokes))
        made = []
        inner = ContourReport(
            source=report.source, image_size_px=(mask.shape[1], mask.shape[0]), mm_per_px=placement.mm_per_px,
            picture_size_mm=report.picture_size_mm, found=len(shapes), kept=0,
            dropped={DROP_NO_MODE_LINE: len(shapes)}, total_points=0, total_length_mm=0.0, cleaned={},
        )
    out = [*made, *strokes]
    check_limits(out, extraction)
    dropped = dict(inner.dropped)
    for reason, n in report.dropped.items():
        dropped[reason] = dropped.get(reason, 0) + n
    merged = ContourReport(
        source=report.source, image_size_px=inner.image_size_px, mm_per_px=inner.mm_per_px,
        picture_size_mm=report.picture_size_mm, found=inner.found + len(strokes) + sum(report.dropped.values()),
        kept=len(out), dropped=dropped, total_points=sum(c.n_points for c in out),
        total_length_mm=float(sum(c.length_mm for c in out)),
        cleaned={kind: n + inner.cleaned.get(kind, 0) for kind, n in report.cleaned.items()},
    )
    return out, merged
