"""How a drawing becomes contours: the raster mode, the vector readers' settings and limits."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from planning.errors import InvalidOptionsError

RasterMode = Literal["outline", "centerline", "fill"]
RASTER_MODES: tuple[str, ...] = ("outline", "centerline", "fill")
"""outline: every ink boundary as a closed contour; centerline: the ink's skeleton as strokes
(a pen line drawn once); fill: parallel hatch lines inside the ink (spraying, polishing)."""

SCALES: tuple[str, ...] = ("width", "document")
"""width: the placement's width_mm sets the size; document: the drawing's own physical size."""


@dataclass(frozen=True)
class DrawingOptions:
    """Settings of the readers that are not thresholds or size filters.

    Attributes:
        mode: raster pictures only, see :data:`RASTER_MODES`.
        fill_spacing_mm: distance between neighbouring hatch lines of ``fill``, mm.
        fill_angle_deg: direction of the hatch lines of ``fill``, degrees from the plane's x
            axis (counter-clockwise).
        tolerance_mm: vector drawings: largest distance of the flattened polyline from the true
            curve, mm on the plane (after scaling).
        layers: DXF only: the layers to draw (None = every visible layer).
        scale: vector drawings: "width" (``Placement.width_mm``; SVG: the page's width, DXF: the
            drawing's extent) or "document" (the drawing's own size in mm; a DXF's units).
        max_elements: most drawing elements once every ``<use>`` / INSERT is expanded.
        max_depth: deepest nesting of groups, ``<use>`` chains or blocks.
    """

    mode: RasterMode = "outline"
    fill_spacing_mm: float = 1.0
    fill_angle_deg: float = 45.0
    tolerance_mm: float = 0.02
    layers: tuple[str, ...] | None = None
    scale: Literal["width", "document"] = "width"
    max_elements: int = 100_000
    max_depth: int = 64

    def __post_init__(self) -> None:
        if self.mode not in RASTER_MODES:
            raise InvalidOptionsError(f"mode must be one of {', '.join(RASTER_MODES)}, got {self.mode!r}")
        if self.scale not in SCALES:
            raise InvalidOptionsError(f"scale must be one of {', '.join(SCALES)}, got {self.scale!r}")
        for name, low in (("fill_spacing_mm", 0.01), ("tolerance_mm", 1e-4)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < low:
                raise InvalidOptionsError(f"{name} must be a finite number >= {low} mm, got {value!r}")
        if isinstance(self.fill_angle_deg, bool) or not isinstance(self.fill_angle_deg, (int, float)) or not math.isfinite(self.fill_angle_deg):
            raise InvalidOptionsError(f"fill_angle_deg must be a finite number of degrees, got {self.fill_angle_deg!r}")
        if self.layers is not None:
            if isinstance(self.layers, str) or not all(isinstance(n, str) for n in self.layers):
                raise InvalidOptionsError(f"layers must be a list of layer names, got {self.layers!r}")
            object.__setattr__(self, "layers", tuple(self.layers))
        for name in ("max_elements", "max_depth"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
                raise InvalidOptionsError(f"{name} must be a positive integer, got {value!r}")
