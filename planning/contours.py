"""Public entry points: a raster picture or polylines in mm -> contours on the work plane.

Raster pictures: grey -> threshold (:mod:`planning.picture`) -> ``cv2.findContours`` with
``RETR_CCOMP`` (outer boundaries and holes alike become contours) and ``CHAIN_APPROX_NONE`` (every
boundary pixel) -> pixel centres mapped to mm by a :class:`~planning.placement.Placement` ->
contours under a minimum area / length dropped (and counted per reason in the report) ->
optional Douglas-Peucker simplification with a tolerance in mm. Every contour is cleaned
(:mod:`planning.cleaning`: zero-length steps, one-pixel spurs, out-and-back retraces of
one-pixel strokes and tiny loops removed, before and after simplification; counted in the
report's ``cleaned``), so what leaves this module is a chain the trajectory stage can fit.

Polylines are taken as millimetres in the work-plane frame, exactly as given (no placement, no
size filter: they were drawn on purpose); they are validated, de-duplicated and optionally
simplified.
"""

from __future__ import annotations

import logging
import math
import os
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np
from pydantic import Field

from planning.cleaning import CleaningCounts, clean_chain
from planning.contour import Contour
from planning.errors import (
    FeatureTooSmallError,
    InvalidContoursError,
    NoContoursError,
    TooManyContoursError,
    TooManyPointsError,
)
from planning.options_model import SettingsModel
from planning.picture import ThresholdOptions, binarise, load_grey
from planning.placement import Placement

log = logging.getLogger(__name__)

Polyline = Sequence[Sequence[float]] | Mapping[str, Any]
"""A list of [x, y] mm (closed), or ``{"points": [[x, y], ...], "closed": bool}``."""

MAX_COORD_MM = 1.0e6
"""Largest accepted |x| or |y| of a given polyline point, mm (1 km: far beyond any cell)."""

DROP_DEGENERATE = "degenerate"
DROP_AREA = "area_below_min"
DROP_LENGTH = "length_below_min"
DROP_COLLAPSED = "collapsed_by_simplification"
POLYLINE_LOOP_STEPS = 2
"""Given polylines lose only exact out-and-back retraces (A B A: a cusp no spline can follow);
their steps can be long, so a loop of a few of them is a real shape (a figure eight's lobe)."""
DROP_CLEANED = "collapsed_by_cleaning"
"""A contour that was nothing but spurs, retraces and tiny loops (:mod:`planning.cleaning`)."""


class ExtractionOptions(SettingsModel):
    """How contours are extracted, filtered, simplified and bounded.

    Attributes:
        threshold: grey -> foreground rule (pictures only).
        min_area_mm2: picture contours enclosing less area are dropped, mm^2.
        min_length_mm: picture contours shorter than this (closed length) are dropped, mm.
        simplify_tol_mm: 0 keeps every boundary point; > 0 simplifies each contour with
            Douglas-Peucker so that no original point is farther than this from it, mm.
        max_pixels: largest accepted picture (width x height), px.
        max_contours: most contours accepted after filtering.
        max_points: most points accepted over all kept contours after simplification.
    """

    threshold: ThresholdOptions = Field(default_factory=ThresholdOptions)
    min_area_mm2: float = Field(default=1.0, ge=0)
    min_length_mm: float = Field(default=2.0, ge=0)
    simplify_tol_mm: float = Field(default=0.0, ge=0)
    max_pixels: int = Field(default=40_000_000, gt=0)
    max_contours: int = Field(default=5000, gt=0)
    max_points: int = Field(default=2_000_000, gt=0)


