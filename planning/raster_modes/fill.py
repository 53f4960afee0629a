"""Fill: parallel hatch lines inside the ink, joined into as few strokes as possible.

1. The ink's regions and holes (``cv2.findContours``, ``RETR_CCOMP``) become shapely polygons in
   mm on the plane; each boundary runs through its pixels' centres, so it is grown by half a
   pixel (mitred) to the pixels' outer edges: the polygon is the ink's area.
2. Lines at ``spacing_mm`` apart in the direction ``angle_deg`` (the first half a spacing inside
   the ink's extent) are clipped to the polygons by shapely: every point of the ink lies within
   spacing / 2 of a line except where a boundary cuts between two lines.
3. Joining (boustrophedon): from the end of the current line the stroke continues into the
   nearest unused line of the next row when the straight connector stays inside the ink and is
   at most ``MAX_LINK_SPACINGS`` spacings long (leaving the ink by at most one pixel, the
   staircase of its boundary); otherwise a new stroke starts at the lowest
   unused line. Each region of a convex-ish shape becomes one zig-zag stroke.
"""

from __future__ import annotations

import logging
import math
from collections import Counter

import cv2
import numpy as np
import shapely
from shapely import affinity
from shapely.geometry import LineString, MultiLineString, Polygon

from planning.contour import Contour
from planning.cleaning import CleaningCounts
from planning.contours import DROP_AREA, ContourReport, ExtractionOptions, check_limits, contour_report
from planning.errors import NoContoursError
from planning.placement import Placement

log = logging.getLogger(__name__)

MAX_LINK_SPACINGS = 8.0
"""Longest connector between two hatch lines, in spacings (along a boundary nearly parallel to
the lines the ends of neighbouring lines are far apart)."""
MIN_SEGMENT_SPACINGS = 1.0
"""Hatch pieces shorter than this (slivers where a boundary runs almost along the lines), in
spacings, are not drawn: their ink lies within half a spacing of the neighbouring lines."""


def ink_polygons(mask: np.ndarray, placement: Placement) -> shapely.Geometry:
    """The ink of ``mask`` as one (multi)polygon in mm on the plane (holes subtracted)."""
    shape = mask.shape
    chains, hierarchy = cv2.findContours((mask > 0).astype(np.uint8), cv2.RETR_CCOMP, cv2.CHAIN_APPROX_SIMPLE)
    if not chains:
        return Polygon()
    half_px = 0.5 * placement.scale(shape)
    outers: list[shapely.Geometry] = []
    holes: list[shapely.Geometry] = []
    for chain, (_, _, _, parent) in zip(chains, hierarchy[0]):
        pts = placement.to_plane(chain.reshape(-1, 2), shape)
        ring = Polygon(pts) if len(pts) >= 3 else LineString(pts) if len(pts) == 2 else shapely.Point(pts[0])
        if parent < 0:
            outers.append(ring.buffer(half_px, join_style="mitre", cap_style="square"))
        elif len(pts) >= 3:
            holes.append(Polygon(pts).buffer(-half_px, join_style="mitre"))
    ink = shapely.union_all(outers)
    if holes:
        ink = ink.difference(shapely.union_all(holes))
    return shapely.make_valid(ink)


def hatch_segments(ink: shapely.Geometry, spacing_mm: float, angle_deg: float) -> list[list[np.ndarray]]:
    """Per hatch row (in order across the hatch direction), its clipped segments as (2, 2) arrays
    [start, end] running along +direction, sorted along it."""
    if ink.is_empty:
        return []
    level = affinity.rotate(ink, -angle_deg, origin=(0.0, 0.0))
    x0, y0, x1, y1 = level.bounds
    n_rows = max(1, int(math.floor((y1 - y0) / spacing_mm + 0.5)))
    offset = y0 + 0.5 * ((y1 - y0) - (n_rows - 1) * spacing_mm)
    rows: list[list[np.ndarray]] = []
    cos, sin = math.cos(math.radians(angle_deg)), math.sin(math.radians(angle_deg))
    back = np.array([[cos, -sin], [sin, cos]])
    lines = MultiLineString([[(x0 - 1.0, offset + k * spacing_mm), (x1 + 1.0, offset + k * spacing_mm)] for k in range(n_rows)])
    clipped = level.intersection(lines)
    by_row: dict[int, list[np.ndarray]] = {}
    for part in getattr(clipped, "geoms", [clipped]):
        if part.is_empty or part.geom_type != "LineString" or part.length <= 0:
            continue
        xy = np.asarray(part.coords)[[0, -1]]
        if part.length < MIN_SEGMENT_SPACINGS * spacing_mm:
            continue
        if xy[0, 0] > xy[1, 0]:
            xy = xy[::-1]
        k = int(round((xy[0, 1] - offset) / spacing_mm))
        by_row.setdefault(k, []).append(xy)
    for k in sorted(by_row):
        segs = sorted(by_row[k], key=lambda s: s[0, 0])
        rows.append([s @ back.T for s in segs])
    return rows


