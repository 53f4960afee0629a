"""The tool's position on the work plane from joint angles, with the kinematics of a plan report.

A plan report (``jobs/<id>/plan``, docs/zenoh-api.md) names its robot: a D-H table
``robot.dh`` (rows ``[a_mm, d_mm, alpha_deg, theta_offset_deg]``), the flange->TCP transform
``tool_offset_mm`` (4x4, mm) and the ``work_plane`` (origin in the base frame, mm; rotation whose
columns are the plane's x, y and normal in the base frame). A URDF robot is loaded by its preset
name when this PC has it.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

import numpy as np

log = logging.getLogger(__name__)

Locator = Callable[[list[float]], tuple[float, float, float]]
"""joints (6,) rad -> (x, y, height) of the TCP in the work-plane frame, mm."""


def plane_locator(plan: dict[str, Any]) -> Locator | None:
    """A function from joints (rad) to the TCP's plane coordinates (mm), or None when the plan's
    robot cannot be evaluated here (a URDF arm that is not one of this PC's presets)."""
    origin = np.asarray(plan["work_plane"]["origin_mm"], dtype=np.float64)
    rotation = np.asarray(plan["work_plane"]["rotation"], dtype=np.float64)
    robot = plan["robot"]
    if robot.get("dh") is not None:
        from planning.kinematics.dh import chain_frames

        dh = np.asarray(robot["dh"], dtype=np.float64)
        dh[:, 2:] = np.radians(dh[:, 2:])
        tool = np.asarray(plan["tool_offset_mm"], dtype=np.float64)

        def tcp(q: list[float]) -> np.ndarray:
            return (chain_frames(dh, np.asarray(q, dtype=np.float64)[None, :])[0, 6] @ tool)[:3, 3]
    else:
        from planning.errors import RobotModelError
        from planning.kinematics.fk import Kinematics
        from planning.kinematics.model import load_robot

        try:
            kinematics = Kinematics(load_robot(robot["name"]))
        except RobotModelError as exc:
            log.warning("no tool position for robot %s: %s", robot.get("name"), exc)
            return None

        def tcp(q: list[float]) -> np.ndarray:
            return kinematics.fk(np.asarray(q, dtype=np.float64))[:3, 3]

    def locate(q: list[float]) -> tuple[float, float, float]:
        x, y, h = (tcp(q) - origin) @ rotation
        return float(x), float(y), float(h)

    return locate
