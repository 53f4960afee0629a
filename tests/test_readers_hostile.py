"""Hostile drawings are refused with their documented code before they cost memory or time,
nothing outside the document is ever opened, and fuzzed input only ever ends in contours or a
PlanningError."""

from __future__ import annotations

import socket
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from planning.contour import Contour
from planning.contours import ExtractionOptions
from planning.errors import (
    DrawingTooDeepError,
    ExternalReferenceError,
    ForbiddenMarkupError,
    PlanningError,
    TooManyElementsError,
    TooManyPointsError,
)
from planning.placement import Placement
from planning.readers.dispatch import contours_from_drawing
from planning.readers.options import DrawingOptions
from support_drawings import dxf, svg

DOC = DrawingOptions(scale="document")


def read(data: bytes, drawing: DrawingOptions = DOC):
    return contours_from_drawing(data, Placement(), ExtractionOptions(), drawing)


def refused_quickly(data: bytes, error: type[PlanningError], drawing: DrawingOptions = DOC) -> PlanningError:
    start = time.process_time()
    with pytest.raises(error) as info:
        read(data, drawing)
    assert time.process_time() - start < 10.0  # a bomb is refused, not expanded
    return info.value


def test_billion_laughs_is_refused() -> None:
    entities = '<!ENTITY a0 "laugh">' + "".join(
        f'<!ENTITY a{k} "{("&a%d;" % (k - 1)) * 10}">' for k in range(1, 10)
    )
    data = f'<?xml version="1.0"?><!DOCTYPE svg [{entities}]><svg xmlns="http://www.w3.org/2000/svg"><text>&a9;</text></svg>'
    err = refused_quickly(data.encode(), ForbiddenMarkupError)
    assert err.code == "forbidden_markup"


def test_external_entity_and_plain_doctype_are_refused() -> None:
    data = b'<?xml version="1.0"?><!DOCTYPE svg [<!ENTITY x SYSTEM "file:///etc/passwd">]><svg xmlns="http://www.w3.org/2000/svg"><text>&x;</text></svg>'
    refused_quickly(data, ForbiddenMarkupError)
    doctype = b'<!DOCTYPE svg PUBLIC "-//W3C//DTD SVG 1.1//EN" "http://www.w3.org/Graphics/SVG/1.1/DTD/svg11.dtd"><svg xmlns="http://www.w3.org/2000/svg"/>'
    refused_quickly(doctype, ForbiddenMarkupError)


def test_deep_nesting_is_refused() -> None:
    depth = 20_000
    data = svg("<g>" * depth + '<path d="M0 0 L1 1" stroke="black"/>' + "</g>" * depth)
    assert refused_quickly(data, DrawingTooDeepError).code == "drawing_too_deep"


def test_use_fan_out_is_refused_before_expansion() -> None:
    body = '<defs><path id="u0" d="M0 0 L1 1" stroke="black"/>'
    for k in range(1, 10):  # 10^9 paths once expanded
        body += f'<g id="u{k}">' + f'<use href="#u{k - 1}"/>' * 10 + "</g>"
    body += '</defs><use href="#u9"/>'
    assert refused_quickly(svg(body), TooManyElementsError).code == "too_many_elements"


def test_use_cycles_are_refused() -> None:
    refused_quickly(svg('<g id="a"><use href="#b"/></g><g id="b"><use href="#a"/></g>'), DrawingTooDeepError)
    refused_quickly(svg('<g id="a"><use href="#a"/></g>'), DrawingTooDeepError)


@pytest.mark.parametrize(
    "body",
    [
        '<use href="other.svg#part"/>',
        '<use xlink:href="http://example.invalid/a.svg#x"/>',
        '<image href="file:///etc/passwd" width="10" height="10"/>',
        '<style>@import url("theme.css");</style>',
        '<rect width="10" height="10" fill="url(http://example.invalid/p.svg#g)"/>',
        '<rect width="10" height="10" style="fill: url(other.svg#g)"/>',
    ],
)
def test_external_references_are_refused(body: str) -> None:
    assert refused_quickly(svg(body), ExternalReferenceError).code == "external_reference"


def test_internal_references_and_embedded_images_are_fine() -> None:
    data = svg(
        '<defs><linearGradient id="g"/></defs><rect width="10" height="10" fill="url(#g)"/>'
        '<image href="data:image/png;base64,iVBORw0KGgo=" width="5" height="5"/>'
    )
    contours, report = read(data)
    assert len(contours) == 1 and report.dropped == {"embedded_image": 1}


