"""Joint limits of an arm, as plain numpy arrays in SI units (rad, rad/s, rad/s^2, rad/s^3)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

#: Joint speed limit of JAKA servo mode (180 deg/s), rad/s.
SERVO_SPEED_LIMIT_RAD_S = math.pi

_FIELDS = (
    "position_min_rad",
    "position_max_rad",
    "velocity_rad_s",
    "acceleration_rad_s2",
    "jerk_rad_s3",
)


@dataclass(frozen=True)
class ArmLimits:
    """Per-joint limits; every field is a float array of one value per joint.

    :param position_min_rad: lower position limits, rad.
    :param position_max_rad: upper position limits, rad.
    :param velocity_rad_s: speed limits, rad/s (> 0).
    :param acceleration_rad_s2: acceleration limits, rad/s^2 (> 0).
    :param jerk_rad_s3: jerk limits, rad/s^3 (> 0).
    """

    position_min_rad: np.ndarray
    position_max_rad: np.ndarray
    velocity_rad_s: np.ndarray
    acceleration_rad_s2: np.ndarray
    jerk_rad_s3: np.ndarray

    def __post_init__(self) -> None:
        arrays = {name: np.array(getattr(self, name), dtype=float) for name in _FIELDS}
        n = arrays["position_min_rad"].shape
        for name, value in arrays.items():
            if value.ndim != 1 or value.shape != n or n[0] == 0:
                raise ValueError(f"{name}: expected one value per joint, got shape {value.shape}")
            if not np.all(np.isfinite(value)):
                raise ValueError(f"{name}: values must be finite")
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        if np.any(arrays["position_min_rad"] >= arrays["position_max_rad"]):
            raise ValueError("position_min_rad must be below position_max_rad for every joint")
        for name in _FIELDS[2:]:
            if np.any(arrays[name] <= 0):
                raise ValueError(f"{name}: values must be > 0")

    @property
    def n_joints(self) -> int:
        """Number of joints."""
        return int(self.position_min_rad.shape[0])

    @property
    def servo_velocity_rad_s(self) -> np.ndarray:
        """Speed limit in servo mode: the stricter of the model's and the protocol's 180 deg/s, rad/s."""
        return np.minimum(self.velocity_rad_s, SERVO_SPEED_LIMIT_RAD_S)

    @classmethod
    def from_table(cls, table: Mapping[str, Sequence[float]]) -> ArmLimits:
        """Limits from a ``[limits]`` table of a robot model TOML file (keys as the field names)."""
        missing = [name for name in _FIELDS if name not in table]
        if missing:
            raise ValueError(f"limits table lacks {', '.join(missing)}")
        return cls(**{name: np.asarray(table[name], dtype=float) for name in _FIELDS})
