"""Robot descriptions: joint limits, D-H or URDF kinematics, tool offset, home and work plane.

A robot is described by a TOML file (``config/robots/<name>.toml`` for presets)::

    name = "jaka-zu7"
    description = "where the numbers come from"
    [kinematics]
    dh = [[a_mm, d_mm, alpha_deg, theta_offset_deg], ...]   # 6 rows, standard D-H
    # or: urdf = "arm.urdf" (relative to the TOML file), tool_frame = "flange"
    home_deg = [...]
    [limits]
    position_min_rad = [...]        # URDF arms read position and velocity limits from the
    position_max_rad = [...]        # URDF; these then only fill in joints whose URDF <limit>
    velocity_rad_s = [...]          # lacks them (velocity 0 or absent, infinite position)
    acceleration_rad_s2 = [...]
    jerk_rad_s3 = [...]
    servo_velocity_cap_rad_s = 3.14159   # optional, default pi (see below)
    [tool]
    offset_mm = [x, y, z]           # flange -> TCP translation, mm
    rpy_rad = [r, p, y]             # optional flange -> TCP rotation (roll-pitch-yaw, rad)
    [work_plane]
    origin_mm = [...]               # base frame, mm
    x_axis = [...]
    normal = [...]

Standard D-H: link transform A_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i), theta_i = q_i +
theta_offset_i, base->flange = A_1 ... A_6.

Servo velocity cap: the JAKA servo mode (``servo_j``, the only way a plan is streamed) refuses
joint speeds above 180 deg/s (docs/jaka-tcp-protocol.md, "Servo streaming"), whatever the arm's own
joint speed limit. The loaded ``JointLimits.v_max`` is therefore min(published limit,
``[limits] servo_velocity_cap_rad_s``), default pi rad/s, so that planning and validation use
the stricter value and a plan never fails at streaming time for speed. A driver with a higher
cap may raise it per robot file.
"""

from __future__ import annotations

import logging
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from config import config_path, robot_file
from planning.errors import RobotModelError
from planning.kinematics.urdf import urdf_joint_limits
from planning.workplane import WorkPlane

log = logging.getLogger(__name__)

N_JOINTS = 6
_ROBOTS_DIR = "robots"
SERVO_VELOCITY_CAP_RAD_S = np.pi
"""Default joint speed cap of the servo stream, rad/s (JAKA servo mode: 180 deg/s)."""


def _vec6(values, what: str) -> np.ndarray:
    a = np.array(values, dtype=np.float64)
    if a.shape != (N_JOINTS,) or not np.all(np.isfinite(a)):
        raise RobotModelError(f"{what} must be {N_JOINTS} finite numbers, got {values!r}")
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class JointLimits:
    """Per-joint limits, rad units.

    Attributes:
        q_min, q_max: (6,) position range, rad.
        v_max: (6,) velocity limit, rad/s (> 0).
        a_max: (6,) acceleration limit, rad/s^2 (> 0).
        j_max: (6,) jerk limit, rad/s^3 (> 0).
    """

    q_min: np.ndarray
    q_max: np.ndarray
    v_max: np.ndarray
    a_max: np.ndarray
    j_max: np.ndarray

    def __post_init__(self) -> None:
        for name in ("q_min", "q_max", "v_max", "a_max", "j_max"):
            object.__setattr__(self, name, _vec6(getattr(self, name), f"joint limit {name}"))
        if np.any(self.q_min >= self.q_max):
            raise RobotModelError("joint position limits need q_min < q_max on every joint")
        for name in ("v_max", "a_max", "j_max"):
            if np.any(getattr(self, name) <= 0):
                raise RobotModelError(f"joint limit {name} must be > 0 on every joint")

    def contains(self, q: np.ndarray, tol_rad: float = 0.0) -> np.ndarray:
        """(N,) bool (or scalar for (6,)): every joint of q (rad) inside [q_min, q_max] +- tol."""
        q = np.asarray(q, dtype=np.float64)
        return np.all((q >= self.q_min - tol_rad) & (q <= self.q_max + tol_rad), axis=-1)

    def to_dict(self) -> dict:
        """JSON-ready, rad units: position_min_rad, position_max_rad, velocity_rad_s, ..."""
        return {
            "position_min_rad": self.q_min.tolist(),
            "position_max_rad": self.q_max.tolist(),
            "velocity_rad_s": self.v_max.tolist(),
            "acceleration_rad_s2": self.a_max.tolist(),
            "jerk_rad_s3": self.j_max.tolist(),
        }


