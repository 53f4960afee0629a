"""DXF drawings through ezdxf: LINE, LWPOLYLINE / POLYLINE (bulges), ARC, CIRCLE, ELLIPSE,
SPLINE and INSERT (blocks, nested, MINSERT arrays), in the drawing's units, as document mm.

ezdxf reads every DXF version, text or binary, and repairs what CAD programs commonly get
wrong (``ezdxf.recover``); its entities flatten themselves on the true curve: arcs and circles
by sagitta, ellipses and splines by adaptive subdivision to a chord distance. Polylines are
exploded into lines and bulge arcs (``virtual_entities``) and chained back into one path, so a
closed polyline is one closed contour; INSERTs are exploded with their block transform (a
non-uniform scale turns arcs into ellipses exactly).

Before anything is exploded, the number of entities every INSERT expands to is computed per
block (memoised, MINSERT rows x columns included) and the nesting depth checked, so a block bomb
is refused before it is built. An external reference (XREF block) is refused: nothing outside
the bytes is ever read. Layers: ``DrawingOptions.layers`` selects by name (an unknown name is an
error listing the drawing's layers); without it every layer that is on and not frozen is drawn.
Entities on layer "0" inside a block take the INSERT's layer, as in CAD. Units: ``$INSUNITS``
(unitless drawings are taken as mm). Z is ignored: the drawing is projected on its XY plane.
"""

from __future__ import annotations

import io
import logging
from collections import Counter
from collections.abc import Iterator

import numpy as np

from planning.errors import (
    DrawingTooDeepError,
    PlanningError,
    ExternalReferenceError,
    TooManyElementsError,
    UnknownLayerError,
    UnreadableDrawingError,
)
from planning.placement import Placement
from planning.readers.options import DrawingOptions
from planning.readers.vector import DocumentDrawing, PointBudget, plane_scale

log = logging.getLogger(__name__)

MM_PER_UNIT: dict[int, float] = {
    0: 1.0, 1: 25.4, 2: 304.8, 3: 1_609_344.0, 4: 1.0, 5: 10.0, 6: 1000.0, 7: 1.0e6, 8: 25.4e-6,
    9: 0.0254, 10: 914.4, 11: 1.0e-7, 12: 1.0e-6, 13: 1.0e-3, 14: 100.0, 15: 1.0e4, 16: 1.0e5,
}
"""$INSUNITS code -> mm (0 = unitless, taken as mm; exact factors, unlike a rounded table)."""

CURVES = ("LINE", "ARC", "CIRCLE", "ELLIPSE", "SPLINE", "LWPOLYLINE", "POLYLINE")
"""Entity types drawn (INSERT is exploded into these)."""


def _read(data: bytes):
    from ezdxf import recover

    try:
        doc, auditor = recover.read(io.BytesIO(data))
    except Exception as exc:  # noqa: BLE001
        # recover.read is the parser's entry point on untrusted bytes: besides DXFStructureError
        # its repair pass raises whatever the broken structure trips (AssertionError, KeyError,
        # TypeError on a mutated table entry); all of them mean "this is not a readable DXF"
        raise UnreadableDrawingError(f"the DXF could not be read: {type(exc).__name__}: {exc}") from None
    if auditor.has_errors:
        log.info("DXF read with %d unrecoverable errors", len(auditor.errors))
    return doc


def _check_blocks(doc, msp, max_elements: int, max_depth: int) -> None:
    """Refuse XREFs, INSERT cycles, nesting over ``max_depth`` and expansion over ``max_elements``."""
    memo: dict[str, int] = {}
    active: set[str] = set()

    def count(entities, level: int) -> int:
        if level > max_depth:
            raise DrawingTooDeepError(f"DXF blocks nest more than {max_depth} levels deep")
        total = 0
        for entity in entities:
            if entity.dxftype() == "INSERT":
                name = entity.dxf.name
                block = doc.blocks.get(name)
                if block is None:
                    continue
                if block.block is not None and (block.block.is_xref or block.block.is_xref_overlay):
                    raise ExternalReferenceError(
                        f"block {name!r} is an external reference (XREF) to another file; bind it "
                        "into the drawing before export"
                    )
                if name in active:
                    raise DrawingTooDeepError(f"DXF block {name!r} inserts itself (a cycle)")
                if name not in memo:
                    active.add(name)
                    memo[name] = count(block, level + 1)
                    active.discard(name)
                copies = max(1, int(entity.dxf.get("row_count", 1))) * max(1, int(entity.dxf.get("column_count", 1)))
                total += 1 + copies * memo[name]
            else:
                total += 1
            if total > max_elements:
                raise TooManyElementsError(
                    f"with every INSERT expanded the DXF has more than {max_elements:,} entities; "
                    "simplify it or raise max_elements"
                )
        return total

    count(msp, 0)


