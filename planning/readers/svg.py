"""SVG drawings through svgelements: every visible shape as flattened paths in document mm.

svgelements (the parser vpype builds on) resolves what an SVG user expects and we would
otherwise write ourselves: CSS styles, nested groups and transforms, ``viewBox`` with
``preserveAspectRatio``, physical units (mm, cm, in, pt, pc; px at 96 per inch), ``<use>``,
``<defs>`` (not drawn) and every basic shape as path segments. It is given the bytes only after
:func:`planning.readers.xml_guard.check_svg` has refused DTDs, external references and
expansion bombs.

Each shape's segments are flattened in the shape's local coordinates (where an arc is a true
ellipse) and mapped by its full transform afterwards, which is exact for any affine transform
(skews included); the chord count uses the tolerance divided by the transform's largest
stretch. Béziers are mapped first (their control points transform exactly) and flattened in
document units. Rules: a subpath that ends with ``Z``, ends on its start point, or belongs to a
filled shape is a closed contour; a stroke-only open subpath is an open stroke; elements with
neither fill nor stroke, ``display: none`` or ``visibility: hidden`` are not drawn; ``<text>``
and ``<image>`` are counted as dropped (text must be converted to paths; images are never
loaded). svgelements takes 1 mm as 96 x 0.0393701 px, 5.4e-7 more than exact (0.1 um over
200 mm), far below the chord tolerance.
"""

from __future__ import annotations

import io
import logging
import math
from collections import Counter

import numpy as np
import svgelements as se

from planning.errors import PlanningError, UnreadableDrawingError
from planning.raster_modes.winding import FillRule
from planning.readers.flatten import arc_steps, bezier_points, cubic_steps, quadratic_steps
from planning.readers.options import DrawingOptions
from planning.readers.vector import DocumentDrawing, PointBudget, plane_scale
from planning.readers.xml_guard import check_svg
from planning.placement import Placement

log = logging.getLogger(__name__)

MM_PER_PX = 25.4 / 96.0
"""CSS pixel in mm: 96 px per inch (SVG 1.1 and CSS)."""

DROP_TEXT = "text_not_converted"
DROP_IMAGE = "embedded_image"
DROP_INVISIBLE = "invisible"


def _matrix(m: se.Matrix) -> np.ndarray:
    """(2, 3) affine matrix [[a, c, e], [b, d, f]] of an svgelements matrix, px."""
    return np.array([[m.a, m.c, m.e], [m.b, m.d, m.f]], dtype=float)


def _hidden(element: se.SVGElement) -> bool:
    values = element.values
    if str(values.get("visibility", "visible")).strip().lower() in ("hidden", "collapse"):
        return True
    return False


def _paints(element: se.Shape) -> tuple[bool, bool]:
    """(filled, stroked)."""
    fill = element.fill
    stroke = element.stroke
    filled = fill is not None and fill.value is not None and fill.alpha != 0
    stroked = stroke is not None and stroke.value is not None and stroke.alpha != 0
    return filled, stroked


def _fill_rule(element: se.Shape) -> FillRule:
    """The element's ``fill-rule`` (inherited from its groups, attribute or style); ``nonzero``,
    SVG's initial value, when it is absent or not a valid rule."""
    rule = str(element.values.get("fill-rule", "nonzero")).strip().lower()
    return "evenodd" if rule == "evenodd" else "nonzero"


def _subpaths(path: se.Path, affine: np.ndarray, tol_px: float, budget: PointBudget) -> list[tuple[np.ndarray, bool]]:
    """Flattened (points px, ends with Z) per subpath of ``path`` (local coordinates) under ``affine``."""
    lin, shift = affine[:, :2], affine[:, 2]
    stretch = float(np.linalg.svd(lin, compute_uv=False)[0])
    out: list[tuple[np.ndarray, bool]] = []
    pieces: list[np.ndarray] = []
    closed = False

    def finish() -> None:
        if pieces:
            out.append((np.vstack(pieces), closed))

    for seg in path:
        if isinstance(seg, se.Move):
            finish()
            pieces, closed = [], False
            if seg.end is not None:
                pieces.append((lin @ np.array([seg.end.x, seg.end.y]) + shift)[None])
            continue
        if seg.start is None or seg.end is None:
            continue
        if isinstance(seg, (se.Line, se.Close)):
            pts = np.array([[seg.start.x, seg.start.y], [seg.end.x, seg.end.y]]) @ lin.T + shift
            budget.take(1)
            closed = closed or isinstance(seg, se.Close)
        elif isinstance(seg, (se.CubicBezier, se.QuadraticBezier)):
            control = [seg.start, seg.control1, seg.control2, seg.end] if isinstance(seg, se.CubicBezier) else [seg.start, seg.control, seg.end]
            ctrl = np.array([[p.x, p.y] for p in control]) @ lin.T + shift
            steps = cubic_steps(ctrl, tol_px) if len(ctrl) == 4 else quadratic_steps(ctrl, tol_px)
            pts = bezier_points(ctrl, budget.take(steps))
        elif isinstance(seg, se.Arc):
            radius = max(abs(seg.rx or 0.0), abs(seg.ry or 0.0))
            n = budget.take(arc_steps(radius, float(seg.sweep or 0.0), tol_px / max(stretch, 1e-300)))
            pts = np.asarray(seg.npoint(np.linspace(0.0, 1.0, n + 1)), dtype=float) @ lin.T + shift
        else:
            raise UnreadableDrawingError(f"unsupported SVG path segment {type(seg).__name__}")
        if not pieces:
            pieces.append(pts[:1])
        pieces.append(pts[1:])
    finish()
    return out


