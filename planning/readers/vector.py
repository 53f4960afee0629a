"""Vector drawings (SVG, DXF) after reading: document paths in mm -> placed contours on the plane.

A reader produces a :class:`DocumentDrawing`: flattened paths in the document's own millimetres
(SVG: x right, y down from the page's top-left corner; DXF: x right, y up, in its units
converted to mm) and the frame that placement maps to the plane: the SVG page, or the DXF
drawing's extent. Placement works as for raster pictures (:mod:`planning.placement`): the
frame's centre lands on ``origin_mm``, its width becomes ``width_mm`` -- or, with the scale
"document", the drawing keeps its own size (1 document mm = 1 mm on the plane). ``y_up`` keeps
the document's up as the plane's +y.
"""

from __future__ import annotations

import logging
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from planning.contour import Contour
from planning.cleaning import CleaningCounts
from planning.contours import MAX_COORD_MM, ContourReport, ExtractionOptions, check_limits, contour_report, clean_given
from planning.errors import InvalidPlacementError, NoContoursError, TooManyPointsError
from planning.placement import Placement
from planning.raster_modes.winding import FillRule
from planning.readers.options import DrawingOptions

log = logging.getLogger(__name__)


@dataclass
class DocumentDrawing:
    """What a vector reader found, in document millimetres.

    Attributes:
        source: "svg" or "dxf".
        paths: (points (n, 2) mm, closed) per drawn path; a closed path does not repeat its
            first point at the end.
        frame_mm: (x0, y0, width, height) mm of the rectangle placement maps (page or extent).
        y_down: True when the document's y axis points down (SVG).
        found: drawable paths found (kept + dropped ones).
        dropped: reason -> elements or paths not drawn (text, images, invisible, degenerate).
        regions: per path, the number of the element it belongs to and that element's fill rule
            (SVG's ``fill-rule``), or None when the element is not filled (a stroke-only path is
            a line in every mode, closed or not); empty for a format without fills (DXF), whose
            closed paths then fill as one even-odd region (an outline inside another is a hole).
    """

    source: str
    paths: list[tuple[np.ndarray, bool]] = field(default_factory=list)
    frame_mm: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    y_down: bool = False
    found: int = 0
    dropped: Counter[str] = field(default_factory=Counter)
    regions: list[tuple[int, FillRule | None]] = field(default_factory=list)


def plane_scale(placement: Placement, options: DrawingOptions, frame_width_mm: float, frame_height_mm: float) -> float:
    """Plane mm per document mm for a frame of the given size (mm)."""
    if placement.mm_per_px is not None:
        raise InvalidPlacementError(
            "mm_per_px applies to raster pictures; place a vector drawing with width_mm or the "
            "scale 'document' (its own size)"
        )
    if options.scale == "document":
        return 1.0
    extent = frame_width_mm if frame_width_mm > 0 else frame_height_mm
    if not extent > 0:
        raise NoContoursError("the drawing has no extent (every point is the same): nothing to draw")
    return float(placement.width_mm) / extent  # width_mm is set by Placement.__post_init__


class PointBudget:
    """Counts the points a reader is about to make and refuses past ``limit`` (before making them)."""

    def __init__(self, limit: int, source: str) -> None:
        self.limit = limit
        self.source = source
        self.used = 0.0

    def take(self, n: float) -> int:
        """Reserve ``n`` points (a float: may be inf for a hostile curve); returns int(n)."""
        self.used += n
        if not self.used <= self.limit:
            raise TooManyPointsError(
                f"flattening the {self.source} within the chord tolerance needs more than {self.limit:,} "
                "points; raise tolerance_mm, draw it smaller, simplify the drawing or raise max_points"
            )
        return int(n)


def _clean(points: np.ndarray, closed: bool) -> np.ndarray:
    keep = np.ones(len(points), dtype=bool)
    keep[1:] = np.any(np.abs(np.diff(points, axis=0)) > 1e-9, axis=1)
    pts = points[keep]
    if closed:
        while len(pts) > 1 and np.all(np.abs(pts[-1] - pts[0]) <= 1e-9):
            pts = pts[:-1]
    return pts


def place_drawing(
    drawing: DocumentDrawing, placement: Placement, scale: float, extraction: ExtractionOptions
) -> tuple[list[Contour], ContourReport, list[tuple[int, FillRule | None]]]:
    """Map a document's paths onto the plane (see module docstring) and check the limits.

    Returns the contours, their report, and per contour the element and fill rule it fills with
    (``DocumentDrawing.regions``; one even-odd region when the drawing has none).

    Raises:
        NoContoursError: nothing drawable (every path degenerate, only text or images).
        TooManyContoursError, TooManyPointsError: over ``max_contours`` / ``max_points``.
    """
    x0, y0, width, height = drawing.frame_mm
    centre = np.array([x0 + width / 2.0, y0 + height / 2.0])
    flip = -1.0 if drawing.y_down == placement.y_up else 1.0
    origin = np.asarray(placement.origin_mm)
    dropped = Counter(drawing.dropped)
    contours: list[Contour] = []
    cleaned = CleaningCounts()
    regions: list[tuple[int, FillRule | None]] = drawing.regions or [(0, "evenodd")] * len(drawing.paths)
    kept_regions: list[tuple[int, FillRule | None]] = []
    for (points, closed), region in zip(drawing.paths, regions, strict=True):
        with np.errstate(over="ignore", invalid="ignore"):
            rel = (points - centre) * scale
            plane = np.column_stack([rel[:, 0], flip * rel[:, 1]]) + origin
        if not np.all(np.abs(plane) <= MAX_COORD_MM):  # also NaN
            raise InvalidPlacementError(
                f"the placed {drawing.source.upper()} reaches beyond +-{MAX_COORD_MM:g} mm on the plane; "
                "check its units and size, or place it with width_mm"
            )
        pts, counts, reason = clean_given(_clean(plane, closed), closed, extraction.simplify_tol_mm)
        if reason is not None:
            dropped[reason] += 1
        else:
            cleaned += counts
            contours.append(Contour(pts, closed=closed))
            kept_regions.append(region)
    if not contours:
        reasons = ", ".join(f"{n} {reason}" for reason, n in sorted(dropped.items())) or "no paths or curves"
        text = any("text" in reason for reason in dropped)
        raise NoContoursError(
            f"the {drawing.source.upper()} holds nothing to draw ({reasons})"
            + ("; text must be converted to paths (outlines or a single-line font) before export" if text else "")
        )
    check_limits(contours, extraction)
    report = contour_report(
        drawing.source, None, None, (width * scale, height * scale), drawing.found, contours, dropped, cleaned
    )
    log.info("%s -> %d of %d paths kept, %d points", drawing.source, report.kept, report.found, report.total_points)
    return contours, report, kept_regions
