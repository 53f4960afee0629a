"""Centre lines and fills of vector drawings: their closed shapes rendered as ink, then the
raster modes.

A filled SVG shape (text converted to outlines, a logo) has an area but no centre line; the
closed contours of a drawing, already placed on the plane, are filled (even-odd, so a glyph's
counters stay holes) into a mask of ``RASTER_MM_PER_PX`` pixels (coarser if the drawing would
exceed ``ExtractionOptions.max_pixels``), and :mod:`.centerline` or :mod:`.fill` runs on it with a
placement that maps the mask back onto the same place. Open strokes are already lines: they are
kept as they are.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from planning.contour import Contour
from planning.contours import ContourReport, ExtractionOptions, check_limits
from planning.placement import Placement
from planning.readers.options import DrawingOptions

RASTER_MM_PER_PX = 0.05
"""Pixel size of the rendered ink, mm (a 0.3 mm pen line is 6 px wide)."""
MARGIN_PX = 4
"""Empty pixels around the rendered ink."""


def render_ink(contours: list[Contour], max_pixels: int) -> tuple[np.ndarray, Placement]:
    """The closed ``contours`` (mm on the plane) filled into a uint8 mask, and the placement that
    maps the mask's pixels back onto the plane."""
    every = np.vstack([c.points for c in contours])
    lo, hi = every.min(axis=0), every.max(axis=0)
    size = np.maximum(hi - lo, 1e-6)
    mm_px = max(RASTER_MM_PER_PX, math.sqrt(float(size[0] * size[1]) / (0.5 * max_pixels)))
    cols, rows = (np.ceil(size / mm_px).astype(int) + 2 * MARGIN_PX).tolist()
    origin = lo - MARGIN_PX * mm_px  # plane point at the mask's bottom-left corner
    polygons = []
    for c in contours:
        col = (c.points[:, 0] - origin[0]) / mm_px - 0.5
        row = rows - (c.points[:, 1] - origin[1]) / mm_px - 0.5
        polygons.append(np.round(np.column_stack([col, row]) * 16).astype(np.int32))
    mask = np.zeros((rows, cols), np.uint8)
    cv2.fillPoly(mask, polygons, 255, cv2.LINE_8, shift=4)
    centre = origin + np.array([cols, rows]) * mm_px / 2
    return mask, Placement(mm_per_px=mm_px, origin_mm=(float(centre[0]), float(centre[1])))


def vector_mode(
    contours: list[Contour], report: ContourReport, extraction: ExtractionOptions, drawing: DrawingOptions
) -> tuple[list[Contour], ContourReport]:
    """``drawing.mode`` (centerline or fill) applied to the closed shapes of a placed drawing."""
    from planning.raster_modes.centerline import contours_from_centerline
    from planning.raster_modes.fill import contours_from_fill

    shapes = [c for c in contours if c.closed]
    strokes = [c for c in contours if not c.closed]
    if not shapes:
        return contours, report
    mask, placement = render_ink(shapes, extraction.max_pixels)
    if drawing.mode == "centerline":
        made, inner = contours_from_centerline(mask, placement, extraction)
    else:
        made, inner = contours_from_fill(mask, placement, extraction, drawing.fill_spacing_mm, drawing.fill_angle_deg)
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