@pytest.mark.parametrize(
    "body",
    [
        '<circle cx="0" cy="0" r="1e9" stroke="black" fill="none"/>',
        '<path d="M 0 0 C 1e300 1e300 -1e300 1e300 5 5" stroke="black" fill="none"/>',
        '<g transform="scale(1e9)"><path d="M 0 0 Q 5 9 10 0 T 20 0 T 30 0" stroke="black" fill="none"/></g>',
    ],
    ids=["huge-circle", "overflowing-cubic", "scaled-quadratics"],
)
def test_billions_of_flattened_points_are_refused_before_they_are_made(body: str) -> None:
    drawing = DrawingOptions(scale="document", tolerance_mm=0.001)
    err = refused_quickly(svg(body), TooManyPointsError, drawing)
    assert err.code == "too_many_points"


def test_no_file_or_network_access_while_reading(monkeypatch: pytest.MonkeyPatch) -> None:
    data = svg('<defs><rect id="r" width="3" height="3"/></defs><use href="#r"/><circle cx="5" cy="5" r="2"/>')
    dxf_data = dxf(lambda doc, msp: msp.add_circle((0, 0), 5))
    import ezdxf  # noqa: F401  (imported before the guards: importing reads module files)
    import svgelements  # noqa: F401

    def forbidden(*args, **kwargs):
        raise AssertionError(f"a document made the reader open {args[:1]}")

    monkeypatch.setattr("builtins.open", forbidden)
    monkeypatch.setattr("io.open", forbidden)
    monkeypatch.setattr(socket, "socket", forbidden)
    monkeypatch.setattr(socket, "create_connection", forbidden)
    assert len(read(data)[0]) == 2
    assert len(read(dxf_data)[0]) == 1


def test_dxf_block_bomb_cycle_and_xref_are_refused() -> None:
    def bomb(doc, msp):
        doc.blocks.new("B0").add_line((0, 0), (1, 1))
        for k in range(1, 9):
            block = doc.blocks.new(f"B{k}")
            for j in range(10):
                block.add_blockref(f"B{k - 1}", (j, 0))
        msp.add_blockref("B8", (0, 0))

    refused_quickly(dxf(bomb), TooManyElementsError)

    def array_bomb(doc, msp):
        doc.blocks.new("B").add_line((0, 0), (1, 1))
        ref = msp.add_blockref("B", (0, 0))
        ref.dxf.row_count, ref.dxf.column_count = 30_000, 30_000

    refused_quickly(dxf(array_bomb), TooManyElementsError)

    def cycle(doc, msp):
        a = doc.blocks.new("A")
        b = doc.blocks.new("B")
        a.add_blockref("B", (0, 0))
        b.add_blockref("A", (1, 0))
        msp.add_blockref("A", (0, 0))

    refused_quickly(dxf(cycle), DrawingTooDeepError)

    def xref(doc, msp):
        doc.add_xref_def("parts/bracket.dxf", "BRACKET")
        msp.add_blockref("BRACKET", (0, 0))

    assert refused_quickly(dxf(xref), ExternalReferenceError).code == "external_reference"


def test_dxf_huge_circle_is_refused_by_the_point_budget() -> None:
    data = dxf(lambda doc, msp: msp.add_circle((0, 0), 1e9))
    refused_quickly(data, TooManyPointsError, DrawingOptions(scale="document", tolerance_mm=0.001))


# ------------------------------------------------------------------------------------ fuzzing

NUMBERS = st.one_of(
    st.integers(-200, 200).map(str),
    st.floats(allow_nan=True, allow_infinity=True, width=32).map(repr),
    st.sampled_from(["0", "-0", "1e308", "-1e-320", "nan", "inf", "", "1.5.2", "3mm", "2in", "50%", "e", "--1"]),
)
PATH_TOKENS = st.one_of(NUMBERS, st.sampled_from(list("MmLlHhVvCcSsQqTtAaZz ,")))
TRANSFORMS = st.sampled_from([
    "", "translate(10 5)", "rotate(33 5 5)", "scale(0)", "scale(1e30)", "skewX(89.9999)", "skewY(90)",
    "matrix(1 2 3 4 5 6)", "matrix(0 0 0 0 0 0)", "scale(nan)", "rotate(", "translate(1e308, 1e308)",
])


