"""The work plane: where the picture lies in the robot base frame, and the tool poses on it.

The plane frame has its origin at ``origin_mm`` (base frame, mm) and axes given by the columns of
``rotation``: plane x, plane y and the plane normal, all in the base frame. Picture coordinates
(x right, y up, mm) map onto the plane; a height (mm) moves along the normal, away from the
surface. The tool touches the plane pointing INTO it: tool z = -normal, tool x = plane x (so
tool y = -plane y, keeping the tool frame right-handed).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planning.errors import InvalidPlacementError

_ORTHONORMAL_TOL = 1e-9


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=np.float64)
    a.setflags(write=False)
    return a


def rotation_from_axes(x_axis: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """Right-handed rotation (columns x, y, normal) from a normal and an approximate x axis.

    ``x_axis`` is projected onto the plane (Gram-Schmidt) and both are normalised, so config
    files may give a rough x direction. Raises InvalidPlacementError if either is degenerate.
    """
    n = np.asarray(normal, dtype=np.float64)
    x = np.asarray(x_axis, dtype=np.float64)
    if n.shape != (3,) or x.shape != (3,) or not (np.all(np.isfinite(n)) and np.all(np.isfinite(x))):
        raise InvalidPlacementError("work plane x_axis and normal must be finite 3-vectors")
    n_len = np.linalg.norm(n)
    if n_len < 1e-12:
        raise InvalidPlacementError("work plane normal has zero length")
    n = n / n_len
    x = x - n * (x @ n)
    x_len = np.linalg.norm(x)
    if x_len < 1e-9:
        raise InvalidPlacementError("work plane x_axis is parallel to the normal")
    x = x / x_len
    return np.column_stack([x, np.cross(n, x), n])


@dataclass(frozen=True)
class WorkPlane:
    """A plane in the robot base frame.

    Attributes:
        origin_mm: (3,) plane origin in the base frame, mm (the picture centre is placed here
            by the default placements).
        rotation: (3, 3) columns = plane x, plane y, plane normal in the base frame; must be
            orthonormal and right-handed (validated to 1e-9).
    """

    origin_mm: np.ndarray
    rotation: np.ndarray

    def __post_init__(self) -> None:
        origin = _frozen(self.origin_mm)
        rot = _frozen(self.rotation)
        if origin.shape != (3,) or not np.all(np.isfinite(origin)):
            raise InvalidPlacementError("work plane origin_mm must be a finite 3-vector")
        if rot.shape != (3, 3) or not np.all(np.isfinite(rot)):
            raise InvalidPlacementError("work plane rotation must be a finite 3x3 matrix")
        if np.abs(rot.T @ rot - np.eye(3)).max() > _ORTHONORMAL_TOL:
            raise InvalidPlacementError("work plane rotation is not orthonormal")
        if np.linalg.det(rot) < 0:
            raise InvalidPlacementError("work plane rotation is not right-handed (det < 0)")
        object.__setattr__(self, "origin_mm", origin)
        object.__setattr__(self, "rotation", rot)

    @classmethod
    def from_axes(cls, origin_mm, x_axis, normal) -> WorkPlane:
        """Plane from an origin (mm), an approximate x direction and a normal (base frame)."""
        return cls(np.asarray(origin_mm, dtype=np.float64), rotation_from_axes(x_axis, normal))

    @property
    def normal(self) -> np.ndarray:
        """(3,) unit normal in the base frame (the direction the tool lifts)."""
        return self.rotation[:, 2]

    def lifted(self, height_mm: float) -> WorkPlane:
        """The same plane moved ``height_mm`` (mm) along its normal (a preview in the air)."""
        return WorkPlane(self.origin_mm + self.normal * height_mm, self.rotation)

    def to_base(self, xy: np.ndarray, height_mm: float | np.ndarray = 0.0) -> np.ndarray:
        """Plane points to the base frame.

        Args:
            xy: (N, 2) plane coordinates, mm.
            height_mm: scalar or (N,) height above the plane along the normal, mm.
        Returns:
            (N, 3) base-frame positions, mm.
        """
        xy = np.atleast_2d(np.asarray(xy, dtype=np.float64))
        h = np.broadcast_to(np.asarray(height_mm, dtype=np.float64), (xy.shape[0],))
        local = np.column_stack([xy[:, 0], xy[:, 1], h])
        return self.origin_mm + local @ self.rotation.T

    def to_plane(self, p_base: np.ndarray) -> np.ndarray:
        """Base-frame points (N, 3) mm to plane coordinates (N, 3): x, y on the plane and height."""
        p = np.atleast_2d(np.asarray(p_base, dtype=np.float64))
        return (p - self.origin_mm) @ self.rotation

    def tool_rotation(self) -> np.ndarray:
        """(3, 3) tool orientation in the base frame: columns plane x, -plane y, -normal."""
        return self.rotation * np.array([1.0, -1.0, -1.0])

    def tool_poses(self, xy: np.ndarray, height_mm: float | np.ndarray = 0.0) -> np.ndarray:
        """TCP poses over plane points.

        Args:
            xy: (N, 2) plane coordinates, mm.
            height_mm: scalar or (N,) height above the plane, mm.
        Returns:
            (N, 4, 4) homogeneous base->TCP transforms, mm; tool z = -normal, tool x = plane x.
        """
        p = self.to_base(xy, height_mm)
        poses = np.zeros((p.shape[0], 4, 4))
        poses[:, :3, :3] = self.tool_rotation()
        poses[:, :3, 3] = p
        poses[:, 3, 3] = 1.0
        return poses

    def to_dict(self) -> dict:
        """JSON-ready: ``{"origin_mm": [x, y, z], "rotation": 3x3 nested list (columns x, y, n)}``."""
        return {"origin_mm": self.origin_mm.tolist(), "rotation": self.rotation.tolist()}

    @classmethod
    def from_dict(cls, data: dict) -> WorkPlane:
        """Inverse of :meth:`to_dict`; also accepts ``{"origin_mm", "x_axis", "normal"}``."""
        try:
            if "rotation" in data:
                return cls(np.asarray(data["origin_mm"], float), np.asarray(data["rotation"], float))
            return cls.from_axes(data["origin_mm"], data["x_axis"], data["normal"])
        except KeyError as exc:
            raise InvalidPlacementError(f"work plane is missing {exc.args[0]!r}") from None