@dataclass(frozen=True)
class ContourReport:
    """What extraction found and what it did with it.

    Attributes:
        source: "picture" or "polylines".
        image_size_px: (width, height) of the picture, px; None for polylines.
        mm_per_px: the placement's scale, mm; None for polylines.
        picture_size_mm: (width, height) of the whole picture on the plane, mm; for polylines,
            of the bounding box of the kept contours.
        found: contours found (picture) or given (polylines).
        kept: contours returned; ``found == kept + sum(dropped.values())``.
        dropped: reason -> number of contours dropped for it.
        total_points: points over all kept contours.
        total_length_mm: drawn length over all kept contours (closing segments included), mm.
        cleaned: points removed from the kept contours by cleaning, by kind
            (:class:`planning.cleaning.CleaningCounts`: ``repeated_points``, ``retrace_points``,
            ``loop_points``).
    """

    source: str
    image_size_px: tuple[int, int] | None
    mm_per_px: float | None
    picture_size_mm: tuple[float, float]
    found: int
    kept: int
    dropped: dict[str, int]
    total_points: int
    total_length_mm: float
    cleaned: dict[str, int] = field(default_factory=lambda: CleaningCounts().to_dict())

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (lists for pairs, plain ints and floats)."""
        return {
            "source": self.source,
            "image_size_px": list(self.image_size_px) if self.image_size_px else None,
            "mm_per_px": self.mm_per_px,
            "picture_size_mm": list(self.picture_size_mm),
            "found": self.found,
            "kept": self.kept,
            "dropped": dict(sorted(self.dropped.items())),
            "total_points": self.total_points,
            "total_length_mm": self.total_length_mm,
            "cleaned": dict(self.cleaned),
        }


def _kept_rows(source32: np.ndarray, kept32: np.ndarray, closed: bool) -> np.ndarray:
    """Indices into ``source32`` of the rows ``approxPolyDP`` kept, in drawing order.

    The result of ``approxPolyDP`` is a subsequence (cyclic when ``closed``) of its input rows;
    repeated values are resolved by always taking the next occurrence along the polyline.
    """
    positions: dict[bytes, list[int]] = {}
    for i, row in enumerate(source32):
        positions.setdefault(row.tobytes(), []).append(i)
    n = len(source32)
    for start in positions[kept32[0].tobytes()] if closed else [0]:
        offsets: list[int] = []
        cursor = 0
        for row in kept32:
            later = [o for o in ((c - start) % n for c in positions[row.tobytes()]) if o >= cursor]
            if not later:
                break
            cursor = min(later)
            offsets.append(cursor)
            cursor += 1
        else:
            return (np.asarray(offsets, dtype=np.intp) + start) % n
    raise RuntimeError("approxPolyDP returned points that are not a subsequence of its input")


def simplify(points: np.ndarray, closed: bool, tol_mm: float) -> np.ndarray:
    """Douglas-Peucker simplification (``cv2.approxPolyDP``) keeping a subset of ``points``.

    Args:
        points: (n, 2) float64, mm.
        closed: whether the polyline closes back on its first point.
        tol_mm: largest allowed distance of a dropped point from the result, mm; 0 = no change.

    Returns:
        (m, 2) float64: original rows of ``points`` (exact values), in their order along the
        polyline (a closed one may start at another of its points); the end points of an open
        polyline are always kept.
    """
    if tol_mm <= 0 or len(points) < 3:
        return points
    # approxPolyDP works in float32: centre first so that float32 keeps ~1e-7 of the extent.
    rel32 = (points - points.mean(axis=0)).astype(np.float32)
    kept32 = cv2.approxPolyDP(rel32.reshape(-1, 1, 2), tol_mm, closed).reshape(-1, 2)
    return points[_kept_rows(rel32, kept32, closed)]


def check_limits(contours: Sequence[Contour], options: ExtractionOptions) -> None:
    """Raise TooManyContoursError / TooManyPointsError when ``contours`` exceed the limits of
    ``options`` (every contour source calls this: pictures, polylines, drawings, raster modes)."""
    if len(contours) > options.max_contours:
        raise TooManyContoursError(
            f"{len(contours):,} contours exceed the limit of {options.max_contours:,}; "
            "raise min_area_mm2 / min_length_mm, simplify the picture or raise max_contours"
        )
    n_points = sum(c.n_points for c in contours)
    if n_points > options.max_points:
        raise TooManyPointsError(
            f"{n_points:,} contour points exceed the limit of {options.max_points:,}; "
            "set simplify_tol_mm (e.g. 0.05), use a smaller picture or raise max_points"
        )


def contour_report(
    source: str,
    image_size_px: tuple[int, int] | None,
    mm_per_px: float | None,
    picture_size_mm: tuple[float, float],
    found: int,
    contours: Sequence[Contour],
    dropped: Counter[str],
    cleaned: CleaningCounts,
) -> ContourReport:
    """The :class:`ContourReport` of the kept ``contours`` (mm) of one source."""
    return ContourReport(
        source=source,
        image_size_px=image_size_px,
        mm_per_px=mm_per_px,
        picture_size_mm=picture_size_mm,
        found=found,
        kept=len(contours),
        dropped=dict(dropped),
        total_points=sum(c.n_points for c in contours),
        total_length_mm=float(sum(c.length_mm for c in contours)),
        cleaned=cleaned.to_dict(),
    )


def _raster_order(chains: Sequence[np.ndarray]) -> list[int]:
    """Indices of pixel chains (each (n, 2) x, y px, n >= 1) sorted by their top-most, then
    left-most pixel (then the longer chain first; ties keep the given order). One numpy pass
    over all the chains' pixels: a noisy picture has thousands of chains, most of them dropped
    later."""
    if not chains:
        return []
    sizes = np.array([len(c) for c in chains], dtype=np.int64)
    starts = np.r_[0, np.cumsum(sizes)[:-1]]
    pixels = np.concatenate(chains).astype(np.int64)
    top = np.minimum.reduceat(pixels[:, 1], starts)
    on_top = pixels[:, 1] == np.repeat(top, sizes)
    left = np.minimum.reduceat(np.where(on_top, pixels[:, 0], np.iinfo(np.int64).max), starts)
    return np.lexsort((-sizes, left, top)).tolist()  # stable: as sorted() by (top, left, -size)


class _Largest:
    """The largest contour dropped for its size (to tell the user how much larger to place the
    picture)."""

    def __init__(self) -> None:
        self.count = 0
        self.area_mm2 = 0.0
        self.length_mm = 0.0
        self.extent_mm = (0.0, 0.0)

    def add(self, chain_mm: np.ndarray, area_mm2: float, length_mm: float) -> None:
        """Count one dropped contour ((n, 2) mm relative to anything, area mm^2, length mm)."""
        self.count += 1
        if area_mm2 > self.area_mm2:
            self.area_mm2, self.length_mm = area_mm2, length_mm
            extent = np.ptp(chain_mm, axis=0)
            self.extent_mm = (float(extent[0]), float(extent[1]))

    def advice(self, options: ExtractionOptions, shape: tuple[int, ...], scale: float) -> str:
        """What to change so that the largest dropped feature is kept: the width to place the
        picture at (mm), from how the area and the length grow with the scale."""
        grow = max(math.sqrt(options.min_area_mm2 / self.area_mm2) if self.area_mm2 > 0 else math.inf,
                   options.min_length_mm / self.length_mm if self.length_mm > 0 else math.inf)
        width_now = scale * shape[1]
        w, h = self.extent_mm
        return (
            f"the largest feature, {w:.3g} x {h:.3g} mm ({self.area_mm2:.3g} mm^2, "
            f"{self.length_mm:.3g} mm round), is below the smallest drawable feature: raise "
            f"width_mm to at least {math.ceil(width_now * grow * 1.01):g} mm (now {width_now:.4g}) "
            "or lower min_area_mm2 / min_length_mm"
        )


def contours_from_picture(
    source: bytes | bytearray | memoryview | str | os.PathLike[str],
    placement: Placement = Placement(),
    options: ExtractionOptions = ExtractionOptions(),
) -> tuple[list[Contour], ContourReport]:
    """Closed contours (outer boundaries and holes) of a PNG/JPEG picture, in mm on the plane.

    Each contour is the chain of boundary pixel centres of one foreground region or hole, mapped
    by ``placement``. Contours come in raster order of their top-most, left-most pixel.

    Args:
        source: PNG/JPEG bytes or the path of a PNG/JPEG file.
        placement: scale, centre and orientation of the picture on the work plane.
        options: threshold, minimum sizes, simplification and limits.

    Returns:
        The closed contours (mm, work-plane frame) and the report.

    Raises:
        EmptyPictureError, UnreadablePictureError, PictureTooLargeError: bad picture data.
        NoContoursError: no foreground at all, or every contour degenerate (one pixel wide).
        FeatureTooSmallError: every contour is below the minimum sizes (the message says how
            wide to place the picture).
        TooManyContoursError, TooManyPointsError: over ``max_contours`` / ``max_points``.
    """
    grey = load_grey(source, options.max_pixels)
    mask = binarise(grey, options.threshold)
    chains_raw, _ = cv2.findContours(mask, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_NONE)
    chains = [c.reshape(-1, 2) for c in chains_raw]
    shape = grey.shape
    scale = placement.scale(shape)
    size_mm = placement.size_mm(shape)
    if not chains:
        raise NoContoursError(
            f"the {shape[1]} x {shape[0]} px picture has no foreground after thresholding "
            f"({options.threshold.method}); it looks blank: check the picture, or set a fixed "
            "threshold level or the inversion"
        )
    dropped: Counter[str] = Counter()
    cleaned = CleaningCounts()
    contours: list[Contour] = []
    largest = _Largest()
    for i in _raster_order(chains):
        chain = chains[i]
        if len(chain) < 3 or cv2.contourArea(chain) == 0.0:
            dropped[DROP_DEGENERATE] += 1
            continue
        chain, counts = clean_chain(chain, True)
        area_mm2 = cv2.contourArea(chain) * scale**2 if len(chain) >= 3 else 0.0
        length_mm = cv2.arcLength(chain, True) * scale if len(chain) >= 3 else 0.0
        if area_mm2 == 0.0:
            dropped[DROP_CLEANED] += 1
        elif area_mm2 < options.min_area_mm2 or length_mm < options.min_length_mm:
            dropped[DROP_AREA if area_mm2 < options.min_area_mm2 else DROP_LENGTH] += 1
            largest.add(chain * scale, area_mm2, length_mm)
        else:
            if options.simplify_tol_mm > 0:  # in pixels, where the points are exact integers
                eps_px = options.simplify_tol_mm / scale
                chain = cv2.approxPolyDP(chain.reshape(-1, 1, 2), eps_px, True).reshape(-1, 2)
                chain, again = clean_chain(chain, True)
                counts += again
            if len(chain) < 3:
                dropped[DROP_COLLAPSED] += 1
            else:
                cleaned += counts
                contours.append(Contour(placement.to_plane(chain, shape), closed=True))
    if not contours:
        reasons = ", ".join(f"{n} {reason}" for reason, n in sorted(dropped.items()))
        text = (f"all {len(chains)} contours of the picture were dropped ({reasons}) with "
                f"min_area_mm2={options.min_area_mm2}, min_length_mm={options.min_length_mm} at "
                f"{scale:.4g} mm/px")
        if largest.count:
            raise FeatureTooSmallError(text + "; " + largest.advice(options, shape, scale))
        raise NoContoursError(
            text + "; every contour is a stroke or speck one pixel wide (no area to trace round): "
            "draw strokes at least 2 px wide, or place the picture larger (width_mm) or lower "
            "the minimums"
        )
    check_limits(contours, options)
    report = contour_report(
        "picture", (shape[1], shape[0]), scale, size_mm, len(chains), contours, dropped, cleaned
    )
    log.info(
        "picture %d x %d px -> %d of %d contours kept (%s dropped), %d points",
        shape[1], shape[0], report.kept, report.found, sum(dropped.values()), report.total_points,
    )
    return contours, report


def _parse_polyline(index: int, polyline: Polyline) -> tuple[np.ndarray, bool]:
    """Validate one polyline: (n, 2) finite float64 points without repeats, and ``closed``."""
    closed: Any = True
    raw: Any = polyline
    if isinstance(polyline, Mapping):
        unknown = set(polyline) - {"points", "closed"}
        if unknown or "points" not in polyline:
            raise InvalidContoursError(
                f"polyline {index}: a mapping needs 'points' and optionally 'closed'"
                + (f", not {sorted(map(str, unknown))}" if unknown else "")
            )
        raw, closed = polyline["points"], polyline.get("closed", True)
        if not isinstance(closed, bool):
            raise InvalidContoursError(f"polyline {index}: 'closed' must be true or false")
    if isinstance(raw, (str, bytes)) or not isinstance(raw, (Sequence, np.ndarray)):
        raise InvalidContoursError(f"polyline {index}: points must be a list of [x, y] in mm")
    try:
        arr = np.asarray(raw)
    except (ValueError, TypeError):
        raise InvalidContoursError(
            f"polyline {index}: points must be a list of [x, y] pairs of numbers"
        ) from None
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.dtype.kind not in "iuf":
        raise InvalidContoursError(
            f"polyline {index}: points must be a list of [x, y] pairs of numbers, got an array "
            f"of shape {arr.shape} ({arr.dtype})"
        )
    pts = arr.astype(np.float64)
    bad = ~(np.abs(pts) <= MAX_COORD_MM).all(axis=1)  # also catches NaN and inf
    if bad.any():
        first = int(np.argmax(bad))
        raise InvalidContoursError(
            f"polyline {index}: point {first} {pts[first].tolist()} is not a finite coordinate "
            f"within +-{MAX_COORD_MM:g} mm; every coordinate must be a finite mm value"
        )
    if len(pts):
        keep = np.ones(len(pts), dtype=bool)
        keep[1:] = (pts[1:] != pts[:-1]).any(axis=1)
        pts = pts[keep]
    if closed:
        while len(pts) > 1 and (pts[-1] == pts[0]).all():
            pts = pts[:-1]
    need = 3 if closed else 2
    if len(pts) < need:
        raise InvalidContoursError(
            f"polyline {index}: a {'closed' if closed else 'open'} polyline needs at least "
            f"{need} distinct points, got {len(pts)} after removing repeats"
        )
    return pts, closed


def clean_given(
    points: np.ndarray, closed: bool, simplify_tol_mm: float
) -> tuple[np.ndarray, CleaningCounts, str | None]:
    """A given chain (polyline or flattened drawing path, mm) cleaned of exact retraces
    (:data:`POLYLINE_LOOP_STEPS`), simplified to ``simplify_tol_mm`` and cleaned again.

    Guarantee: when the drop reason is None the chain has at least 3 (closed) / 2 (open) points
    and the guarantees of :func:`planning.cleaning.clean_chain`; otherwise the reason is
    :data:`DROP_CLEANED` or :data:`DROP_COLLAPSED` and the chain is not to be drawn.
    """
    need = 3 if closed else 2
    pts, counts = clean_chain(points, closed, POLYLINE_LOOP_STEPS)
    if len(pts) < need:
        return pts, counts, DROP_CLEANED
    pts, again = clean_chain(simplify(pts, closed, simplify_tol_mm), closed, POLYLINE_LOOP_STEPS)
    if len(pts) < need:
        return pts, counts + again, DROP_COLLAPSED
    return pts, counts + again, None


def contours_from_polylines(
    polylines: Sequence[Polyline],
    options: ExtractionOptions = ExtractionOptions(),
) -> tuple[list[Contour], ContourReport]:
    """Contours given directly as polylines in mm, in the work-plane frame, taken as they are.

    Args:
        polylines: each a list of [x, y] mm (a closed polyline), or a mapping
            ``{"points": [[x, y], ...], "closed": bool}`` (``closed`` defaults to True).
            Consecutive repeated points, and a closing point equal to the first, are removed.
        options: ``simplify_tol_mm`` and the limits apply; the minimum sizes and the threshold
            do not (given polylines are never filtered by size).

    Returns:
        The contours in the given order and the report (``source="polylines"``).

    Raises:
        InvalidContoursError: naming the index of a malformed polyline (not a list of [x, y],
            NaN/inf, fewer than 2 (open) / 3 (closed) distinct points), or no polylines.
        NoContoursError: every polyline collapsed under simplification.
        TooManyContoursError, TooManyPointsError: over ``max_contours`` / ``max_points``.
    """
    if isinstance(polylines, (str, bytes, Mapping)) or not isinstance(
        polylines, (Sequence, np.ndarray)
    ):
        raise InvalidContoursError("polylines must be a list of polylines")
    if len(polylines) == 0:
        raise InvalidContoursError("no polylines given: pass at least one list of [x, y] in mm")
    if len(polylines) > options.max_contours:
        raise TooManyContoursError(
            f"{len(polylines):,} polylines exceed the limit of {options.max_contours:,}; "
            "merge them or raise max_contours"
        )
    dropped: Counter[str] = Counter()
    cleaned = CleaningCounts()
    contours: list[Contour] = []
    for index, polyline in enumerate(polylines):
        pts, closed = _parse_polyline(index, polyline)
        pts, counts, reason = clean_given(pts, closed, options.simplify_tol_mm)
        if reason is not None:
            dropped[reason] += 1
        else:
            cleaned += counts
            contours.append(Contour(pts, closed=closed))
    if not contours:
        reasons = ", ".join(f"{n} {reason}" for reason, n in sorted(dropped.items()))
        raise NoContoursError(
            f"all {len(polylines)} polylines collapsed to too few points ({reasons}) with "
            f"simplify_tol_mm={options.simplify_tol_mm}: a polyline that only goes out and back "
            "over the same points has no path to trace; lower the tolerance or give distinct "
            "points"
        )
    check_limits(contours, options)
    every = np.vstack([c.points for c in contours])
    extent = every.max(axis=0) - every.min(axis=0)
    report = contour_report(
        "polylines", None, None, (float(extent[0]), float(extent[1])), len(polylines),
        contours, dropped, cleaned,
    )
    log.info("%d polylines -> %d contours, %d points", report.found, report.kept,
             report.total_points)
    return contours, report