@st.composite
def svg_elements(draw, depth: int = 0) -> str:
    kind = draw(st.sampled_from(["path", "rect", "circle", "ellipse", "line", "polyline", "polygon", "g", "use", "text"]))
    attrs = {
        "transform": draw(TRANSFORMS),
        "fill": draw(st.sampled_from(["none", "black", "red", "url(#g0)", "#12", ""])),
        "stroke": draw(st.sampled_from(["none", "black", "", "currentColor"])),
        "id": draw(st.sampled_from(["", "g0", "g1", "g2"])),
        "style": draw(st.sampled_from(["", "display:none", "visibility:hidden", "stroke:black;fill:none", ";;:"])),
    }
    if kind == "path":
        attrs["d"] = " ".join(draw(st.lists(PATH_TOKENS, max_size=30)))
    elif kind in ("polyline", "polygon"):
        attrs["points"] = " ".join(draw(st.lists(NUMBERS, max_size=16)))
    elif kind == "use":
        attrs["href"] = draw(st.sampled_from(["#g0", "#g1", "#g2", "#", "#missing"]))
    else:
        for name in ("x", "y", "width", "height", "cx", "cy", "r", "rx", "ry", "x1", "y1", "x2", "y2"):
            if draw(st.booleans()):
                attrs[name] = draw(NUMBERS)
    text = " ".join(f'{k}="{v}"' for k, v in attrs.items() if v)
    if kind == "g" and depth < 3:
        children = "".join(draw(st.lists(svg_elements(depth + 1), max_size=4)))
        return f"<g {text}>{children}</g>"
    if kind == "text":
        return f"<text {text}>hi</text>"
    return f"<{kind} {text}/>"


def check_outcome(data: bytes, drawing: DrawingOptions = DOC) -> None:
    """Either valid contours or a PlanningError with a code; anything else is a bug."""
    try:
        contours, report = read(data, drawing)
    except PlanningError as exc:
        assert exc.code and exc.code != "planning_error" and str(exc)
        return
    assert contours and all(isinstance(c, Contour) for c in contours)
    for c in contours:
        assert np.all(np.isfinite(c.points)) and c.n_points >= (3 if c.closed else 2)
    assert report.kept == len(contours)


FUZZ = settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@FUZZ
@pytest.mark.filterwarnings("error::RuntimeWarning")  # an overflowing coordinate is refused, not warned about
@given(
    body=st.lists(svg_elements(), max_size=6).map("".join),
    width=st.sampled_from(["100mm", "0", "-5mm", "1e40in", "abc", "100", "50%"]),
    viewbox=st.sampled_from(["0 0 100 100", "0 0 0 0", "1 2 3", "nan nan 1 1", None]),
    scale=st.sampled_from(["document", "width"]),
)
def test_fuzzed_svg_documents(body: str, width: str, viewbox: str | None, scale: str) -> None:
    check_outcome(svg(body, width=width, height=width, viewbox=viewbox), DrawingOptions(scale=scale))


SEED_SVG = svg(
    '<g transform="rotate(10)"><path d="M 10 10 C 20 0 40 30 50 10 A 5 5 0 0 1 60 20 Z" fill="none" stroke="black"/>'
    '<circle id="c" cx="70" cy="70" r="10"/><use href="#c" x="-20"/></g>'
)


@FUZZ
@given(st.lists(st.tuples(st.integers(0, len(SEED_SVG) - 1), st.binary(max_size=4), st.integers(0, 4)), max_size=6))
def test_byte_mutated_svg(edits: list[tuple[int, bytes, int]]) -> None:
    data = bytearray(SEED_SVG)
    for pos, insert, delete in edits:
        pos = min(pos, len(data))
        data[pos: pos + delete] = insert
    check_outcome(bytes(data))


def _seed_dxf(doc, msp) -> None:
    block = doc.blocks.new("P")
    block.add_circle((0, 0), 2)
    msp.add_line((0, 0), (10, 0))
    msp.add_arc((5, 5), 3, 10, 200)
    msp.add_lwpolyline([(0, 0, 0, 0, 0.4), (10, 0, 0, 0, 0), (10, 10)], format="xyseb", close=True)
    msp.add_ellipse((20, 20), major_axis=(5, 1), ratio=0.3, start_param=0.2, end_param=4.0)
    msp.add_spline([(0, 0), (3, 5), (6, -2), (9, 4)])
    msp.add_blockref("P", (30, 30), dxfattribs={"xscale": 2, "rotation": 30})


SEED_DXF_LINES = dxf(_seed_dxf).decode().splitlines()


@FUZZ
@given(st.lists(st.tuples(st.integers(0, len(SEED_DXF_LINES) - 1), NUMBERS), max_size=6))
def test_value_mutated_dxf(edits: list[tuple[int, str]]) -> None:
    lines = list(SEED_DXF_LINES)
    for index, value in edits:
        lines[index] = value
    check_outcome("\n".join(lines).encode())


def test_use_resolves_ids_as_the_parser_does() -> None:
    """svgelements takes the *last* element with an id and prefers href over xlink:href; a cycle
    hidden behind a duplicate id or a second href is still a cycle."""
    refused_quickly(svg('<g id="a"/><use id="a" href="#a"/>'), DrawingTooDeepError)
    refused_quickly(svg('<g id="b"/><g id="a"><use xlink:href="#b" href="#a"/></g>'), DrawingTooDeepError)
