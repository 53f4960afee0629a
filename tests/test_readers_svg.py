"""SVG input: flattening against exact curves, units against hand values, structure rules."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planning.contours import ExtractionOptions
from planning.errors import InvalidPlacementError, NoContoursError
from planning.placement import Placement
from planning.readers.dispatch import contours_from_drawing, sniff_format
from planning.readers.options import DrawingOptions
from planning.validation import point_polyline_distance
from support_drawings import svg

DOC = DrawingOptions(scale="document")


def read(data: bytes, drawing: DrawingOptions = DOC, placement: Placement = Placement()):
    return contours_from_drawing(data, placement, ExtractionOptions(), drawing)


def to_plane(doc_xy: np.ndarray, page_mm: float = 100.0) -> np.ndarray:
    """Hand map of the helper's page (user units = mm, y down) to the plane: centre at 0, y up."""
    return np.column_stack([doc_xy[:, 0] - page_mm / 2, page_mm / 2 - doc_xy[:, 1]])


def bezier(control: np.ndarray, t: np.ndarray) -> np.ndarray:
    n = len(control) - 1
    return sum(math.comb(n, i) * (t**i * (1 - t) ** (n - i))[:, None] * control[i] for i in range(n + 1))


def chord_error(polyline: np.ndarray, exact: np.ndarray) -> float:
    """Largest distance of the densely sampled exact curve from the flattened polyline, mm."""
    return float(point_polyline_distance(exact, polyline).max())


@pytest.mark.parametrize("tol", [0.02, 0.005, 0.1])
def test_cubic_and_quadratic_flattening_stay_within_the_chord_tolerance(tol: float) -> None:
    cubic = np.array([[10, 80], [20, 10], [70, 95], [90, 20]], float)
    quad = np.array([[10, 50], [50, -20], [90, 50]], float)
    data = svg(
        f'<path d="M {cubic[0][0]} {cubic[0][1]} C {cubic[1][0]} {cubic[1][1]} {cubic[2][0]} {cubic[2][1]} '
        f'{cubic[3][0]} {cubic[3][1]}" fill="none" stroke="black"/>'
        f'<path d="M {quad[0][0]} {quad[0][1]} Q {quad[1][0]} {quad[1][1]} {quad[2][0]} {quad[2][1]}" '
        f'fill="none" stroke="black"/>'
    )
    contours, _ = read(data, DrawingOptions(scale="document", tolerance_mm=tol))
    t = np.linspace(0, 1, 20001)
    for contour, control in zip(contours, (cubic, quad)):
        assert not contour.closed
        exact = to_plane(bezier(control, t))
        err = chord_error(contour.points, exact)
        assert err <= tol * 1.001 + 1e-4
        assert err > tol / 20  # not absurdly oversampled
        # every vertex lies on the curve
        assert point_polyline_distance(contour.points, exact).max() < 1e-3


def test_arc_under_rotation_scale_and_skew_matches_the_exact_ellipse() -> None:
    # a half ellipse rx=20, ry=10 from (30, 50) to (70, 50), mapped by skewX(20) scale(1.5, 1)
    data = svg(
        '<g transform="translate(-20 0) skewX(20) scale(1.5 1)">'
        '<path d="M 30 50 A 20 10 0 0 1 70 50" fill="none" stroke="black"/></g>',
        width="200mm", height="100mm", viewbox="0 0 200 100",
    )
    contours, _ = read(data)
    theta = np.linspace(np.pi, 2 * np.pi, 20001)  # y down: sweep 1 goes through y = 40
    local = np.column_stack([50 + 20 * np.cos(theta), 50 + 10 * np.sin(theta)])
    skew = np.array([[1.5, math.tan(math.radians(20))], [0.0, 1.0]])
    doc = local @ skew.T + [-20.0, 0.0]
    exact = to_plane(doc, page_mm=200.0) + [0.0, -50.0]  # page 200 x 100: centre (100, 50)
    assert chord_error(contours[0].points, exact) <= 0.02 + 1e-4
    assert point_polyline_distance(contours[0].points, exact).max() < 1e-3


def test_circle_is_one_closed_contour_within_tolerance() -> None:
    contours, _ = read(svg('<circle cx="50" cy="50" r="30" fill="none" stroke="black"/>'))
    (c,) = contours
    assert c.closed
    r = np.linalg.norm(c.points, axis=1)
    assert np.allclose(r, 30.0, atol=1e-3)  # vertices on the circle
    sagitta = 30.0 * (1 - np.cos(np.pi / c.n_points))
    assert sagitta <= 0.02 + 1e-6


