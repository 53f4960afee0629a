"""Command-line options for how a picture becomes contours, shared by ``plan`` and ``submit``:
the raster mode (outline, centerline, fill) and the vector (SVG/DXF) settings."""

from __future__ import annotations

import argparse
import base64
from typing import Any

from planning.picture import JPEG_SOI
from planning.readers.dispatch import sniff_format
from planning.readers.options import RASTER_MODES, SCALES, DrawingOptions

_DEFAULTS = DrawingOptions()


def add_drawing_options(parser: argparse.ArgumentParser) -> None:
    """``--mode``, ``--fill-spacing-mm``, ``--fill-angle-deg``, ``--tolerance-mm``, ``--layer``, ``--scale``."""
    group = parser.add_argument_group("drawing", "how the picture becomes contours")
    group.add_argument("--mode", choices=RASTER_MODES, help="outline (default), centerline or fill (SVG/DXF: of their closed shapes)")
    group.add_argument("--fill-spacing-mm", type=float, help=f"fill: hatch line spacing, mm (default {_DEFAULTS.fill_spacing_mm})")
    group.add_argument("--fill-angle-deg", type=float, help=f"fill: hatch direction, deg (default {_DEFAULTS.fill_angle_deg})")
    group.add_argument("--tolerance-mm", type=float, help=f"SVG/DXF: chord tolerance of curves, mm (default {_DEFAULTS.tolerance_mm})")
    group.add_argument("--layer", action="append", help="DXF: draw this layer (repeatable; default: every visible layer)")
    group.add_argument("--scale", choices=SCALES, help="SVG/DXF: 'width' (--width-mm) or 'document' (the drawing's own size)")


def drawing_fields(args: argparse.Namespace) -> dict[str, Any]:
    """The drawing options the command line gave (DrawingOptions field -> value)."""
    fields = {
        "mode": args.mode, "fill_spacing_mm": args.fill_spacing_mm, "fill_angle_deg": args.fill_angle_deg,
        "tolerance_mm": args.tolerance_mm, "layers": tuple(args.layer) if args.layer else None, "scale": args.scale,
    }
    return {k: v for k, v in fields.items() if v is not None}


def drawing_options(args: argparse.Namespace, vector_format: str | None, width_given: bool) -> DrawingOptions:
    """:class:`DrawingOptions` from the command line; a DXF without ``--width-mm`` keeps its own size."""
    fields = drawing_fields(args)
    if vector_format == "dxf" and not width_given:
        fields.setdefault("scale", "document")
    return DrawingOptions.checked(**fields)


_RASTER_FIELDS = ("mode", "fill_spacing_mm", "fill_angle_deg")
_VECTOR_FIELDS = (*_RASTER_FIELDS, "tolerance_mm", "layers")


def picture_document(data: bytes, fields: dict[str, Any]) -> dict[str, Any]:
    """The job's ``picture`` for file bytes: the format recognised from the content (as the
    planner does), base64 data, and the drawing ``fields`` that apply to that format."""
    kind = sniff_format(data)
    if kind == "raster":
        fmt = "jpeg" if data.startswith(JPEG_SOI) else "png"
        keys = _RASTER_FIELDS
    else:
        fmt, keys = kind, _VECTOR_FIELDS
    picture: dict[str, Any] = {"format": fmt, "data_base64": base64.b64encode(data).decode()}
    picture.update({k: list(v) if isinstance(v, tuple) else v for k, v in fields.items() if k in keys})
    return picture
