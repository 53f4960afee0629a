"""Filling vector shapes as SVG does: the winding numbers against an independent angle-sum
reference, each element by its own ``fill-rule`` (nonzero by default), elements united, DXF
outlines even-odd, and a hatch fill that follows the rule end to end."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planning.contours import ExtractionOptions
from planning.errors import NoContoursError
from planning.placement import Placement
from planning.raster_modes.vector_ink import render_ink
from planning.raster_modes.winding import paint, winding_numbers
from planning.readers.dispatch import contours_from_drawing
from planning.readers.dxf import read_dxf
from planning.readers.options import DrawingOptions
from planning.readers.svg import read_svg
from planning.readers.vector import place_drawing
from support_drawings import dxf, svg

DOC = DrawingOptions(scale="document")


def reference_winding(polygon: np.ndarray, x: float, y: float) -> int:
    """Winding number of ``polygon`` about (x, y): the sum of the signed angles its edges
    subtend, over 2 pi (independent of the scanline method under test)."""
    a = polygon - (x, y)
    b = np.roll(a, -1, axis=0)
    angles = np.arctan2(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0], (a * b).sum(axis=1))
    return int(round(angles.sum() / (2 * math.pi)))


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.floats(-5, 45), st.floats(-5, 45)), min_size=3, max_size=12), st.integers(0, 2**31))
def test_winding_numbers_match_the_angle_sum_of_self_crossing_polygons(corners, seed) -> None:
    jitter = np.random.default_rng(seed).uniform(0.01, 0.49, size=(len(corners), 2))  # no vertex on a centre
    polygon = np.asarray(corners) + jitter
    got = winding_numbers([polygon], 40, 40)
    want = np.array([[reference_winding(polygon, c, r) for c in range(40)] for r in range(40)])
    # the scanline counts downward edges +1 in image rows: the angle sum's opposite orientation
    near_edge = _near_edges(polygon, 40, 40)
    assert np.array_equal(got[~near_edge], -want[~near_edge])


def _near_edges(polygon: np.ndarray, rows: int, cols: int, eps: float = 1e-6) -> np.ndarray:
    """Pixel centres within ``eps`` of an edge (where the two methods may round differently)."""
    ys, xs = np.mgrid[0:rows, 0:cols]
    p = np.column_stack([xs.ravel(), ys.ravel()]).astype(float)
    near = np.zeros(len(p), bool)
    for a, b in zip(polygon, np.roll(polygon, -1, axis=0)):
        ab = b - a
        t = np.clip(((p - a) @ ab) / max(ab @ ab, 1e-300), 0, 1)
        near |= np.linalg.norm(p - (a + t[:, None] * ab), axis=1) < eps
    return near.reshape(rows, cols)


def test_paint_rules_on_two_overlapping_squares_wound_alike() -> None:
    squares = [np.array([[2, 2], [12, 2], [12, 12], [2, 12]], float), np.array([[7, 7], [17, 7], [17, 17], [7, 17]], float)]
    nonzero, evenodd = np.zeros((20, 20), np.uint8), np.zeros((20, 20), np.uint8)
    paint(nonzero, squares, "nonzero")
    paint(evenodd, squares, "evenodd")
    assert nonzero[10, 10] == 255 and evenodd[10, 10] == 0  # the overlap
    assert nonzero[4, 4] == evenodd[4, 4] == 255 and nonzero[15, 15] == evenodd[15, 15] == 255
    with pytest.raises(ValueError):
        paint(nonzero, squares, "winding")


def ink(data: bytes, reader=read_svg):
    """The rendered ink mask of a drawing placed at its own size, and a probe: is plane point
    (x, y) mm ink?"""
    document, scale = reader(data, Placement(), DOC, 10**6)
    contours, _, regions = place_drawing(document, Placement(), scale, ExtractionOptions())
    closed = [(c, r) for c, r in zip(contours, regions) if c.closed]
    mask, placement = render_ink([c for c, _ in closed], [r for _, r in closed], 10**7)
    rows, cols = mask.shape
    mm = placement.mm_per_px
    ox, oy = placement.origin_mm

    def at(x: float, y: float) -> bool:
        col = int(round((x - ox) / mm + cols / 2 - 0.5))
        row = int(round(rows / 2 - (y - oy) / mm - 0.5))
        assert 0 <= row < rows and 0 <= col < cols, (x, y, "outside the rendered mask")
        return bool(mask[row, col])

    return mask, at


# SVG page 100 x 100 mm: document (u, v) lands at plane (u - 50, 50 - v)
TWO_SQUARES = "M 10 10 H 60 V 60 H 10 Z M 40 40 H 90 V 90 H 40 Z"  # same way round, overlap at (50, 50)
COUNTER = "M 10 10 H 90 V 90 H 10 Z M 30 30 V 70 H 70 V 30 Z"  # inner square the other way round
STAR = "M 50 5 L 78 90 L 5 35 L 95 35 L 22 90 Z"  # a pentagram: its centre is wound twice


@pytest.mark.parametrize(
    "path, rule, probe_mm, inside",
    [
        (TWO_SQUARES, None, (0, 0), True),  # nonzero by default
        (TWO_SQUARES, "evenodd", (0, 0), False),
        (TWO_SQUARES, "nonzero", (-25, 25), True),
        (COUNTER, None, (0, 0), False),  # the counter stays a hole under nonzero too
        (COUNTER, None, (-30, 0), True),
        (STAR, "nonzero", (0, 0), True),
        (STAR, "evenodd", (0, 0), False),
        (STAR, "evenodd", (0, 40), True),  # a point of the star
    ],
)
def test_each_svg_element_fills_by_its_fill_rule(path, rule, probe_mm, inside) -> None:
    attribute = f' fill-rule="{rule}"' if rule else ""
    _, at = ink(svg(f'<path d="{path}" fill="black"{attribute}/>'))
    assert at(*probe_mm) is inside


def test_the_rule_is_inherited_from_groups_and_styles_and_invalid_means_nonzero() -> None:
    _, at = ink(svg(f'<g fill-rule="evenodd"><path d="{TWO_SQUARES}" fill="black"/></g>'))
    assert not at(0, 0)
    _, at = ink(svg(f'<path style="fill-rule:evenodd" d="{TWO_SQUARES}" fill="black"/>'))
    assert not at(0, 0)
    _, at = ink(svg(f'<path fill-rule="sideways" d="{TWO_SQUARES}" fill="black"/>'))
    assert at(0, 0)


def test_overlapping_elements_are_united_whatever_their_rule() -> None:
    body = (
        '<rect x="10" y="10" width="50" height="50" fill="black" fill-rule="evenodd"/>'
        '<rect x="40" y="40" width="50" height="50" fill="black" fill-rule="evenodd"/>'
    )
    _, at = ink(svg(body))
    assert at(0, 0) and at(-25, 25) and at(25, -25)
    assert not at(-40, -40)


def test_dxf_outlines_fill_even_odd_so_a_nested_circle_is_a_hole() -> None:
    def build(_doc, msp) -> None:
        msp.add_circle((0, 0), 40)
        msp.add_circle((0, 0), 15)

    _, at = ink(dxf(build), reader=read_dxf)
    assert not at(0, 0) and at(0, 25) and not at(38, 38)


def test_a_hatch_fill_crosses_the_overlap_of_a_nonzero_path() -> None:
    fill = DrawingOptions(mode="fill", scale="document", fill_spacing_mm=2.0, fill_angle_deg=0.0)
    for rule, crosses in ((None, True), ("evenodd", False)):
        attribute = f' fill-rule="{rule}"' if rule else ""
        contours, _ = contours_from_drawing(
            svg(f'<path d="{TWO_SQUARES}" fill="black"{attribute}/>'), Placement(), ExtractionOptions(), fill
        )
        # a hatch line crosses the overlap's middle (the plane's origin) only when it is ink
        crossing = False
        for c in contours:
            a, b = c.points[:-1], c.points[1:]
            level = (np.abs(a[:, 1]) < 1.5) & (np.abs(b[:, 1] - a[:, 1]) < 1e-6)
            crossing |= bool(np.any(level & (np.minimum(a[:, 0], b[:, 0]) < -5) & (np.maximum(a[:, 0], b[:, 0]) > 5)))
        assert crossing is crosses, rule


def test_filling_in_bands_is_the_same_as_filling_at_once(monkeypatch) -> None:
    import planning.raster_modes.winding as winding

    star = np.array([[50, 5], [78, 90], [5, 35], [95, 35], [22, 90]], float) * 0.8
    whole = np.zeros((80, 80), np.uint8)
    paint(whole, [star], "nonzero")
    monkeypatch.setattr(winding, "BAND_PIXELS", 7 * 80)  # 7-row bands, the last one short
    banded = np.zeros((80, 80), np.uint8)
    paint(banded, [star], "nonzero")
    assert whole.any() and np.array_equal(whole, banded)


@pytest.mark.parametrize("mode", ["fill", "centerline"])
def test_a_stroke_only_closed_path_stays_a_line_and_holes_nothing(mode: str) -> None:
    """A frame drawn with ``fill="none"`` round filled dots: the frame is drawn once as the
    closed line it is, and the dots inside it are ink (not holes in a filled frame)."""
    body = '<circle cx="50" cy="50" r="45" fill="none" stroke="black"/><rect x="40" y="48" width="20" height="4" fill="black"/>'
    options = DrawingOptions(mode=mode, scale="document", fill_spacing_mm=1.0, fill_angle_deg=0.0)
    contours, _ = contours_from_drawing(svg(body), Placement(), ExtractionOptions(), options)
    frames = [c for c in contours if c.closed and np.allclose(np.linalg.norm(c.points, axis=1), 45.0, atol=0.05)]
    assert len(frames) == 1
    rest = np.vstack([c.points for c in contours if c is not frames[0]])
    # only the bar's fill or centre line besides the frame: inside the bar, and reaching its middle
    assert np.all(np.abs(rest[:, 0]) <= 10.05) and np.all(np.abs(rest[:, 1]) <= 2.05)
    assert rest[:, 0].min() < -5 and rest[:, 0].max() > 5


def test_shapes_too_small_for_a_centre_line_leave_the_strokes_to_draw() -> None:
    body = '<circle cx="50" cy="50" r="45" fill="none" stroke="black"/><circle cx="50" cy="50" r="0.5" fill="black"/>'
    options = DrawingOptions(mode="centerline", scale="document")
    contours, report = contours_from_drawing(svg(body), Placement(), ExtractionOptions(), options)
    assert len(contours) == 1 and contours[0].closed
    assert report.dropped.get("shape_too_small_for_mode") == 1 and report.found == report.kept + sum(report.dropped.values())
    with pytest.raises(NoContoursError):  # without a stroke, nothing is left to draw: the error stands
        contours_from_drawing(svg('<circle cx="50" cy="50" r="0.5" fill="black"/>'), Placement(), ExtractionOptions(), options)