@pytest.mark.parametrize(
    "width, expected_mm",
    [("100mm", 100.0), ("10cm", 100.0), ("2in", 50.8), ("96px", 25.4), ("96", 25.4), ("72pt", 25.4), ("6pc", 25.4)],
)
def test_physical_units_map_to_mm_by_hand_values(width: str, expected_mm: float) -> None:
    data = svg('<path d="M 0 0 L 100 0" fill="none" stroke="black"/>', width=width, height=width)
    contours, report = read(data)
    assert report.picture_size_mm[0] == pytest.approx(expected_mm, rel=1e-6)
    assert contours[0].length_mm == pytest.approx(expected_mm, rel=1e-6)  # viewBox 100 units = page


def test_viewbox_without_size_is_px_and_width_mm_scales_the_page() -> None:
    data = svg('<rect x="10" y="10" width="30" height="20" fill="black"/>', width="50mm", height="25mm",
               viewbox="0 0 100 50")
    contours, report = read(data)
    assert report.picture_size_mm == pytest.approx((50.0, 25.0), rel=1e-6)
    assert contours[0].length_mm == pytest.approx(2 * (15 + 10), rel=1e-6)
    contours, report = read(data, DrawingOptions(), Placement(width_mm=200.0))
    assert report.picture_size_mm == pytest.approx((200.0, 100.0), rel=1e-9)
    assert contours[0].length_mm == pytest.approx(4 * 2 * (15 + 10), rel=1e-6)
    # the page centre lands on origin_mm, y up: the rect's top-left corner (10, 10) user units
    contours, _ = read(data, DrawingOptions(), Placement(width_mm=100.0, origin_mm=(5.0, -3.0)))
    corner = np.array([10 - 50, 25 - 10]) + [5.0, -3.0]
    assert np.min(np.linalg.norm(contours[0].points - corner, axis=1)) < 1e-4


def test_groups_transforms_use_defs_hidden_and_text() -> None:
    data = svg(
        '<defs><rect id="r" width="10" height="10"/><circle id="never" cx="5" cy="5" r="3"/></defs>'
        '<g transform="translate(20 20)"><g transform="rotate(90)"><use href="#r"/></g></g>'
        '<use xlink:href="#r" x="60" y="60"/>'
        '<rect x="1" y="1" width="5" height="5" style="display:none"/>'
        '<g style="display:none"><rect x="1" y="1" width="5" height="5"/></g>'
        '<rect x="1" y="1" width="5" height="5" visibility="hidden"/>'
        '<rect x="1" y="1" width="5" height="5" fill="none" stroke="none"/>'
        '<text x="10" y="90">label</text>'
    )
    contours, report = read(data)
    assert len(contours) == 2 and all(c.closed for c in contours)
    boxes = np.array(sorted((*c.points.min(0), *c.points.max(0)) for c in contours))
    # rotate(90) maps the rect to x in [-10, 0] + 20, y in [0, 10] + 20 (doc, y down); svgelements
    # takes 1 mm as 96 * 0.0393701 px, 5.4e-7 more than exact: 5e-5 mm over this page
    assert np.allclose(boxes[0], (10 - 50, 50 - 30, 20 - 50, 50 - 20), atol=1e-4)
    assert np.allclose(boxes[1], (60 - 50, 50 - 70, 70 - 50, 50 - 60), atol=1e-4)
    assert report.dropped == {"invisible": 2, "text_not_converted": 1}


def test_open_and_closed_subpaths() -> None:
    data = svg(
        '<path d="M 10 10 L 20 10 L 20 20 M 30 30 L 40 30 L 40 40 Z M 50 50 L 60 50 L 60 60 L 50 50" '
        'fill="none" stroke="black"/>'
        '<path d="M 70 70 L 80 70 L 80 80" fill="black"/>'
    )
    contours, _ = read(data)
    assert [c.closed for c in contours] == [False, True, True, True]
    assert [c.n_points for c in contours] == [3, 3, 3, 3]


def test_only_text_is_refused_with_a_hint() -> None:
    with pytest.raises(NoContoursError, match="converted"):
        read(svg('<text x="10" y="10">hello</text>'))


def test_mm_per_px_is_refused_for_vectors() -> None:
    with pytest.raises(InvalidPlacementError):
        read(svg('<path d="M 0 0 L 10 0" stroke="black"/>'), DrawingOptions(), Placement(mm_per_px=0.1))


def test_format_is_sniffed_from_the_bytes() -> None:
    assert sniff_format(b'\xef\xbb\xbf<?xml version="1.0"?>\n<!-- x -->\n<svg xmlns="a"/>') == "svg"
    assert sniff_format(b"  0\nSECTION\n  2\nHEADER\n") == "dxf"
    assert sniff_format(b"\x89PNG\r\n\x1a\n") == "raster"
