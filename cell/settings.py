"""The cell's configuration file (``cell.toml``) as a validated pydantic model.

Relative paths in the file (state directory, zenoh config) are resolved against the folder
holding the file. Unknown keys are errors, so a misspelt key never goes unnoticed.
"""

from __future__ import annotations

import os
import tomllib
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from config import config_path
from planning.ordering import METHODS

DEFAULT_CONFIG = config_path("cell.toml")
"""The shipped configuration: the embedded default (peer mode on loopback, simulated arm)."""


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid")


class CellSection(_Section):
    """Identity and storage of the cell."""

    id: str = Field(default="cell1", pattern=r"^[A-Za-z0-9_-]{1,64}$")
    state_dir: Path | None = None
    robot: str = "jaka-zu7"


class ZenohSection(_Section):
    """How the daemon joins the Zenoh network (the JSON5 file, then these overrides)."""

    config: Path = Path("zenoh.json5")
    prefix: str = Field(default="tracecell", pattern=r"^[A-Za-z0-9_-]+(/[A-Za-z0-9_-]+)*$")
    listen: list[str] = Field(default_factory=list)
    connect: list[str] = Field(default_factory=list)
    heartbeat_period_s: float = Field(default=1.0, gt=0, le=60)
    joints_period_s: float = Field(default=0.1, gt=0, le=10)
    claim_settle_s: float = Field(
        default=1.0, gt=0, le=60,
        description="at start, how long the daemon waits after announcing itself for another daemon of its cell id, s",
    )
    connect_wait_s: float = Field(
        default=5.0, ge=0, le=300,
        description="at start (peer mode), how long to wait for the connect endpoints before that check, s",
    )


class JobsSection(_Section):
    """Limits on what clients may submit."""

    max_payload_bytes: int = Field(default=8_000_000, gt=0)
    max_queued: int = Field(default=1000, gt=0)
    list_limit: int = Field(default=200, gt=0)


class PlanningSection(_Section):
    """Defaults for what a job leaves out, and the planner process's limits."""

    width_mm: float = Field(default=150.0, gt=0)
    method: str = "aco"
    seed: int = Field(default=0, ge=0)
    drawing_speed_mm_s: float = Field(default=50.0, gt=0)
    clearance_mm: float = Field(default=5.0, ge=0)
    leg_height_mm: float = Field(default=1.0, gt=0, description="straight leg off / onto the surface, mm")
    clearance_radius_mm: float = Field(default=2.0, ge=0, description="no clearance needed this close to a move's ends, mm")
    draw_height_mm: float = 0.0
    return_to_start: bool = True
    period_s: float = Field(default=0.008, gt=0)
    timeout_s: float = Field(default=300.0, gt=0)
    max_pixels: int = Field(default=40_000_000, gt=0, description="largest picture, width x height, px")
    max_contours: int = Field(default=5000, gt=0, description="most contours (or polylines) in a job")
    max_points: int = Field(default=500_000, gt=0, description="most contour points over a whole job")

    @field_validator("method")
    @classmethod
    def _known_method(cls, value: str) -> str:
        if value not in METHODS:
            raise ValueError(f"unknown ordering method {value!r}; choose one of {', '.join(sorted(METHODS))}")
        return value


class DriverSection(_Section):
    """Which arm the executor streams to."""

    kind: Literal["sim", "jaka"] = "sim"
    host: str = "127.0.0.1"
    command_port: int = Field(default=10001, ge=0, le=65535)
    status_port: int = Field(default=10000, ge=0, le=65535)
    status_timeout_s: float = Field(default=0.25, gt=0)
    reconnect_period_s: float = Field(default=2.0, gt=0)
    reposition_speed_fraction: float = Field(default=0.25, gt=0, le=1)
    reposition_tolerance_rad: float = Field(default=1e-3, gt=0)
    stream_silence_s: float = Field(
        default=1.0, gt=0, description="a stream process silent this long (no liveness beat) is hung and killed, s"
    )