def _exploded(entities, layer_of_parent: str | None, depth: int) -> Iterator[tuple[object, str]]:
    """(primitive entity in WCS, effective layer), INSERTs expanded (already checked for size)."""
    for entity in entities:
        layer = entity.dxf.get("layer", "0")
        if layer == "0" and layer_of_parent is not None:
            layer = layer_of_parent
        if entity.dxftype() == "INSERT":
            for single in entity.multi_insert():
                yield from _exploded(single.virtual_entities(), layer, depth + 1)
        else:
            yield entity, layer


def _xy(vertices) -> np.ndarray:
    return np.array([(v[0], v[1]) for v in vertices], dtype=float).reshape(-1, 2)


def _chain(pieces: list[np.ndarray]) -> np.ndarray:
    """Join pieces (each (n, 2)) end to start; a piece is reversed when its far end is nearer
    (an ARC entity always runs counter-clockwise, whatever way the polyline went)."""
    first = pieces[0]
    if len(pieces) > 1:
        nxt = pieces[1]
        to_next = min(np.linalg.norm(first[-1] - nxt[0]), np.linalg.norm(first[-1] - nxt[-1]))
        if min(np.linalg.norm(first[0] - nxt[0]), np.linalg.norm(first[0] - nxt[-1])) < to_next:
            first = first[::-1]
    out = [first]
    for piece in pieces[1:]:
        end = out[-1][-1]
        if np.linalg.norm(piece[-1] - end) < np.linalg.norm(piece[0] - end):
            piece = piece[::-1]
        out.append(piece[1:] if np.linalg.norm(piece[0] - end) < 1e-9 else piece)
    return np.vstack(out)


def _flatten(entity, tol: float, budget: PointBudget) -> tuple[np.ndarray, bool] | None:
    """(points in drawing units, closed) of one primitive, or None when it is not a curve."""
    kind = entity.dxftype()

    def take(vertices) -> np.ndarray:
        pts = []
        for v in vertices:
            budget.take(1)
            pts.append((v[0], v[1]))
        return np.array(pts, dtype=float).reshape(-1, 2)

    if kind == "LINE":
        budget.take(2)
        return _xy([entity.dxf.start, entity.dxf.end]), False
    if kind == "ARC":
        return take(entity.flattening(tol)), False
    if kind == "CIRCLE":
        return take(entity.flattening(tol))[:-1], True
    if kind == "ELLIPSE":
        span = (entity.dxf.end_param - entity.dxf.start_param) % (2 * np.pi)
        full = span < 1e-9 or abs(span - 2 * np.pi) < 1e-9
        pts = take(entity.flattening(tol))
        return (pts[:-1], True) if full else (pts, False)
    if kind == "SPLINE":
        pts = take(entity.flattening(tol))
        closed = bool(entity.closed) or (len(pts) > 2 and np.allclose(pts[0], pts[-1], atol=1e-9, rtol=0))
        return (pts[:-1] if closed and np.allclose(pts[0], pts[-1], atol=1e-9, rtol=0) else pts), closed
    if kind in ("LWPOLYLINE", "POLYLINE"):
        if kind == "POLYLINE" and (entity.is_polygon_mesh or entity.is_poly_face_mesh):
            return None
        pieces = [p for p in (_flatten(sub, tol, budget) for sub in entity.virtual_entities()) if p is not None]
        if not pieces:
            return None
        pts = _chain([p for p, _ in pieces])
        closed = bool(entity.is_closed)
        if closed and len(pts) > 1 and np.allclose(pts[0], pts[-1], atol=1e-9, rtol=0):
            pts = pts[:-1]
        return pts, closed
    return None


