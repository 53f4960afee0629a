"""Filling closed polygons into a pixel mask by their winding number, under a fill rule.

SVG fills each element by its ``fill-rule``: ``nonzero`` (a point is inside when the element's
subpaths wind round it a non-zero number of times: two overlapping subpaths drawn the same way
round both fill, a glyph's counter drawn the other way round stays a hole) or ``evenodd`` (inside
when it is enclosed an odd number of times). Different elements are painted one over another, so
the ink is the union of their fills.

Pixel ``(row, col)`` is sampled at its centre, which is the point ``(col, row)`` of the polygons'
coordinates (the convention of ``cv2.fillPoly``). Each edge adds its direction (+1 downwards, -1
upwards) at the first pixel centre right of where it crosses a row (half-open in y, so a vertex
on a row is counted once); a running sum along the row is then the winding number.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import numpy as np

FillRule = Literal["nonzero", "evenodd"]
FILL_RULES: tuple[FillRule, ...] = ("nonzero", "evenodd")


def winding_numbers(polygons: Sequence[np.ndarray], rows: int, cols: int) -> np.ndarray:
    """Winding number (int32, shape (rows, cols)) of every pixel centre about ``polygons``.

    :param polygons: closed polygons (the last point joins the first), each (n, 2) ``(col, row)``
        in pixel-centre units; they may cross themselves and each other and leave the grid.
    """
    starts = np.vstack([np.asarray(p, dtype=float) for p in polygons])
    ends = np.vstack([np.roll(np.asarray(p, dtype=float), -1, axis=0) for p in polygons])
    y0, y1 = starts[:, 1], ends[:, 1]
    direction = np.sign(y1 - y0).astype(np.int32)
    lo = np.clip(np.ceil(np.minimum(y0, y1)), 0, rows)
    hi = np.clip(np.ceil(np.maximum(y0, y1)), 0, rows)  # rows r with min <= r < max
    counts = (hi - lo).astype(np.int64)
    counts[direction == 0] = 0
    diff = np.zeros((rows, cols + 1), dtype=np.int32)
    if counts.sum() == 0:
        return diff[:, :cols]
    edge = np.repeat(np.arange(len(starts)), counts)
    first = np.repeat(lo.astype(np.int64), counts)
    row = first + (np.arange(len(edge)) - np.repeat(np.cumsum(counts) - counts, counts))
    x0, x1 = starts[edge, 0], ends[edge, 0]
    t = (row - y0[edge]) / (y1[edge] - y0[edge])
    crossing = x0 + t * (x1 - x0)
    col = np.clip(np.floor(crossing).astype(np.int64) + 1, 0, cols)  # first centre strictly right
    np.add.at(diff, (row, col), direction[edge])
    return np.cumsum(diff[:, :cols], axis=1, dtype=np.int32)


BAND_PIXELS = 1 << 20
"""Pixels of the mask filled at a time (the winding counts of a band take 4 bytes a pixel)."""


def paint(mask: np.ndarray, polygons: Sequence[np.ndarray], rule: FillRule) -> None:
    """Set (255) the pixels of ``mask`` (uint8, (rows, cols)) inside ``polygons`` under ``rule``.

    Work is confined to the polygons' bounding box (many small elements stay cheap) and done in
    bands of about ``BAND_PIXELS`` pixels (a page-sized element needs little extra memory).
    """
    if rule not in FILL_RULES:
        raise ValueError(f"unknown fill rule {rule!r}")
    every = np.vstack(polygons)
    rows, cols = mask.shape
    c0, r0 = np.clip(np.floor(every.min(axis=0)).astype(int), 0, [cols, rows])
    c1, r1 = np.clip(np.ceil(every.max(axis=0)).astype(int) + 1, 0, [cols, rows])
    if c1 <= c0 or r1 <= r0:
        return
    band_rows = max(1, BAND_PIXELS // int(c1 - c0))
    for top in range(int(r0), int(r1), band_rows):
        bottom = min(int(r1), top + band_rows)
        shift = np.array([c0, top], dtype=float)
        winding = winding_numbers([np.asarray(p, dtype=float) - shift for p in polygons], bottom - top, int(c1 - c0))
        inside = winding != 0 if rule == "nonzero" else (winding & 1) == 1
        mask[top:bottom, c0:c1][inside] = 255
