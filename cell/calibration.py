"""Calibration of a cell from touched joint angles: the fit report and writing it (CLI and daemon).

``tracecell calibrate`` (cell/cmd_calibrate.py) and the daemon's ``calibrate/<target>`` query
(docs/zenoh-api.md) share these: forward kinematics of the cell's robot turns the joint angles
into tool-tip positions (``plane``) or flange poses (``tool``), :mod:`planning.calibration` fits
them, and :mod:`cell.robot_file` writes the result, keeping backups.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from cell.robot_file import robot_file_for, write_tool_offset, write_work_plane
from cell.settings import CellSettings
from planning.calibration import (
    DEFAULT_MAX_RESIDUAL_MM,
    DEFAULT_MIN_ORIENTATION_SPREAD,
    DEFAULT_MIN_SPREAD_MM,
    CalibrationError,
    fit_plane,
    fit_tool,
)
from planning.errors import RobotModelError
from planning.kinematics.fk import ForwardKinematics
from planning.kinematics.model import RobotModel, load_robot
from planning.workplane import WorkPlane

log = logging.getLogger(__name__)

TARGETS = ("plane", "tool")


@dataclass(frozen=True)
class FitOptions:
    """Refusal thresholds (see :func:`planning.calibration.fit_plane` / ``fit_tool``)."""

    max_residual_mm: float = DEFAULT_MAX_RESIDUAL_MM
    min_spread_mm: float = DEFAULT_MIN_SPREAD_MM
    min_orientation_spread: float = DEFAULT_MIN_ORIENTATION_SPREAD


def fit_report(model: RobotModel, target: str, joints_rad: np.ndarray, options: FitOptions) -> dict[str, Any]:
    """Fit ``target`` (``plane`` or ``tool``) from joint angles (N, 6) rad; JSON-ready (mm).

    Raises :class:`~planning.calibration.CalibrationError` when the fit is refused.
    """
    q = np.asarray(joints_rad, dtype=float)
    if target == "plane":
        tcp = ForwardKinematics(model).fk(q)
        fit = fit_plane(tcp[:, :3, 3], tcp[0, :3, 2], options.max_residual_mm, options.min_spread_mm)
        r = fit.plane.rotation
        return {
            "target": "plane", "points_mm": tcp[:, :3, 3].tolist(),
            "max_residual_mm": fit.max_residual_mm, "rms_residual_mm": fit.rms_residual_mm,
            "work_plane": {"origin_mm": fit.plane.origin_mm.tolist(), "x_axis": r[:, 0].tolist(),
                           "y_axis": r[:, 1].tolist(), "normal": r[:, 2].tolist()},
        }
    flange = ForwardKinematics(dataclasses.replace(model, tool_offset_mm=np.eye(4))).fk(q)
    fit = fit_tool(flange, options.max_residual_mm, options.min_orientation_spread)
    return {
        "target": "tool", "max_residual_mm": fit.max_residual_mm, "rms_residual_mm": fit.rms_residual_mm,
        "offset_mm": fit.offset_mm.tolist(), "tip_mm": fit.tip_mm.tolist(),
    }


def describe(report: dict[str, Any]) -> list[str]:
    """The report as lines for a terminal."""
    def mm(values: list[float], digits: int = 4) -> list[float]:
        return np.round(values, digits).tolist()

    if report["target"] == "plane":
        lines = [f"point {i}: tool tip at {mm(p)} mm (base frame)" for i, p in enumerate(report["points_mm"], start=1)]
        lines.append(f"plane fitted: flatness residual max {report['max_residual_mm']:.4f} mm, "
                     f"RMS {report['rms_residual_mm']:.4f} mm")
        plane = report["work_plane"]
        lines.append(f"  origin_mm {mm(plane['origin_mm'])}")
        lines += [f"  {name} {mm(plane[name], 6)}" for name in ("x_axis", "y_axis", "normal")]
        return lines
    return [
        f"tool fitted: residual max {report['max_residual_mm']:.4f} mm, RMS {report['rms_residual_mm']:.4f} mm",
        f"  offset_mm {mm(report['offset_mm'])} (flange frame)",
        f"  touched point {mm(report['tip_mm'])} mm (base frame)",
    ]


def write_report(report: dict[str, Any], cell_config: Path, robot: str, cell_id: str) -> dict[str, str | None]:
    """Write a fit into the cell's robot file (see :func:`cell.robot_file.robot_file_for`);
    returns ``written`` (the robot file), ``backup`` (its backup) and ``cell_backup`` (the
    ``cell.toml`` backup when the cell was pointed at a new copy of its preset, else None)."""
    path, cell_backup = robot_file_for(cell_config, robot, cell_id)
    if report["target"] == "plane":
        plane = report["work_plane"]
        saved, _ = write_work_plane(path, WorkPlane.from_axes(plane["origin_mm"], plane["x_axis"], plane["normal"]))
    else:
        saved, _ = write_tool_offset(path, np.asarray(report["offset_mm"]))
    return {"written": str(path), "backup": str(saved), "cell_backup": None if cell_backup is None else str(cell_backup)}


class CalibrationRequest(BaseModel):
    """The payload of ``calibrate/<target>``: the touched joint angles (rad), the thresholds and
    whether to write the result."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    joints_rad: list[tuple[float, float, float, float, float, float]] = Field(min_length=1, max_length=100)
    write: bool = False
    max_residual_mm: float = Field(default=DEFAULT_MAX_RESIDUAL_MM, gt=0)
    min_spread_mm: float = Field(default=DEFAULT_MIN_SPREAD_MM, gt=0)
    min_orientation_spread: float = Field(default=DEFAULT_MIN_ORIENTATION_SPREAD, gt=0)