def read_dxf(data: bytes, placement: Placement, options: DrawingOptions, max_points: int) -> tuple[DocumentDrawing, float]:
    """Read and flatten a DXF; returns the drawing (document mm, y up, framed by the extent of
    the drawn entities as ezdxf's bounding box gives it) and
    the plane scale (plane mm per document mm).

    Raises:
        UnreadableDrawingError: not a DXF, or broken beyond repair; units not supported.
        ExternalReferenceError: an XREF block is inserted.
        DrawingTooDeepError, TooManyElementsError: block nesting or expansion over the limits.
        UnknownLayerError: a selected layer is not in the drawing.
        TooManyPointsError: flattening would need more than ``max_points`` points.
    """
    import ezdxf

    doc = _read(data)
    try:
        return _read_doc(doc, placement, options, max_points)
    except PlanningError:
        raise
    except (ezdxf.DXFError, ValueError, ArithmeticError, IndexError) as exc:
        # ezdxf evaluates entities lazily (explode, transform, flatten) and raises these on values
        # that recovery let through
        raise UnreadableDrawingError(f"the DXF has an entity that cannot be drawn: {type(exc).__name__}: {exc}") from None


def _read_doc(doc, placement: Placement, options: DrawingOptions, max_points: int) -> tuple[DocumentDrawing, float]:
    from ezdxf import bbox

    msp = doc.modelspace()
    units = int(doc.header.get("$INSUNITS", 0) or 0)
    if units not in MM_PER_UNIT:
        raise UnreadableDrawingError(f"the DXF's units ($INSUNITS = {units}) are not a length tracecell supports")
    unit_mm = MM_PER_UNIT[units]
    names = {layer.dxf.name for layer in doc.layers}
    if options.layers is not None:
        unknown = [n for n in options.layers if n not in names]
        if unknown:
            raise UnknownLayerError(
                f"the DXF has no layer {', '.join(map(repr, unknown))}; its layers: {', '.join(sorted(names))}"
            )
        wanted = set(options.layers)
    else:
        wanted = {layer.dxf.name for layer in doc.layers if not (layer.is_off() or layer.is_frozen())}
    _check_blocks(doc, msp, options.max_elements, options.max_depth)

    dropped: Counter[str] = Counter()
    primitives = []
    for entity, layer in _exploded(msp, None, 0):
        kind = entity.dxftype()
        if layer not in wanted and layer in names:
            dropped["other_layer" if options.layers is not None else "hidden_layer"] += 1
        elif kind not in CURVES or (kind == "POLYLINE" and (entity.is_polygon_mesh or entity.is_poly_face_mesh)):
            dropped[f"unsupported_{kind.lower()}"] += 1
        else:
            primitives.append(entity)
    if not primitives:
        drawing = DocumentDrawing("dxf", found=sum(dropped.values()), dropped=dropped)
        return drawing, 1.0
    box = bbox.extents(primitives, fast=False)  # exact for lines, arcs and circles
    width, height = (box.size.x * unit_mm, box.size.y * unit_mm) if box.has_data else (0.0, 0.0)
    scale = plane_scale(placement, options, width, height)
    tol_units = options.tolerance_mm / scale / unit_mm
    budget = PointBudget(max_points, "DXF")
    paths = []
    for entity in primitives:
        flat = _flatten(entity, tol_units, budget)
        if flat is None:
            dropped[f"unsupported_{entity.dxftype().lower()}"] += 1
            continue
        pts, closed = flat
        if not np.all(np.isfinite(pts)):
            raise UnreadableDrawingError(f"a DXF {entity.dxftype()} has a coordinate that is not a finite number")
        paths.append((pts * unit_mm, closed))
    lo = (box.extmin.x * unit_mm, box.extmin.y * unit_mm) if box.has_data else (0.0, 0.0)
    drawing = DocumentDrawing(
        "dxf", paths=paths, frame_mm=(lo[0], lo[1], width, height),
        y_down=False, found=len(paths) + sum(dropped.values()), dropped=dropped,
    )
    return drawing, scale
