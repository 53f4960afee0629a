"""The job a client submits, its states, and the error codes the cell reports for it.

A job is plain JSON (see ``tracecell schema`` for the JSON Schema of :class:`JobSpec`). Lengths
are mm on the work plane, speeds mm/s. Every field except the picture is optional: what a job
leaves out comes from the cell's configuration (``[planning]`` in ``cell.toml``).
"""

from __future__ import annotations

import base64
import binascii
import enum
import uuid
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from planning.ordering import METHODS

JOB_ID_PATTERN = r"^[A-Za-z0-9_.-]{1,64}$"
"""Client-chosen job ids: letters, digits, ``_``, ``.``, ``-``; 1 to 64 characters."""


class JobState(str, enum.Enum):
    """Life cycle: queued -> planning -> ready -> running -> done | failed | cancelled | interrupted.

    A dry-run job goes planning -> done. Any non-final state may end ``failed`` or ``cancelled``.
    """

    QUEUED = "queued"
    PLANNING = "planning"
    READY = "ready"
    RUNNING = "running"
    DONE = "done"
    FAILED = "failed"
    CANCELLED = "cancelled"
    INTERRUPTED = "interrupted"

    @property
    def final(self) -> bool:
        """True for the states a job never leaves."""
        return self in FINAL_STATES


FINAL_STATES = frozenset({JobState.DONE, JobState.FAILED, JobState.CANCELLED, JobState.INTERRUPTED})


class ErrorCode(str, enum.Enum):
    """Cell-level error codes (planning errors keep their own codes, e.g. ``unreadable_picture``)."""

    PAYLOAD_TOO_LARGE = "payload_too_large"
    INVALID_JSON = "invalid_json"
    INVALID_JOB = "invalid_job"
    TOO_MANY_CONTOURS = "too_many_contours"
    TOO_MANY_POINTS = "too_many_points"
    DUPLICATE_ID = "duplicate_id"
    QUEUE_FULL = "queue_full"
    SHUTTING_DOWN = "shutting_down"
    STORAGE_ERROR = "storage_error"
    UNKNOWN_JOB = "unknown_job"
    NOT_CANCELLABLE = "not_cancellable"
    NOT_RUNNING = "not_running"
    INVALID_SPEED = "invalid_speed"
    PLANNER_CRASHED = "planner_crashed"
    PLANNING_TIMEOUT = "planning_timeout"
    INTERNAL_ERROR = "internal_error"
    DAEMON_RESTARTED = "daemon_restarted"
    EXECUTOR_ERROR = "executor_error"
    REPOSITION_FAILED = "reposition_failed"


_STRICT = ConfigDict(extra="forbid", allow_inf_nan=False)
Point = tuple[float, float]


class _EncodedPicture(BaseModel):
    """Picture bytes, base64-encoded (standard alphabet, padding optional)."""

    model_config = _STRICT
    data_base64: str = Field(min_length=1)

    @field_validator("data_base64")
    @classmethod
    def _decodes(cls, value: str) -> str:
        try:
            base64.b64decode(value + "=" * (-len(value) % 4), validate=True)
        except (binascii.Error, ValueError) as exc:
            raise ValueError(f"not valid base64: {exc}") from None
        return value

    def data(self) -> bytes:
        """The picture bytes."""
        return base64.b64decode(self.data_base64 + "=" * (-len(self.data_base64) % 4))


class _ModedPicture(_EncodedPicture):
    """How the picture's ink becomes contours (``mode``)."""

    mode: Literal["outline", "centerline", "fill"] = Field(
        default="outline", description="outline: ink boundaries; centerline: the ink's centre lines; fill: hatch lines"
    )
    fill_spacing_mm: float = Field(default=1.0, ge=0.05, le=100, description="fill: distance between hatch lines, mm")
    fill_angle_deg: float = Field(default=45.0, ge=-360, le=360, description="fill: hatch direction from the plane's x axis, deg")


class RasterPicture(_ModedPicture):
    """A PNG or JPEG image."""

    format: Literal["png", "jpeg"]


class VectorPicture(_ModedPicture):
    """An SVG or DXF drawing (curves flattened within ``tolerance_mm`` on the plane); in
    ``centerline`` / ``fill`` mode its closed shapes are the ink, its open strokes stay as drawn."""

    format: Literal["svg", "dxf"]
    tolerance_mm: float = Field(default=0.02, ge=0.001, le=1.0, description="largest chord error of flattened curves, mm")
    layers: list[Annotated[str, Field(min_length=1, max_length=255)]] | None = Field(
        default=None, max_length=1000, description="DXF: the layers to draw (default: every visible layer)"
    )


class ContourSpec(BaseModel):
    """One contour in mm in the work-plane frame; ``closed`` joins the last point to the first."""

    model_config = _STRICT
    points: list[Point] = Field(min_length=2)
    closed: bool = True


