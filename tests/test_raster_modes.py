"""Raster modes: centre lines against the curves that drew the strokes, fill coverage."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from shapely.geometry import MultiLineString

from planning.contours import ExtractionOptions
from planning.errors import NoContoursError
from planning.placement import Placement
from planning.raster_modes.centerline import contours_from_centerline
from planning.raster_modes.fill import contours_from_fill, ink_polygons
from planning.readers.dispatch import contours_from_drawing
from planning.readers.options import DrawingOptions
from planning.validation import point_polyline_distance
from support_drawings import png, stroke_mask

SHAPE = (300, 400)
PLACE = Placement(mm_per_px=0.5)  # 200 x 150 mm
OPTS = ExtractionOptions()


def curve_px() -> np.ndarray:
    """A sine wave plus a gentle arc, [col, row] px, well inside the canvas."""
    x = np.linspace(40, 360, 800)
    return np.column_stack([x, 150 + 60 * np.sin((x - 40) / 320 * 2 * np.pi) + 0.0005 * (x - 200) ** 2])


def to_plane_px(points_mm: np.ndarray) -> np.ndarray:
    """Plane mm back to pixel coordinates of pixel *corners* (the curve's frame)."""
    rows, cols = SHAPE
    return np.column_stack([points_mm[:, 0] / 0.5 + cols / 2, rows / 2 - points_mm[:, 1] / 0.5])


@pytest.mark.parametrize("width_px", [2, 3, 5, 8])
def test_centerline_of_a_stroke_follows_its_generating_curve(width_px: int) -> None:
    curve = curve_px()
    mask = stroke_mask(curve, width_px, SHAPE)
    contours, report = contours_from_centerline(mask, PLACE, OPTS)
    (stroke,) = contours  # one stroke: drawn once
    assert not stroke.closed
    pts = to_plane_px(stroke.points)
    # cv2 draws pixel (c, r) for the point (c, r): centres in the curve's frame are (c, r) and
    # the placement maps a pixel's centre at (c + 0.5, r + 0.5); undo that half pixel
    pts -= 0.5
    dev = point_polyline_distance(pts, curve)
    assert dev.max() <= 1.0, dev.max()  # px
    assert np.mean(dev) <= 0.45
    true_length = float(np.linalg.norm(np.diff(curve, axis=0), axis=1).sum())
    drawn = stroke.length_mm / 0.5
    # the skeleton stops about half a width short of each end
    assert true_length - width_px - 2 <= drawn <= true_length + 1


def test_two_pixel_line_art_draws_about_half_the_outline() -> None:
    curve = curve_px()
    mask = stroke_mask(curve, 2, SHAPE)
    outline, _ = contours_from_drawing(png(mask), PLACE, OPTS, DrawingOptions(mode="outline"))
    centre, _ = contours_from_drawing(png(mask), PLACE, OPTS, DrawingOptions(mode="centerline"))
    ratio = sum(c.length_mm for c in centre) / sum(c.length_mm for c in outline)
    assert 0.4 <= ratio <= 0.55


def test_crossing_strokes_run_straight_through_and_spurs_are_pruned() -> None:
    mask = stroke_mask(np.array([[50, 150], [350, 150]], float), 7, SHAPE)
    mask |= stroke_mask(np.array([[200, 40], [200, 260]], float), 7, SHAPE)
    contours, report = contours_from_centerline(mask, PLACE, OPTS)
    assert len(contours) == 2
    for c in contours:
        d = np.ptp(c.points, axis=0)
        assert min(d) < 1.5  # straight: no bend taken at the crossing, no spur left
        assert max(d) > 100


def test_ring_is_a_closed_centre_line() -> None:
    t = np.linspace(0, 2 * np.pi, 721)
    circle = np.column_stack([200 + 80 * np.cos(t), 150 + 80 * np.sin(t)])
    contours, _ = contours_from_centerline(stroke_mask(circle, 4, SHAPE), PLACE, OPTS)
    (ring,) = contours
    assert ring.closed
    radius_px = np.linalg.norm(to_plane_px(ring.points) - 0.5 - (200, 150), axis=1)
    assert np.abs(radius_px - 80).max() <= 1.0


def test_blank_picture_has_no_centre_line() -> None:
    with pytest.raises(NoContoursError):
        contours_from_centerline(np.zeros(SHAPE, np.uint8), PLACE, OPTS)


def blobs() -> np.ndarray:
    import cv2

    mask = np.zeros(SHAPE, np.uint8)
    cv2.circle(mask, (110, 150), 90, 255, -1)
    cv2.circle(mask, (110, 150), 35, 0, -1)
    cv2.fillPoly(mask, [np.array([[230, 40], [380, 60], [300, 270], [250, 150]], np.int32)], 255)
    return mask


@pytest.mark.parametrize("spacing_mm, angle_deg", [(1.0, 0.0), (2.0, 45.0), (1.5, -70.0)])
def test_fill_covers_the_ink_and_stays_inside(spacing_mm: float, angle_deg: float) -> None:
    mask = blobs()
    contours, report = contours_from_fill(mask, PLACE, OPTS, spacing_mm, angle_deg)
    assert all(not c.closed for c in contours)
    assert len(contours) <= 6  # joined into few strokes (two regions, one with a hole)
    lines = MultiLineString([c.points for c in contours])
    # coverage measured on the ink pixels themselves (independent of the fill's polygons):
    # every ink pixel centre within spacing / 2 of a drawn line
    rows, cols = np.nonzero(mask)
    centres = PLACE.to_plane(np.column_stack([cols, rows]), SHAPE)
    dist = shapely.distance(shapely.points(centres), lines)
    coverage = float(np.mean(dist <= spacing_mm / 2 + 1e-9))
    assert coverage >= 0.99, coverage
    # area form of the same figure: ink polygons within spacing / 2 of a line
    ink = ink_polygons(mask, PLACE)
    assert ink.intersection(lines.buffer(spacing_mm / 2)).area / ink.area >= 0.99
    assert abs(ink.area - len(rows) * 0.25) / (len(rows) * 0.25) < 0.01  # the polygons are the ink
    # the tool stays on the ink (one pixel of boundary staircase allowed on connectors)
    assert shapely.distance(shapely.points(np.vstack([c.points for c in contours])), ink).max() <= 0.5 + 1e-9
    # line direction: the hatch segments run along angle_deg
    longest = max(contours, key=lambda c: np.linalg.norm(c.points[1] - c.points[0]))
    d = (longest.points[1] - longest.points[0]) / np.linalg.norm(longest.points[1] - longest.points[0])
    a = np.radians(angle_deg)
    assert abs(d[0] * np.sin(a) - d[1] * np.cos(a)) < 1e-6


def test_fill_through_the_dispatcher_and_tiny_regions_dropped() -> None:
    import cv2

    mask = blobs()
    cv2.circle(mask, (30, 270), 1, 255, -1)  # 5 px of 0.25 mm^2: 1.25 mm^2, under 1.5
    contours, report = contours_from_drawing(png(mask), PLACE, ExtractionOptions(min_area_mm2=1.5),
                                             DrawingOptions(mode="fill", fill_spacing_mm=1.0))
    assert report.dropped == {"area_below_min": 1}
    assert report.found == report.kept + 1


def test_svg_shapes_have_centre_lines_and_fills_and_open_strokes_stay() -> None:
    from support_drawings import svg

    data = svg(
        '<rect x="30" y="48" width="40" height="4" fill="black"/>'
        '<path d="M 10 90 L 90 90" fill="none" stroke="black"/>'
    )
    place = Placement()
    centre, report = contours_from_drawing(data, place, OPTS, DrawingOptions(mode="centerline", scale="document"))
    bar, line = centre
    assert not bar.closed and not line.closed and report.source == "svg"
    assert np.abs(bar.points[:, 1]).max() < 0.05  # on the bar's centre line y = 0
    assert 35.0 <= bar.length_mm <= 40.0  # stops about half a width short of each end
    assert np.allclose(line.points, [[-40, -40], [40, -40]], atol=1e-4)
    fill, _ = contours_from_drawing(data, place, OPTS, DrawingOptions(mode="fill", scale="document",
                                                                      fill_spacing_mm=1.0, fill_angle_deg=0.0))
    rows = sorted({round(float(y), 6) for c in fill[:-1] for y in c.points[:, 1]})
    assert np.allclose(np.diff(rows), 1.0) and len(rows) == 4  # 4 mm high: lines at -1.5 .. 1.5
    assert rows[0] == pytest.approx(-1.5, abs=0.06)