def read_svg(data: bytes, placement: Placement, options: DrawingOptions, max_points: int) -> tuple[DocumentDrawing, float]:
    """Parse and flatten an SVG; returns the drawing (document mm, y down) and the plane scale
    (plane mm per document mm).

    Raises:
        UnreadableDrawingError, ForbiddenMarkupError, ExternalReferenceError,
        DrawingTooDeepError, TooManyElementsError: see :func:`check_svg`.
        TooManyPointsError: flattening would need more than ``max_points`` points.
        InvalidPlacementError: ``mm_per_px`` given for a vector drawing.
    """
    check_svg(data, options.max_elements, options.max_depth)
    try:
        return _read_checked(data, placement, options, max_points)
    except PlanningError:
        raise
    except (ValueError, TypeError, AttributeError, KeyError, ArithmeticError, IndexError) as exc:
        # svgelements evaluates attributes lazily (lengths, colours, transforms, path data) and
        # raises these on malformed values (a <path> without d is a TypeError, "V 5" before any
        # "M" an AttributeError); the bytes are already known to be safe to parse
        raise UnreadableDrawingError(f"the SVG could not be parsed: {type(exc).__name__}: {exc}") from None


def _read_checked(data: bytes, placement: Placement, options: DrawingOptions, max_points: int) -> tuple[DocumentDrawing, float]:
    doc = se.SVG.parse(io.BytesIO(data), reify=False, ppi=96.0)
    width_px = float(getattr(doc, "width", 0.0) or 0.0)
    height_px = float(getattr(doc, "height", 0.0) or 0.0)
    if not (math.isfinite(width_px) and math.isfinite(height_px)) or width_px < 0 or height_px < 0:
        raise UnreadableDrawingError(f"the SVG page size {width_px} x {height_px} px is not a size")
    scale = plane_scale(placement, options, width_px * MM_PER_PX, height_px * MM_PER_PX)
    tol_px = options.tolerance_mm / scale / MM_PER_PX
    budget = PointBudget(max_points, "SVG")
    drawing = DocumentDrawing("svg", frame_mm=(0.0, 0.0, width_px * MM_PER_PX, height_px * MM_PER_PX), y_down=True)
    dropped: Counter[str] = Counter()
    for number, element in enumerate(doc.elements()):
        if isinstance(element, se.Text):
            dropped[DROP_TEXT] += 1
            continue
        if isinstance(element, se.Image):
            dropped[DROP_IMAGE] += 1
            continue
        if not isinstance(element, se.Shape):
            continue
        filled, stroked = _paints(element)
        if _hidden(element) or not (filled or stroked):
            dropped[DROP_INVISIBLE] += 1
            continue
        path = se.Path(element)
        affine = _matrix(path.transform)
        if not np.all(np.isfinite(affine)):
            raise UnreadableDrawingError("an SVG transform is not finite")
        with np.errstate(over="ignore", invalid="ignore"):  # a coordinate that overflows is refused below
            subpaths = _subpaths(path, affine, tol_px, budget)
        for points_px, ends_with_z in subpaths:
            if not np.all(np.isfinite(points_px)):
                raise UnreadableDrawingError("an SVG path has a coordinate that is not a finite number")
            returns = len(points_px) > 2 and bool(np.allclose(points_px[0], points_px[-1], atol=1e-9, rtol=0.0))
            drawing.paths.append((points_px * MM_PER_PX, ends_with_z or returns or filled))
            drawing.regions.append((number, _fill_rule(element) if filled else None))
    drawing.dropped = dropped
    drawing.found = len(drawing.paths) + sum(dropped.values())
    log.debug("svg %.1f x %.1f mm: %d paths, dropped %s", width_px * MM_PER_PX, height_px * MM_PER_PX,
              len(drawing.paths), dict(dropped))
    return drawing, scale
