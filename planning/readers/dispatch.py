"""Which reader a picture needs, from its bytes: PNG/JPEG (raster, in one of the three modes),
SVG or DXF (vector). The entry point :func:`contours_from_drawing` is what the pipeline calls for
every ``picture``.

Formats are recognised by content, never by file name: SVG is XML whose root is ``<svg>``
(a UTF-8 BOM and an XML declaration may come first), DXF is the text form's first group
(``0`` / ``SECTION``, optionally after ``999`` comments) or the binary sentinel, PNG and JPEG
their signatures. Compressed SVG (``.svgz``, gzip) is inflated under a size budget
(:mod:`planning.readers.svgz`) and must hold an SVG.
"""

from __future__ import annotations

import os
import re

from planning.contour import Contour
from planning.contours import ContourReport, ExtractionOptions, contours_from_picture
from planning.errors import UnreadablePictureError
from planning.picture import read_source, binarise, load_grey
from planning.placement import Placement
from planning.readers.options import DrawingOptions
from planning.readers.svgz import GZIP_MAGIC, inflate_svgz

_SVG_HEAD = re.compile(rb"^(\xef\xbb\xbf)?\s*(<\?xml[^>]*>\s*)?(<!--.*?-->\s*|<!DOCTYPE[^>]*>\s*)*<(svg|[A-Za-z_][\w.-]*:svg)[\s>/]", re.S)
_DXF_HEAD = re.compile(rb"^\s*(999\s*\r?\n[^\n]*\n\s*)*0\s*\r?\n\s*SECTION\s*\r?\n")
DXF_BINARY = b"AutoCAD Binary DXF\r\n\x1a\x00"


def sniff_format(data: bytes) -> str:
    """"svg", "dxf" or "raster" (PNG/JPEG or anything else: the raster reader names the error).

    gzip data is taken for a compressed SVG; :func:`contours_from_drawing` inflates it and refuses
    it if it holds anything else."""
    head = data[:4096]
    if head.startswith(GZIP_MAGIC):
        return "svg"
    if _SVG_HEAD.match(head) or (head.lstrip().startswith(b"<") and b"<svg" in head):
        return "svg"
    if head.startswith(DXF_BINARY) or _DXF_HEAD.match(head):
        return "dxf"
    return "raster"


def contours_from_drawing(
    source: bytes | bytearray | memoryview | str | os.PathLike[str],
    placement: Placement = Placement(),
    extraction: ExtractionOptions = ExtractionOptions(),
    drawing: DrawingOptions = DrawingOptions(),
) -> tuple[list[Contour], ContourReport]:
    """Contours in mm on the plane of any supported picture (see module docstring).

    Raster pictures follow ``drawing.mode``: ``outline`` (:func:`contours_from_picture`),
    ``centerline`` (:mod:`planning.raster_modes.centerline`) or ``fill``
    (:mod:`planning.raster_modes.fill`). Vector drawings are flattened to ``drawing.tolerance_mm``
    and placed by ``placement`` and ``drawing.scale`` (:mod:`planning.readers.vector`); in
    ``centerline`` or ``fill`` mode their closed shapes are rendered as ink first
    (:mod:`planning.raster_modes.vector_ink`).

    Raises:
        PlanningError subclasses only: each reader documents its own.
    """
    data = read_source(source)
    if data[:2] == GZIP_MAGIC:
        data = inflate_svgz(data)
        if sniff_format(data) != "svg":
            raise UnreadablePictureError("compressed data (gzip) must hold an SVG drawing (.svgz)")
    kind = sniff_format(data) if data else "raster"
    if kind in ("svg", "dxf"):
        from planning.readers.vector import place_drawing

        if kind == "svg":
            from planning.readers.svg import read_svg as read
        else:
            from planning.readers.dxf import read_dxf as read
        document, scale = read(data, placement, drawing, extraction.max_points)
        contours, report, regions = place_drawing(document, placement, scale, extraction)
        if drawing.mode == "outline":
            return contours, report
        from planning.raster_modes.vector_ink import vector_mode

        return vector_mode(contours, regions, report, extraction, drawing)
    if drawing.mode == "outline":
        return contours_from_picture(data, placement, extraction)
    mask = binarise(load_grey(data, extraction.max_pixels), extraction.threshold)
    if drawing.mode == "centerline":
        from planning.raster_modes.centerline import contours_from_centerline

        return contours_from_centerline(mask, placement, extraction)
    from planning.raster_modes.fill import contours_from_fill

    return contours_from_fill(mask, placement, extraction, drawing.fill_spacing_mm, drawing.fill_angle_deg)
