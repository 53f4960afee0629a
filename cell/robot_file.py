"""Write calibrated values into a robot TOML file, keeping a backup of what it replaces.

The work plane goes to ``[work_plane]`` (``origin_mm``, ``x_axis``, ``normal``: with
:meth:`~planning.workplane.WorkPlane.from_axes` they give back the fitted rotation exactly), the
tool offset to ``[tool] offset_mm`` (mm, flange frame). Only those lines change: comments, the
other keys and their order stay as written. The new text is loaded back with
:func:`~planning.kinematics.load_robot` before it replaces the file, so a file the cell cannot
load is never written; the previous file is first copied to ``<file>.<UTC time>.bak``.

A cell whose ``cell.robot`` names a preset (``config/robots/``) gets its own copy of the preset,
``robot-<cell id>.toml`` next to its ``cell.toml``, and ``cell.robot`` is pointed at it (absolute
path; ``cell.toml`` is backed up the same way): shipped presets are never edited.
"""

from __future__ import annotations

import re
import shutil
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from config import config_path
from planning.kinematics import load_robot
from planning.kinematics.model import RobotModel
from planning.workplane import WorkPlane


def _toml_vector(values: Sequence[float] | np.ndarray) -> str:
    return "[" + ", ".join(repr(float(v) + 0.0) for v in values) + "]"


def set_keys(text: str, section: str, values: dict[str, str], comment: str = "") -> str:
    """``text`` with ``key = value`` lines of ``[section]`` replaced (added when missing; the
    section too). ``values`` maps keys to TOML value text. A ``comment`` replaces the comment
    lines right under the section's header (which described the values replaced)."""
    lines = text.splitlines()
    header = re.compile(r"^\s*\[([^\[\]]+)\]\s*(#.*)?$")
    start = next((i for i, line in enumerate(lines) if (m := header.match(line)) and m.group(1).strip() == section), None)
    if start is None:
        lines += ["", f"[{section}]"] + ([f"# {comment}"] if comment else []) + [f"{k} = {v}" for k, v in values.items()]
        return "\n".join(lines) + "\n"
    if comment:
        described = start + 1
        while described < len(lines) and lines[described].lstrip().startswith("#"):
            described += 1
        lines[start + 1:described] = [f"# {comment}"]
    end = next((i for i in range(start + 1, len(lines)) if header.match(lines[i])), len(lines))
    pending = dict(values)
    for i in range(start + 1, end):
        m = re.match(r"^(\s*)([A-Za-z0-9_-]+)\s*=", lines[i])
        if m and m.group(2) in pending:
            lines[i] = f"{m.group(1)}{m.group(2)} = {pending.pop(m.group(2))}"
    lines[start + 1:start + 1] = [f"{k} = {v}" for k, v in pending.items()]
    return "\n".join(lines) + "\n"


def _utc_now() -> str:
    return time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime())


def backup(path: Path) -> Path:
    """Copy ``path`` to ``<path>.<UTC time>.bak`` (a new name each time); returns the copy."""
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
    target = path.with_name(f"{path.name}.{stamp}.bak")
    n = 1
    while target.exists():
        n += 1
        target = path.with_name(f"{path.name}.{stamp}-{n}.bak")
    shutil.copy2(path, target)
    return target


def _replace_checked(path: Path, text: str) -> RobotModel:
    """Write ``text`` to ``path`` after checking that it loads as a robot; returns the model."""
    trial = path.with_name(f".{path.name}.new.toml")
    trial.write_text(text)
    try:
        model = load_robot(trial)
    except Exception:
        trial.unlink()
        raise
    trial.replace(path)
    return model


def robot_file_for(cell_config: Path, robot: str, cell_id: str) -> tuple[Path, Path | None]:
    """The robot TOML that calibration writes for a cell, and the ``cell.toml`` backup if the
    cell had to be pointed at a new copy of its preset (else None).

    :param cell_config: the cell's ``cell.toml``.
    :param robot: its ``cell.robot`` value (a preset name or a TOML path).
    :param cell_id: its ``cell.id``.
    """
    if robot.endswith(".toml"):
        return Path(robot).expanduser().resolve(), None
    target = cell_config.parent / f"robot-{cell_id}.toml"
    if not target.exists():
        shutil.copy2(config_path("robots", f"{robot}.toml"), target)
    saved = backup(cell_config)
    text = set_keys(cell_config.read_text(), "cell", {"robot": f'"{target.resolve()}"'})
    cell_config.write_text(text)
    return target.resolve(), saved


def write_work_plane(path: Path, plane: WorkPlane) -> tuple[Path, RobotModel]:
    """Store ``plane`` in the robot file ``path``; returns the backup and the reloaded model."""
    saved = backup(path)
    text = set_keys(path.read_text(), "work_plane", {
        "origin_mm": _toml_vector(plane.origin_mm),
        "x_axis": _toml_vector(plane.rotation[:, 0]),
        "normal": _toml_vector(plane.rotation[:, 2]),
    }, comment=f"measured by tracecell calibrate plane, {_utc_now()}")
    return saved, _replace_checked(path, text)


def write_tool_offset(path: Path, offset_mm: np.ndarray) -> tuple[Path, RobotModel]:
    """Store the flange->tip translation (mm) in the robot file ``path``; returns the backup and
    the reloaded model."""
    saved = backup(path)
    text = set_keys(path.read_text(), "tool", {"offset_mm": _toml_vector(offset_mm)},
                    comment=f"flange -> tool tip, mm: measured by tracecell calibrate tool, {_utc_now()}")
    return saved, _replace_checked(path, text)
