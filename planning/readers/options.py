"""How a drawing becomes contours: the raster mode, the vector readers' settings and limits."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field, field_validator

from planning.options_model import SettingsModel

RasterMode = Literal["outline", "centerline", "fill"]
RASTER_MODES: tuple[str, ...] = ("outline", "centerline", "fill")
"""outline: every ink boundary as a closed contour; centerline: the ink's skeleton as strokes
(a pen line drawn once); fill: parallel hatch lines inside the ink (spraying, polishing)."""

SCALES: tuple[str, ...] = ("width", "document")
"""width: the placement's width_mm sets the size; document: the drawing's own physical size."""


class DrawingOptions(SettingsModel):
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
    fill_spacing_mm: float = Field(default=1.0, ge=0.01)
    fill_angle_deg: float = 45.0
    tolerance_mm: float = Field(default=0.02, ge=1e-4)
    layers: tuple[str, ...] | None = None
    scale: Literal["width", "document"] = "width"
    max_elements: int = Field(default=100_000, gt=0)
    max_depth: int = Field(default=64, gt=0)

    @field_validator("layers", mode="before")
    @classmethod
    def _names_not_a_string(cls, value: Any) -> Any:
        if isinstance(value, str):  # pydantic would take it as a sequence of one-letter names
            raise ValueError("layers must be a list of layer names, not one string")
        return value
