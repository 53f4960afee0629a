"""DXF input: every supported entity against its exact geometry, units, blocks and layers."""

from __future__ import annotations

import numpy as np
import pytest

from planning.contours import ExtractionOptions
from planning.errors import NoContoursError, UnknownLayerError, UnreadableDrawingError
from planning.placement import Placement
from planning.readers.dispatch import contours_from_drawing
from planning.readers.options import DrawingOptions
from planning.validation import point_polyline_distance
from support_drawings import dxf

DOC = DrawingOptions(scale="document")


def read(data: bytes, drawing: DrawingOptions = DOC, placement: Placement = Placement()):
    return contours_from_drawing(data, placement, ExtractionOptions(), drawing)


def test_line_arc_circle_and_their_exact_geometry() -> None:
    def build(doc, msp):
        msp.add_line((0, 0), (40, 0))
        msp.add_arc((60, 0), 10, 0, 180)
        msp.add_circle((20, 40), 15)

    contours, report = read(dxf(build), placement=Placement(origin_mm=(0.0, 0.0)))
    assert report.source == "dxf" and report.kept == 3
    line, arc, circle = contours
    # the extent's centre lands on the origin: the line's start (0, 0) gives the shift
    shift = line.points[0] - np.array([0.0, 0.0])
    assert not line.closed and np.allclose(line.points[1] - shift, (40, 0), atol=1e-9)
    assert not arc.closed
    assert np.allclose(np.linalg.norm(arc.points - shift - (60, 0), axis=1), 10, atol=1e-6)
    assert np.allclose(arc.points[[0, -1]] - shift, [(70, 0), (50, 0)], atol=1e-6)
    assert circle.closed
    r = np.linalg.norm(circle.points - shift - (20, 40), axis=1)
    assert np.allclose(r, 15, atol=1e-6)
    assert 15 * (1 - np.cos(np.pi / circle.n_points)) <= 0.02 + 1e-9  # sagitta within the tolerance


def test_lwpolyline_bulges_are_exact_arcs_and_the_polyline_one_closed_contour() -> None:
    # square 20 x 20 whose top edge bulges out into a semicircle (bulge 1 = 180 degrees)
    def build(doc, msp):
        msp.add_lwpolyline([(0, 0, 0, 0, 0), (20, 0, 0, 0, 0), (20, 20, 0, 0, 1), (0, 20, 0, 0, 0)],
                           format="xyseb", close=True)

    (c,), _ = read(dxf(build))
    assert c.closed
    shift = c.points.min(axis=0)  # the corner (0, 0) is a vertex
    pts = c.points - shift
    top = pts[pts[:, 1] > 20 + 1e-9]
    assert len(top) > 10
    assert np.allclose(np.linalg.norm(top - (10, 20), axis=1), 10, atol=1e-6)
    exact = np.vstack([[(0, 20), (0, 0), (20, 0), (20, 20)],
                       np.column_stack([10 + 10 * np.cos(np.linspace(0, np.pi, 2001)),
                                        20 + 10 * np.sin(np.linspace(0, np.pi, 2001))])])
    assert point_polyline_distance(exact, np.vstack([pts, pts[:1]])).max() <= 0.02 + 1e-6
    assert c.length_mm == pytest.approx(60 + np.pi * 10, abs=0.05)


def test_ellipse_spline_and_polyline2d() -> None:
    ctrl = [(0, 0), (10, 20), (30, -10), (40, 10)]

    def build(doc, msp):
        msp.add_ellipse((0, 0), major_axis=(20, 0), ratio=0.5)
        msp.add_spline(ctrl)
        msp.add_polyline2d([(0, 0), (5, 5), (10, 0)], close=False)

    ellipse, spline, poly = read(dxf(build))[0]
    assert ellipse.closed and not spline.closed and not poly.closed
    shift = ellipse.points.mean(axis=0)  # the ellipse is symmetric about its centre (0, 0)
    e = ellipse.points - shift
    assert np.allclose((e[:, 0] / 20) ** 2 + (e[:, 1] / 10) ** 2, 1, atol=1e-6)
    assert np.allclose(spline.points[0] - shift, (0, 0), atol=1e-6)
    assert np.allclose(spline.points[-1] - shift, (40, 10), atol=1e-6)
    assert np.allclose(poly.points - shift, [(0, 0), (5, 5), (10, 0)], atol=1e-9)


