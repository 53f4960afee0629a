"""Work-plane and tool calibration from touched points (least squares, numpy).

Plane (the pendant's "3-point plane", with more points allowed): the tool tip is brought to an
origin, a point along the plane's +x and any further points of the plane; their TCP positions
(base frame, mm) are fitted by the plane of least squared distances (SVD of the centred points).
The normal points to the side the tool comes from (against the tool's z axis at the origin),
x runs from the origin towards the second point, both projected onto the fitted plane.

Tool (the "4-point tool"): the same fixed tip is touched in four or more orientations of the
flange. With flange poses ``(R_i, t_i)`` (base frame, mm) the unknown tip offset ``x`` (flange
frame, mm) and the unknown fixed point ``p`` (base frame, mm) satisfy ``R_i x + t_i = p``:
a linear least-squares problem in ``(x, p)``, solvable when the orientations differ enough.

Both refuse input that cannot give a trustworthy answer, with a :class:`CalibrationError`
whose ``code`` says why (``too_few_points``, ``collinear_points``, ``similar_orientations``,
``residual_too_high``, ``invalid_points``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planning.workplane import WorkPlane

#: Default largest distance of a touched point from the fitted plane / of a tip estimate from
#: the fixed point, mm.
DEFAULT_MAX_RESIDUAL_MM = 0.5
#: Default least spread of the plane's points across their best line (RMS distance), mm.
DEFAULT_MIN_SPREAD_MM = 5.0
#: Default least orientation spread of the tool's poses (smallest singular value of the stacked
#: rotation differences, dimensionless; 0.2 is about 10 degrees of tilt on two axes).
DEFAULT_MIN_ORIENTATION_SPREAD = 0.2


#: Every ``CalibrationError.code``.
CALIBRATION_REFUSALS = frozenset(
    {"too_few_points", "collinear_points", "similar_orientations", "residual_too_high", "invalid_points"}
)


class CalibrationError(ValueError):
    """Calibration refused; ``code`` is machine-readable, the message says what to do."""

    def __init__(self, code: str, message: str) -> None:
        super().__init__(message)
        self.code = code


@dataclass(frozen=True)
class PlaneFit:
    """A fitted work plane.

    Attributes:
        plane: origin (the first point projected onto the plane, base frame, mm) and rotation
            (columns plane x, plane y, normal).
        distances_mm: (N,) signed distance of each point from the plane along the normal, mm.
        max_residual_mm: largest ``|distances_mm|`` (the flatness residual), mm.
        rms_residual_mm: RMS of ``distances_mm``, mm.
    """

    plane: WorkPlane
    distances_mm: np.ndarray
    max_residual_mm: float
    rms_residual_mm: float


@dataclass(frozen=True)
class ToolFit:
    """A fitted tool offset.

    Attributes:
        offset_mm: (3,) flange -> tool tip translation in the flange frame, mm.
        tip_mm: (3,) the touched fixed point in the base frame, mm.
        errors_mm: (N,) distance of each pose's tip estimate ``R_i x + t_i`` from ``tip_mm``, mm.
        max_residual_mm: largest of ``errors_mm``, mm.
        rms_residual_mm: RMS of ``errors_mm``, mm.
    """

    offset_mm: np.ndarray
    tip_mm: np.ndarray
    errors_mm: np.ndarray
    max_residual_mm: float
    rms_residual_mm: float


def _finite(points: np.ndarray, shape_tail: tuple[int, ...], what: str) -> np.ndarray:
    a = np.asarray(points, dtype=np.float64)
    if a.ndim != 1 + len(shape_tail) or a.shape[1:] != shape_tail or not np.all(np.isfinite(a)):
        raise CalibrationError("invalid_points", f"{what} must be finite, shaped (N, {', '.join(map(str, shape_tail))})")
    return a


def fit_plane(
    points_mm: np.ndarray,
    tool_z: np.ndarray,
    max_residual_mm: float = DEFAULT_MAX_RESIDUAL_MM,
    min_spread_mm: float = DEFAULT_MIN_SPREAD_MM,
) -> PlaneFit:
    """Fit the work plane through touched TCP positions.

    Args:
        points_mm: (N, 3) base frame, mm: the origin, a point along +x, then any points of the
            plane (N >= 3).
        tool_z: (3,) the tool's z axis (base frame) at the origin point; the normal is chosen
            against it (the tool points into the plane).
        max_residual_mm: refuse when a point lies farther than this from the fitted plane, mm.
        min_spread_mm: refuse when the points' RMS distance from their best line is below this
            (collinear or nearly so: the plane's tilt about that line is undetermined), mm.
    """
    p = _finite(points_mm, (3,), "plane points")
    if len(p) < 3:
        raise CalibrationError("too_few_points", f"a plane needs 3 points or more, got {len(p)}")
    centroid = p.mean(axis=0)
    _, s, vt = np.linalg.svd(p - centroid)
    spread = float(s[1] / np.sqrt(len(p)))
    if spread < min_spread_mm:
        raise CalibrationError(
            "collinear_points",
            f"the points are (nearly) on one line: their RMS distance from it is {spread:.3f} mm, below "
            f"{min_spread_mm:g} mm; touch a point well away from the line through the first two",
        )
    normal = vt[2]
    if normal @ np.asarray(tool_z, dtype=np.float64) > 0:
        normal = -normal
    distances = (p - centroid) @ normal
    worst = float(np.abs(distances).max())
    rms = float(np.sqrt(np.mean(distances**2)))
    if worst > max_residual_mm:
        raise CalibrationError(
            "residual_too_high",
            f"point {int(np.argmax(np.abs(distances))) + 1} is {worst:.3f} mm from the fitted plane (limit "
            f"{max_residual_mm:g} mm, RMS {rms:.3f} mm): the surface is not flat or a point was not touched; "
            "touch the points again",
        )
    origin = p[0] - normal * ((p[0] - centroid) @ normal)
    x_axis = p[1] - p[0]
    if np.linalg.norm(x_axis - normal * (x_axis @ normal)) < min_spread_mm:
        raise CalibrationError(
            "collinear_points",
            f"the +x point is within {min_spread_mm:g} mm of the origin on the plane: touch it farther along +x",
        )
    return PlaneFit(WorkPlane.from_axes(origin, x_axis, normal), distances, worst, rms)


def fit_tool(
    flange_poses: np.ndarray,
    max_residual_mm: float = DEFAULT_MAX_RESIDUAL_MM,
    min_orientation_spread: float = DEFAULT_MIN_ORIENTATION_SPREAD,
) -> ToolFit:
    """Solve the tool tip offset from flange poses that all put the tip on one fixed point.

    Args:
        flange_poses: (N, 4, 4) base->flange transforms, mm (N >= 4).
        max_residual_mm: refuse when a pose's tip estimate is farther than this from the fixed
            point, mm.
        min_orientation_spread: refuse when the smallest singular value of the rotations'
            differences from their mean (stacked, divided by sqrt(N)) is below this: the offset
            along some direction is then undetermined.
    """
    poses = _finite(flange_poses, (4, 4), "flange poses")
    n = len(poses)
    if n < 4:
        raise CalibrationError("too_few_points", f"the tool calibration needs 4 poses or more, got {n}")
    rot, trans = poses[:, :3, :3], poses[:, :3, 3]
    spread = float(np.linalg.svd((rot - rot.mean(axis=0)).reshape(-1, 3), compute_uv=False)[-1] / np.sqrt(n))
    if spread < min_orientation_spread:
        raise CalibrationError(
            "similar_orientations",
            f"the poses' orientations differ too little (spread {spread:.3f}, below {min_orientation_spread:g}): "
            "tilt the tool about two different axes, by 20 degrees or more, between the touches",
        )
    a = np.concatenate([rot, np.broadcast_to(-np.eye(3), (n, 3, 3))], axis=2).reshape(-1, 6)
    solution, *_ = np.linalg.lstsq(a, -trans.reshape(-1), rcond=None)
    offset, tip = solution[:3], solution[3:]
    errors = np.linalg.norm(np.einsum("nij,j->ni", rot, offset) + trans - tip, axis=1)
    worst = float(errors.max())
    rms = float(np.sqrt(np.mean(errors**2)))
    if worst > max_residual_mm:
        raise CalibrationError(
            "residual_too_high",
            f"pose {int(np.argmax(errors)) + 1} puts the tip {worst:.3f} mm from the common point (limit "
            f"{max_residual_mm:g} mm, RMS {rms:.3f} mm): the tip moved or a pose missed the point; touch again",
        )
    return ToolFit(offset, tip, errors, worst, rms)