@dataclass(frozen=True)
class RobotModel:
    """A 6-axis serial arm.

    Attributes:
        name: preset or file name.
        dh: (6, 4) rows [a_mm, d_mm, alpha_rad, theta_offset_rad], standard D-H with
            theta_i = q_i + theta_offset_i; None for URDF arms.
        urdf_path: absolute path of the URDF (metres inside; converted to mm when built); None
            for D-H arms.
        tool_frame: URDF frame name of the flange (URDF arms); None for D-H arms (the flange is
            the frame of A_1 ... A_6).
        tool_offset_mm: (4, 4) homogeneous flange->TCP transform, translation in mm.
        limits: joint limits.
        home_q: (6,) home joint angles, rad.
        default_work_plane: where a picture goes when the job does not say.
        description: provenance of the numbers.
    """

    name: str
    dh: np.ndarray | None
    urdf_path: str | None
    tool_frame: str | None
    tool_offset_mm: np.ndarray
    limits: JointLimits
    home_q: np.ndarray
    default_work_plane: WorkPlane
    description: str = ""

    def __post_init__(self) -> None:
        if (self.dh is None) == (self.urdf_path is None):
            raise RobotModelError(f"robot {self.name!r}: give exactly one of a D-H table or a URDF")
        if self.dh is not None:
            dh = np.array(self.dh, dtype=np.float64)
            if dh.shape != (N_JOINTS, 4) or not np.all(np.isfinite(dh)):
                raise RobotModelError(f"robot {self.name!r}: D-H table must be 6 rows of 4 numbers")
            dh.setflags(write=False)
            object.__setattr__(self, "dh", dh)
        elif not self.tool_frame:
            raise RobotModelError(f"robot {self.name!r}: a URDF arm needs tool_frame")
        tool = np.array(self.tool_offset_mm, dtype=np.float64)
        if tool.shape != (4, 4) or not np.allclose(tool[3], [0, 0, 0, 1]):
            raise RobotModelError(f"robot {self.name!r}: tool offset must be a 4x4 transform")
        tool.setflags(write=False)
        object.__setattr__(self, "tool_offset_mm", tool)
        object.__setattr__(self, "home_q", _vec6(self.home_q, "home"))
        if not self.limits.contains(self.home_q):
            raise RobotModelError(f"robot {self.name!r}: home pose is outside the position limits")

    def to_dict(self) -> dict:
        """For plan.json: name, D-H rows [a_mm, d_mm, alpha_deg, theta_offset_deg] or the URDF
        path and tool frame, tool offset (4x4, mm), home (rad) and limits (rad units)."""
        out: dict = {"name": self.name}
        if self.dh is not None:
            rows = self.dh.copy()
            rows[:, 2:] = np.degrees(rows[:, 2:])
            out["dh"] = rows.tolist()
        else:
            out["urdf"] = self.urdf_path
            out["tool_frame"] = self.tool_frame
        out["tool_offset_mm"] = self.tool_offset_mm.tolist()
        out["home_rad"] = self.home_q.tolist()
        out["limits"] = self.limits.to_dict()
        return out


def available_robots() -> list[str]:
    """Names of the shipped presets (``config/robots/*.toml``), sorted."""
    return sorted(p.stem for p in config_path(_ROBOTS_DIR).glob("*.toml"))


