"""Where a raster picture lands on the work plane: pixel -> millimetre mapping.

Pixel coordinates are ``[col, row]`` with the pixel ``(c, r)`` covering ``[c, c+1] x [r, r+1]``
in pixel units, so its centre is at ``(c + 0.5, r + 0.5)``. Image rows go down; the work-plane
frame has x right and y up (mm), so by default rows are flipped.

Only raster pictures are placed: polylines given directly are already in millimetres in the
work-plane frame and are taken exactly as they are (no scaling, no offset).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import cast

import numpy as np

from planning.defaults import OFFLINE_WIDTH_MM
from planning.errors import InvalidPlacementError


def _check_positive(name: str, value: float) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InvalidPlacementError(f"{name} must be a number of millimetres, got {value!r}")
    if not math.isfinite(value) or value <= 0.0:
        raise InvalidPlacementError(
            f"{name} must be a finite size greater than 0, got {value!r}; "
            "give the picture's width on the plane in mm (e.g. width_mm=200) or its scale "
            "(e.g. mm_per_px=0.2)"
        )


@dataclass(frozen=True)
class Placement:
    """Scale, position and orientation of a raster picture on the work plane.

    Give exactly one of ``width_mm`` and ``mm_per_px``; the other follows from the image width.
    If neither is given, ``width_mm`` becomes the offline default
    :data:`planning.defaults.OFFLINE_WIDTH_MM` (the cell passes its own width; so ``Placement()`` places
    the picture 200 mm wide and ``Placement(mm_per_px=0.1)`` works without clearing the width).

    Attributes:
        width_mm: width of the whole picture (all its pixel columns) on the plane, mm.
        mm_per_px: size of one (square) pixel on the plane, mm.
        origin_mm: where the picture's centre lands, (x, y) mm in the work-plane frame.
        y_up: True maps image row 0 (top) to the largest plane y (image rows down, plane y up);
            False keeps the image's downward row direction as plane +y.
    """

    width_mm: float | None = None
    mm_per_px: float | None = None
    origin_mm: tuple[float, float] = (0.0, 0.0)
    y_up: bool = True

    def __post_init__(self) -> None:
        if self.width_mm is not None and self.mm_per_px is not None:
            raise InvalidPlacementError(
                f"give either width_mm ({self.width_mm!r}) or mm_per_px ({self.mm_per_px!r}), "
                "not both: the other one follows from the image width"
            )
        if self.width_mm is None and self.mm_per_px is None:
            object.__setattr__(self, "width_mm", OFFLINE_WIDTH_MM)
        if self.width_mm is not None:
            _check_positive("width_mm", self.width_mm)
        if self.mm_per_px is not None:
            _check_positive("mm_per_px", self.mm_per_px)
        origin = tuple(self.origin_mm)
        if len(origin) != 2 or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
            for v in origin
        ):
            raise InvalidPlacementError(
                f"origin_mm must be two finite numbers (x, y) in mm, got {self.origin_mm!r}"
            )
        object.__setattr__(self, "origin_mm", (float(origin[0]), float(origin[1])))
        if not isinstance(self.y_up, bool):
            raise InvalidPlacementError(f"y_up must be True or False, got {self.y_up!r}")

    def scale(self, image_shape: tuple[int, ...]) -> float:
        """Millimetres per pixel for an image of ``image_shape`` = (rows, cols, ...)."""
        if self.mm_per_px is not None:
            return float(self.mm_per_px)
        cols = int(image_shape[1])
        if cols <= 0:
            raise InvalidPlacementError(f"cannot place an image with {cols} columns")
        return float(cast(float, self.width_mm)) / cols  # set in __post_init__

    def size_mm(self, image_shape: tuple[int, ...]) -> tuple[float, float]:
        """(width, height) of the whole picture on the plane, mm."""
        s = self.scale(image_shape)
        return int(image_shape[1]) * s, int(image_shape[0]) * s

    def to_plane(self, pixels: np.ndarray, image_shape: tuple[int, ...]) -> np.ndarray:
        """Map pixel indices to the work plane.

        Args:
            pixels: (n, 2) pixel indices ``[col, row]`` (integer or fractional); the point used
                is the pixel centre ``(col + 0.5, row + 0.5)``.
            image_shape: (rows, cols, ...) of the image the indices refer to.

        Returns:
            (n, 2) float64, mm, work-plane frame; the picture's centre maps to ``origin_mm`` and
            every pixel centre lies within ``size_mm(image_shape)`` around it.
        """
        px = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
        s = self.scale(image_shape)
        rows, cols = int(image_shape[0]), int(image_shape[1])
        x = (px[:, 0] + 0.5 - cols / 2.0) * s + self.origin_mm[0]
        dy = (px[:, 1] + 0.5 - rows / 2.0) * s
        y = (-dy if self.y_up else dy) + self.origin_mm[1]
        return np.column_stack([x, y])