def join_hatch(rows: list[list[np.ndarray]], ink: shapely.Geometry, spacing_mm: float, slack_mm: float) -> list[np.ndarray]:
    """Zig-zag strokes (each (n, 2) mm) through the hatch segments (see module docstring); a
    connector may leave the ink by ``slack_mm`` (the pixel staircase of its boundary)."""
    inside = ink.buffer(slack_mm)
    shapely.prepare(inside)
    unused = [list(range(len(r))) for r in rows]
    strokes: list[np.ndarray] = []
    max_link = MAX_LINK_SPACINGS * spacing_mm
    for r0 in range(len(rows)):
        while unused[r0]:
            seg = rows[r0][unused[r0].pop(0)]
            pts = [seg[0], seg[1]]
            row = r0
            while row + 1 < len(rows) and unused[row + 1]:
                end = pts[-1]
                best = None
                for j in unused[row + 1]:
                    cand = rows[row + 1][j]
                    for flip in (False, True):
                        near = cand[1] if flip else cand[0]
                        d = float(np.linalg.norm(near - end))
                        if d <= max_link and (best is None or d < best[0]):
                            best = (d, j, flip)
                if best is None:
                    break
                _, j, flip = best
                cand = rows[row + 1][j][::-1] if best[2] else rows[row + 1][j]
                if not inside.covers(LineString([end, cand[0]])):
                    break
                unused[row + 1].remove(j)
                pts.extend([cand[0], cand[1]])
                row += 1
            strokes.append(np.asarray(pts))
    return strokes


def contours_from_fill(
    mask: np.ndarray, placement: Placement, options: ExtractionOptions, spacing_mm: float, angle_deg: float
) -> tuple[list[Contour], ContourReport]:
    """Hatch strokes (open) covering the ink of ``mask``, in mm on the plane.

    Ink regions under ``min_area_mm2`` are not hatched (counted as dropped).

    Raises:
        NoContoursError: no ink, or no region large enough to hold a hatch line.
        TooManyContoursError, TooManyPointsError: over the limits.
    """
    shape = mask.shape
    ink = ink_polygons(mask, placement)
    regions = list(getattr(ink, "geoms", [ink])) if not ink.is_empty else []
    dropped: Counter[str] = Counter()
    kept = [g for g in regions if g.area >= options.min_area_mm2]
    if len(regions) > len(kept):
        dropped[DROP_AREA] += len(regions) - len(kept)
    contours: list[Contour] = []
    cleaned = CleaningCounts()
    for region in kept:
        rows = hatch_segments(region, spacing_mm, angle_deg)
        for stroke in join_hatch(rows, region, spacing_mm, placement.scale(shape)):
            keep = np.ones(len(stroke), dtype=bool)
            keep[1:] = np.linalg.norm(np.diff(stroke, axis=0), axis=1) > 1e-9
            stroke = stroke[keep]
            if len(stroke) >= 2:
                cleaned += CleaningCounts(repeated_points=int(np.count_nonzero(~keep)))
                contours.append(Contour(stroke, closed=False))
    if not contours:
        raise NoContoursError(
            f"the {shape[1]} x {shape[0]} px picture has no ink region to fill with {spacing_mm} mm "
            f"hatching ({len(regions)} regions, {len(regions) - len(kept)} under {options.min_area_mm2} mm^2)"
        )
    check_limits(contours, options)
    report = contour_report("picture", (shape[1], shape[0]), placement.scale(shape), placement.size_mm(shape),
                     len(contours) + sum(dropped.values()), contours, dropped, cleaned)
    log.info("fill %.2f mm at %.0f deg: %d regions -> %d strokes, %.1f mm", spacing_mm, angle_deg,
             len(kept), len(contours), report.total_length_mm)
    return contours, report