class ContourPicture(BaseModel):
    """Contours given directly, mm in the work-plane frame (no placement is applied).

    Each item is either a bare list of ``[x, y]`` points (closed) or ``{"points", "closed"}``.
    """

    model_config = _STRICT
    contours: list[ContourSpec | Annotated[list[Point], Field(min_length=2)]] = Field(min_length=1)

    def polylines(self) -> list[dict[str, object]]:
        """The contours as planning polylines: ``{"points": [[x, y], ...], "closed": bool}``."""
        out: list[dict[str, object]] = []
        for item in self.contours:
            spec = item if isinstance(item, ContourSpec) else ContourSpec(points=item)
            out.append({"points": [list(p) for p in spec.points], "closed": spec.closed})
        return out

    def size_error(self, max_contours: int, max_points: int) -> tuple[ErrorCode, str] | None:
        """The limit these contours break (code, message), or None: checked before planning."""
        if len(self.contours) > max_contours:
            return ErrorCode.TOO_MANY_CONTOURS, f"{len(self.contours):,} contours exceed the limit of {max_contours:,}"
        n_points = sum(len(c.points if isinstance(c, ContourSpec) else c) for c in self.contours)
        if n_points > max_points:
            return ErrorCode.TOO_MANY_POINTS, f"{n_points:,} contour points exceed the limit of {max_points:,}"
        return None


class PlacementSpec(BaseModel):
    """Where a raster picture lands on the work plane. Give at most one of the two sizes."""

    model_config = _STRICT
    width_mm: float | None = Field(
        default=None, gt=0, description="picture width on the plane, mm; neither size: the cell's [planning] width_mm"
    )
    mm_per_px: float | None = Field(default=None, gt=0, description="size of one pixel, mm")
    origin_mm: Point = Field(default=(0.0, 0.0), description="where the picture centre lands, mm")
    y_up: bool = Field(default=True, description="image row 0 at the top (largest plane y)")
    scale: Literal["width", "document"] | None = Field(
        default=None,
        description="SVG/DXF: 'width' (width_mm sets the size) or 'document' (the drawing's own size); "
        "default: 'document' for DXF unless width_mm is given, else 'width'",
    )

    @model_validator(mode="after")
    def _one_size(self) -> PlacementSpec:
        if self.width_mm is not None and self.mm_per_px is not None:
            raise ValueError("give width_mm or mm_per_px, not both")
        return self


class JobSpec(BaseModel):
    """A drawing job as submitted (JSON). Omitted optional fields take the cell's defaults."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, title="tracecell job")

    id: str | None = Field(
        default=None, pattern=JOB_ID_PATTERN, description="client-chosen id; assigned (uuid4 hex) if absent"
    )
    picture: RasterPicture | VectorPicture | ContourPicture
    placement: PlacementSpec = Field(default_factory=PlacementSpec)
    drawing_speed_mm_s: float | None = Field(
        default=None, gt=0, le=1000,
        description="drawing speed, mm/s (> 0); absent: the cell's [planning.trajectory] draw_speed_mm_s",
    )
    clearance_mm: float | None = Field(
        default=None, ge=0, le=500,
        description="travel height above the plane, mm (above the cell's draw_height_mm); "
        "absent: the cell's [planning.trajectory] clearance_mm",
    )
    method: str | None = Field(
        default=None, description=f"ordering method: {', '.join(sorted(METHODS))}; absent: the cell's [planning] method"
    )
    seed: int | None = Field(
        default=None, ge=0, le=2**32 - 1, description="random seed of the ordering; absent: the cell's [planning] seed"
    )
    start_mm: Point | None = Field(default=None, description="tool start (x, y) on the plane, mm; absent: below the home pose")
    return_to_start: bool | None = Field(
        default=None, description="travel back to the start at the end; absent: the cell's [planning] return_to_start"
    )
    dry_run: bool = Field(default=False, description="plan and validate only, never move the arm")
    preview: bool = Field(
        default=False, description="run the whole plan in the air, lifted by the clearance height along the plane normal"
    )
    priority: int = Field(default=0, ge=-1000, le=1000, description="higher runs first; FIFO within a priority")

    @field_validator("method")
    @classmethod
    def _known_method(cls, value: str | None) -> str | None:
        if value is not None and value not in METHODS:
            raise ValueError(f"unknown ordering method {value!r}; choose one of {', '.join(sorted(METHODS))}")
        return value


def new_job_id() -> str:
    """A fresh job id (uuid4 hex)."""
    return uuid.uuid4().hex


def job_schema() -> dict[str, object]:
    """JSON Schema of a job (what ``tracecell schema`` prints)."""
    return JobSpec.model_json_schema()