class SimSection(_Section):
    """The in-process simulated arm (``driver.kind = "sim"``); ports 0 pick free ones."""

    command_port: int = Field(default=0, ge=0, le=65535)
    status_port: int = Field(default=0, ge=0, le=65535)
    status_period_s: float = Field(default=0.03, gt=0)
    power_on_delay_s: float = Field(default=0.2, ge=0)


class ShutdownSection(_Section):
    """What SIGTERM does to a running job."""

    on_sigterm: Literal["stop", "finish"] = "stop"
    finish_timeout_s: float = Field(default=120.0, gt=0)


class RetentionSection(_Section):
    """How long finished jobs (done, failed, cancelled, interrupted) are kept, and how the space is
    given back. Ages are days since the job's last change (fractional days are fine:
    0.000694 d is a minute); jobs in queued, planning, ready or running are never touched."""

    enabled: bool = True
    keep_full_days: float = Field(default=30.0, gt=0, description="full record kept this long, d")
    keep_row_days: float = Field(default=365.0, gt=0, description="row (state, events, error, metrics) kept this long, d")
    check_period_s: float = Field(default=3600.0, gt=0, description="a retention pass this often, s")
    rows_per_step: int = Field(default=50, gt=0, le=10_000, description="most jobs pruned or deleted per step")
    bytes_per_step: int = Field(default=1_000_000, gt=0, description="most stored text dropped per step (beyond one job), bytes")
    pages_per_step: int = Field(default=64, gt=0, le=100_000, description="most pages given back per vacuum step")
    pause_s: float = Field(default=0.05, ge=0, le=10, description="pause between two steps (submissions go first), s")

    @model_validator(mode="after")
    def _row_outlives_record(self) -> RetentionSection:
        if self.keep_row_days < self.keep_full_days:
            raise ValueError(
                f"keep_row_days ({self.keep_row_days}) must be at least keep_full_days ({self.keep_full_days})"
            )
        return self


class CellSettings(_Section):
    """The whole ``cell.toml``."""

    cell: CellSection = Field(default_factory=CellSection)
    zenoh: ZenohSection = Field(default_factory=ZenohSection)
    jobs: JobsSection = Field(default_factory=JobsSection)
    planning: PlanningSection = Field(default_factory=PlanningSection)
    driver: DriverSection = Field(default_factory=DriverSection)
    sim: SimSection = Field(default_factory=SimSection)
    shutdown: ShutdownSection = Field(default_factory=ShutdownSection)
    retention: RetentionSection = Field(default_factory=RetentionSection)

    @property
    def key_prefix(self) -> str:
        """``<prefix>/<cell id>``: every key of this cell starts with it."""
        return f"{self.zenoh.prefix}/{self.cell.id}"


class SettingsError(Exception):
    """The configuration file is missing, not TOML, or fails validation (message says where)."""


def default_state_dir() -> Path:
    """``$STATE_DIRECTORY`` (set by systemd's ``StateDirectory=``), else ``$XDG_STATE_HOME/tracecell``
    (``~/.local/state/tracecell``)."""
    if os.environ.get("STATE_DIRECTORY"):
        return Path(os.environ["STATE_DIRECTORY"].split(":")[0])
    xdg = os.environ.get("XDG_STATE_HOME") or str(Path.home() / ".local" / "state")
    return Path(xdg) / "tracecell"


def load_settings(path: str | Path | None = None) -> CellSettings:
    """Read and validate ``path`` (default: the shipped ``config/cell.toml``).

    Raises:
        SettingsError: unreadable file, bad TOML or invalid values.
    """
    path = Path(path or DEFAULT_CONFIG).expanduser().resolve()
    try:
        with path.open("rb") as f:
            data = tomllib.load(f)
        settings = CellSettings.model_validate(data)
    except OSError as exc:
        raise SettingsError(f"cannot read {path}: {exc}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise SettingsError(f"{path} is not valid TOML: {exc}") from exc
    except ValidationError as exc:
        raise SettingsError(f"{path}: {exc}") from exc
    base = path.parent
    state = settings.cell.state_dir if settings.cell.state_dir is not None else default_state_dir()
    settings.cell.state_dir = (base / state.expanduser()).resolve()
    settings.zenoh.config = (base / settings.zenoh.config.expanduser()).resolve()
    return settings