def load_robot(name_or_path: str | Path) -> RobotModel:
    """Load a preset by name (``"paper-arm"``, ``"jaka-zu7"``, ...) or a robot TOML by path (a
    path when it ends in ``.toml`` or holds a ``/``: :func:`config.robot_file`); the TOML gives a
    D-H table or points to a URDF.

    Raises RobotModelError for an unknown name, a missing/malformed file or invalid values.
    """
    text = str(name_or_path)
    path = robot_file(name_or_path)
    if not path.is_file():
        known = ", ".join(available_robots())
        raise RobotModelError(f"unknown robot {text!r} (no file {path}); presets: {known}")
    try:
        with path.open("rb") as f:
            data = tomllib.load(f)
    except OSError as exc:
        raise RobotModelError(f"cannot read robot file {path}: {exc.strerror or exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise RobotModelError(f"robot file {path}: {exc}") from None
    try:
        return _model_from_toml(data, path)
    except KeyError as exc:
        raise RobotModelError(f"robot file {path}: missing key {exc.args[0]!r}") from None


def _tool_transform(tool: dict) -> np.ndarray:
    t = np.eye(4)
    t[:3, 3] = np.asarray(tool.get("offset_mm", [0.0, 0.0, 0.0]), dtype=np.float64)
    t[:3, :3] = pin.rpy.rpyToMatrix(np.asarray(tool.get("rpy_rad", [0.0, 0.0, 0.0]), dtype=np.float64))
    return t


def _urdf_limits(urdf: str, tool_frame: str, lim: dict, path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Position (rad) and velocity (rad/s) limits of a URDF arm: the URDF's where its
    ``<limit>`` has them, else the TOML ``[limits]`` value of that joint."""
    q_min, q_max, v_max = (np.array(a, dtype=np.float64) for a in urdf_joint_limits(urdf, tool_frame))
    for key, urdf_values, missing in (
        ("position_min_rad", q_min, ~np.isfinite(q_min)),
        ("position_max_rad", q_max, ~np.isfinite(q_max)),
        ("velocity_rad_s", v_max, ~(np.isfinite(v_max) & (v_max > 0))),
    ):
        if key in lim:
            fallback = _vec6(lim[key], f"robot file {path}: [limits] {key}")
            if not missing.any():
                log.warning("%s: [limits] %s unused: the URDF gives it for every joint", path, key)
            urdf_values[missing] = fallback[missing]
        elif missing.any():
            joints = ", ".join(str(j + 1) for j in np.flatnonzero(missing))
            raise RobotModelError(
                f"robot file {path}: the URDF gives no {key} for joint(s) {joints}; set [limits] {key}"
            )
    return q_min, q_max, v_max


def _model_from_toml(data: dict, path: Path) -> RobotModel:
    kin = data["kinematics"]
    lim = data["limits"]
    dh = urdf_path = tool_frame = None
    if "dh" in kin:
        dh = np.array(kin["dh"], dtype=np.float64)
        if dh.shape != (N_JOINTS, 4):
            raise RobotModelError(f"robot file {path}: dh must be 6 rows [a_mm, d_mm, alpha_deg, theta_offset_deg]")
        dh[:, 2:] = np.radians(dh[:, 2:])
        q_min, q_max, v_max = lim["position_min_rad"], lim["position_max_rad"], lim["velocity_rad_s"]
    elif "urdf" in kin:
        urdf = (path.parent / kin["urdf"]).resolve()
        urdf_path, tool_frame = str(urdf), kin["tool_frame"]
        q_min, q_max, v_max = _urdf_limits(urdf_path, tool_frame, lim, path)
    else:
        raise RobotModelError(f"robot file {path}: [kinematics] needs dh or urdf")
    cap = float(lim.get("servo_velocity_cap_rad_s", SERVO_VELOCITY_CAP_RAD_S))
    if not np.isfinite(cap) or cap <= 0:
        raise RobotModelError(f"robot file {path}: servo_velocity_cap_rad_s must be a number > 0, got {cap!r}")
    v_published = np.asarray(v_max, dtype=np.float64)
    if np.any(v_published > cap):
        log.debug("%s: joint speed limits capped at the servo cap %.4f rad/s", path.stem, cap)
    limits = JointLimits(q_min, q_max, np.minimum(v_published, cap), lim["acceleration_rad_s2"], lim["jerk_rad_s3"])
    wp = data["work_plane"]
    model = RobotModel(
        name=str(data.get("name", path.stem)),
        dh=dh,
        urdf_path=urdf_path,
        tool_frame=tool_frame,
        tool_offset_mm=_tool_transform(data.get("tool", {})),
        limits=limits,
        home_q=np.radians(np.asarray(kin["home_deg"], dtype=np.float64)),
        default_work_plane=WorkPlane.from_axes(wp["origin_mm"], wp["x_axis"], wp["normal"]),
        description=str(data.get("description", "")),
    )
    log.debug("loaded robot %s from %s", model.name, path)
    return model