class RemoteCalibration:
    """The daemon's ``calibrate/<target>`` queryable: fit with the cell's robot, write its robot file.

    :param cell_config: the daemon's ``cell.toml``.
    :param settings: the current settings (``cell.robot``, ``cell.id``).
    """

    def __init__(self, cell_config: Path, settings: Callable[[], CellSettings]) -> None:
        self._config = cell_config
        self._settings = settings
        self._robot: str | None = None  # the robot file written here, once a preset cell has one
        self._lock = threading.Lock()

    def handle(self, target: str, payload: bytes) -> dict[str, Any]:
        """The reply: ``{"target", "report", "written", "backup", "cell_backup"}`` or an error."""
        if target not in TARGETS:
            return {"error": "unknown_target", "details": f"calibrate/{target}: the targets are {', '.join(TARGETS)}"}
        try:
            request = CalibrationRequest.model_validate(json.loads(payload or b"null"))
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            return {"error": "invalid_json", "details": str(exc)}
        except ValidationError as exc:
            return {"error": "invalid_request", "details": exc.errors(include_url=False, include_context=False)}
        options = FitOptions(request.max_residual_mm, request.min_spread_mm, request.min_orientation_spread)
        with self._lock:
            settings = self._settings()
            robot = self._robot or settings.cell.robot
            try:
                report = fit_report(load_robot(robot), target, np.array(request.joints_rad), options)
            except CalibrationError as exc:
                return {"error": exc.code, "details": str(exc)}
            except RobotModelError as exc:
                return {"error": "robot_model_error", "details": str(exc)}
            if not request.write:
                return {"target": target, "report": report, "written": None}
            try:
                written = write_report(report, self._config, robot, settings.cell.id)
            except OSError as exc:
                return {"error": "write_failed", "details": f"{type(exc).__name__}: {exc}", "report": report}
            self._robot = written["written"]
        log.info("calibration: %s written to %s (backup %s); restart the daemon to plan with it",
                 target, written["written"], written["backup"])
        return {"target": target, "report": report, **written}
