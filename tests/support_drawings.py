"""Drawings made by the tests: SVG text, DXF bytes (ezdxf) and synthetic raster strokes."""

from __future__ import annotations

import io
from collections.abc import Callable

import cv2
import numpy as np


def svg(body: str, width: str = "100mm", height: str = "100mm", viewbox: str | None = "0 0 100 100") -> bytes:
    """An SVG document around ``body`` (page ``width`` x ``height``, optional viewBox)."""
    vb = f' viewBox="{viewbox}"' if viewbox else ""
    return (
        f'<svg xmlns="http://www.w3.org/2000/svg" xmlns:xlink="http://www.w3.org/1999/xlink" '
        f'width="{width}" height="{height}"{vb}>{body}</svg>'
    ).encode()


def dxf(build: Callable[[object, object], None], units: int = 4) -> bytes:
    """DXF text bytes of a new R2010 drawing: ``build(doc, modelspace)`` adds the entities."""
    import ezdxf

    doc = ezdxf.new("R2010")
    doc.units = units
    build(doc, doc.modelspace())
    stream = io.StringIO()
    doc.write(stream)
    return stream.getvalue().encode()


def png(mask: np.ndarray) -> bytes:
    """PNG bytes of dark ink (mask > 0) on a white page."""
    ok, data = cv2.imencode(".png", np.where(mask > 0, 0, 255).astype(np.uint8))
    assert ok
    return data.tobytes()


def stroke_mask(curve_px: np.ndarray, width_px: int, shape: tuple[int, int]) -> np.ndarray:
    """uint8 mask (255 ink) of the polyline ``curve_px`` ([col, row] px) drawn ``width_px`` wide
    without anti-aliasing."""
    mask = np.zeros(shape, np.uint8)
    cv2.polylines(mask, [np.round(curve_px * 16).astype(np.int32)], False, 255, width_px, cv2.LINE_8, shift=4)
    return mask