def test_spline_flattening_within_tolerance_of_its_exact_evaluation() -> None:
    from scipy.interpolate import BSpline

    cv = [(0, 0), (10, 30), (30, -20), (50, 25), (70, 0)]

    def build(doc, msp):
        msp.add_open_spline(cv, degree=3)

    (c,), _ = read(dxf(build))
    # clamped uniform cubic B-spline (the DXF open spline), evaluated by scipy
    exact = BSpline(np.array([0, 0, 0, 0, 1, 2, 2, 2, 2], float), np.array(cv, float), 3)(np.linspace(0, 2, 20001))
    shift = c.points[0] - exact[0]
    assert point_polyline_distance(exact + shift, c.points).max() <= 0.02 * 1.05


def test_units_are_converted_to_mm() -> None:
    def build(doc, msp):
        msp.add_line((0, 0), (2, 0))

    for units, mm in ((1, 50.8), (4, 2.0), (5, 20.0), (6, 2000.0), (0, 2.0)):
        (c,), report = read(dxf(build, units=units))
        assert c.length_mm == pytest.approx(mm, rel=1e-12), units
    with pytest.raises(UnreadableDrawingError):
        read(dxf(build, units=18))  # astronomical units


def test_insert_blocks_nested_scaled_and_arrayed() -> None:
    def build(doc, msp):
        hole = doc.blocks.new("HOLE")
        hole.add_circle((0, 0), 2)
        pair = doc.blocks.new("PAIR")
        pair.add_blockref("HOLE", (0, 0))
        pair.add_blockref("HOLE", (10, 0), dxfattribs={"xscale": 2, "yscale": 1})
        msp.add_blockref("PAIR", (100, 100), dxfattribs={"rotation": 90})
        ref = msp.add_blockref("HOLE", (0, 0))
        ref.dxf.row_count, ref.dxf.column_count, ref.dxf.row_spacing, ref.dxf.column_spacing = 2, 3, 10, 10
        ref.dxf.row_count = 2  # MINSERT array of 2 x 3

    contours, report = read(dxf(build))
    assert len(contours) == 2 + 6 and all(c.closed for c in contours)
    lengths = np.array([c.length_mm for c in contours])
    assert np.sum(np.abs(lengths - 2 * np.pi * 2) < 0.05) == 7  # 6 arrayed + 1 in PAIR
    # the scaled copy is an ellipse of radii 4 x 2 (perimeter 19.377 mm), rotated 90 degrees with
    # PAIR: its centre is (100, 110), its long axis along y
    ellipse = contours[int(np.argmax(lengths))]
    centres = np.array([(c.points.min(axis=0) + c.points.max(axis=0)) / 2 for c in contours])
    e = ellipse.points - centres[int(np.argmax(lengths))]
    assert np.allclose((e[:, 0] / 2) ** 2 + (e[:, 1] / 4) ** 2, 1.0, atol=0.011)  # on the ellipse (bbox centre +-0.02)
    assert ellipse.length_mm == pytest.approx(19.377, abs=0.05)
    offset = centres[int(np.argmax(lengths))] - centres[-1]  # the MINSERT's last copy is at (20, 10)
    assert offset == pytest.approx((80.0, 100.0), abs=0.02)


def test_layers_selectable_and_hidden_layers_skipped() -> None:
    def build(doc, msp):
        doc.layers.add("SEAM")
        doc.layers.add("NOTES")
        off = doc.layers.add("OFF")
        off.off()
        msp.add_line((0, 0), (10, 0), dxfattribs={"layer": "SEAM"})
        msp.add_line((0, 5), (10, 5), dxfattribs={"layer": "NOTES"})
        msp.add_line((0, 9), (10, 9), dxfattribs={"layer": "OFF"})
        msp.add_text("T", dxfattribs={"layer": "NOTES"})

    data = dxf(build)
    contours, report = read(data)
    assert len(contours) == 2 and report.dropped == {"hidden_layer": 1, "unsupported_text": 1}
    contours, report = read(data, DrawingOptions(scale="document", layers=("SEAM", "OFF")))
    assert len(contours) == 2 and report.dropped == {"other_layer": 2}
    with pytest.raises(UnknownLayerError, match="SEAM"):
        read(data, DrawingOptions(layers=("SEEM",)))


def test_width_scale_fits_the_extent() -> None:
    def build(doc, msp):
        msp.add_line((0, 0), (50, 0))
        msp.add_line((0, 0), (0, 10))

    contours, report = read(dxf(build), DrawingOptions(), Placement(width_mm=200))
    assert report.picture_size_mm == pytest.approx((200, 40))
    assert contours[0].length_mm == pytest.approx(200)


def test_broken_entities_are_dropped_by_recovery_and_nothing_left_is_no_contours() -> None:
    with pytest.raises(NoContoursError, match="nothing to draw"):
        read(b"  0\nSECTION\n  2\nENTITIES\n  0\nLINE\n 10\nnot-a-number\n")
