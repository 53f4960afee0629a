"""The gate before streaming: check a timed joint trajectory sample by sample.

Checks over the final samples (each failure names the check, sample index, time, joint if any,
the value and the limit):

- ``position``: q_min <= q <= q_max per joint.
- ``velocity`` / ``acceleration`` / ``jerk``: uniform finite differences of the samples
  (:func:`planning.trajectory.differences.uniform_differences`; the difference starting at sample
  k is reported at k) within v_max / a_max / j_max. ``limit_usage`` gives each joint's max as a
  fraction of its limit.
- ``deviation``: while drawing, distance (3-D, mm) of the FK tool position from the planned
  contour: the contour's polyline in drawing order (closing segment included) at the contact
  height, brute-force point-to-segment distances. Must be <= ``deviation_tol_mm``.
- ``coverage``: the other direction: every vertex of the planned contour (both ends of an open
  stroke included) lies within ``coverage_tol_mm`` of the tool path drawn for it (the FK
  samples joined as a polyline), so no part of a contour or stroke is left undrawn. Corner
  blends cut a sharp corner by up to the deviation budget over the sine of half its angle,
  hence the looser default (:data:`DEFAULT_COVERAGE_TOL_MM`).
- ``tool_speed``: while drawing, the tool's speed between consecutive samples (FK, mm per
  period) is at most the job's drawing speed plus :data:`TOOL_SPEED_TOL` of it: a time law
  never draws faster than asked.
- ``transit_height``: on every move (approach, transits, return, boundary states included) the
  tool keeps the move rule of :mod:`planning.trajectory.clearance`: it leaves a contour exit and
  meets an entry straight along the plane normal for ``leg_height_mm``, stays above that
  height in between, is at or above the clearance anywhere farther than
  ``clearance_radius_mm`` in the plane from the move's start and end points, and never goes
  below the contact height.
- ``manipulability``: the arm's manipulability stays >= ``manipulability_min`` on every sample
  (distance from singularities).

Everything is recomputed from the samples, the contours and the tour: nothing the planner
stored about itself is trusted except the segment labels.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from planning.contour import Contour
from planning.kinematics import MIN_MANIPULABILITY, JointLimits, Kinematics
from planning.trajectory.clearance import job_rule, move_violations
from planning.trajectory.differences import uniform_differences
from planning.trajectory.params import TrajectoryParams
from planning.trajectory.samples import KIND_APPROACH, KIND_DRAW, KIND_RETURN, Trajectory
from planning.workplane import WorkPlane

DEFAULT_MANIPULABILITY_MIN = MIN_MANIPULABILITY
"""Default singularity threshold on the kinematics' dimensionless manipulability: the one the
trajectory stage refuses a job below (planning/trajectory/singularity.py)."""

DEFAULT_COVERAGE_TOL_MM = 0.5
"""Largest distance of a contour vertex from the drawn tool path, mm (see ``coverage``)."""

MAX_LISTED_PER_CHECK = 50
"""Failures listed per check (the count is always complete)."""

_BLOCK = 64
"""Consecutive drawing samples checked together against nearby polyline segments."""
_NEAR_MM = 1.0
"""Segments within this of a block's bounding box are its candidates, mm."""


@dataclass(frozen=True)
class Failure:
    """One failed sample.

    Attributes:
        check: name of the check (see module docstring).
        index: sample index; time_s its time, s.
        joint: 1-based joint for joint checks, else None.
        value: the offending value (rad, rad/s, rad/s^2, rad/s^3, mm or dimensionless).
        limit: the limit it broke (same unit).
    """

    check: str
    index: int
    time_s: float
    joint: int | None
    value: float
    limit: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return dict(self.__dict__)


@dataclass(frozen=True)
class ValidationReport:
    """Outcome of :func:`validate`.

    Attributes:
        passed: no check failed.
        failures: failures in check order (at most ``MAX_LISTED_PER_CHECK`` per check).
        failure_counts: check -> number of failed samples (complete).
        limit_usage: {"velocity"|"acceleration"|"jerk": [6 fractions of the limit]}.
        max_deviation_mm: largest drawing deviation, mm.
        max_coverage_gap_mm: largest distance of a contour vertex from the drawn path, mm.
        min_manipulability: smallest manipulability over the samples.
    """

    passed: bool
    failures: tuple[Failure, ...]
    failure_counts: dict[str, int] = field(default_factory=dict)
    limit_usage: dict[str, list[float]] = field(default_factory=dict)
    max_deviation_mm: float = 0.0
    min_manipulability: float = 0.0
    max_coverage_gap_mm: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "passed": self.passed,
            "failures": [f.to_dict() for f in self.failures],
            "failure_counts": dict(self.failure_counts),
            "limit_usage": {k: list(v) for k, v in self.limit_usage.items()},
            "max_deviation_mm": self.max_deviation_mm,
            "min_manipulability": self.min_manipulability,
            "max_coverage_gap_mm": self.max_coverage_gap_mm,
        }


class _Collector:
    def __init__(self, t: np.ndarray) -> None:
        self.t = t
        self.failures: list[Failure] = []
        self.counts: dict[str, int] = {}

    def add(self, check: str, index: np.ndarray, value: np.ndarray, limit: float | np.ndarray, joint: np.ndarray | None = None) -> None:
        index = np.asarray(index, dtype=np.intp)
        if index.size == 0:
            return
        self.counts[check] = self.counts.get(check, 0) + int(index.size)
        limit = np.broadcast_to(np.asarray(limit, dtype=np.float64), index.shape)
        for k in range(min(index.size, MAX_LISTED_PER_CHECK)):
            self.failures.append(Failure(
                check, int(index[k]), float(self.t[index[k]]),
                None if joint is None else int(joint[k]) + 1, float(value[k]), float(limit[k]),
            ))


def _segment_distance(points: np.ndarray, a: np.ndarray, ab: np.ndarray, ab2: np.ndarray) -> np.ndarray:
    """(N,) min distance of points (N, D) to the segments a + w ab, w in [0, 1] (brute force), on
    (N, M) arrays per coordinate (no (N, M, D) temporaries; the sums in coordinate order)."""
    rel = [points[:, None, k] - a[None, :, k] for k in range(points.shape[1])]
    dot = rel[0] * ab[None, :, 0]
    for k in range(1, len(rel)):
        dot = dot + rel[k] * ab[None, :, k]
    w = np.clip(dot / ab2[None], 0.0, 1.0)
    d2 = np.zeros_like(dot)
    for k, r in enumerate(rel):
        r = r - w * ab[None, :, k]
        d2 = d2 + r * r
    return np.sqrt(d2).min(axis=1)


def point_polyline_distance(points: np.ndarray, polyline: np.ndarray) -> np.ndarray:
    """(N,) distance of each point (N, D) to the polyline (M, D) (segments between rows), mm.

    Exact: consecutive points are taken in blocks; a block is compared with the segments whose
    bounding boxes come within ``_NEAR_MM`` of the block's, and any point with nothing that near
    is compared with every segment.
    """
    a = polyline[:-1]
    ab = polyline[1:] - a
    ab2 = np.maximum((ab**2).sum(axis=1), 1e-300)
    seg_lo, seg_hi = np.minimum(a, a + ab), np.maximum(a, a + ab)
    out = np.empty(len(points))
    for lo in range(0, len(points), _BLOCK):
        p = points[lo: lo + _BLOCK]
        near = np.all((seg_lo <= p.max(axis=0) + _NEAR_MM) & (seg_hi >= p.min(axis=0) - _NEAR_MM), axis=1)
        d = _segment_distance(p, a[near], ab[near], ab2[near]) if near.any() else np.full(len(p), np.inf)
        far = d > _NEAR_MM
        if far.any():
            d[far] = _segment_distance(p[far], a, ab, ab2)
        out[lo: lo + _BLOCK] = d
    return out


TOOL_SPEED_TOL = 0.01
"""Relative tolerance of the ``tool_speed`` check: a chord between samples of a law capped at
the drawing speed is at most that fast, and the law's cubic interpolation may overshoot its
grid values by a hair (measured on the logo: 0.004 %)."""


def validate(
    traj: Trajectory,
    kinematics: Kinematics,
    limits: JointLimits,
    contours: Sequence[Contour],
    tour: Any,
    work_plane: WorkPlane,
    params: TrajectoryParams,
    *,
    deviation_tol_mm: float = 0.1,
    coverage_tol_mm: float = DEFAULT_COVERAGE_TOL_MM,
    manipulability_min: float = DEFAULT_MANIPULABILITY_MIN,
) -> ValidationReport:
    """Check ``traj`` against ``limits`` and the planned contours (see module docstring)."""
    q, t, dt = traj.q, traj.t, traj.period_s
    out = _Collector(t)

    lo, hi = limits.q_min, limits.q_max
    bad = np.argwhere((q < lo) | (q > hi))
    value = q[bad[:, 0], bad[:, 1]]
    out.add("position", bad[:, 0], value, np.where(value < lo[bad[:, 1]], lo[bad[:, 1]], hi[bad[:, 1]]), bad[:, 1])

    usage: dict[str, list[float]] = {}
    for name, d, lim in zip(("velocity", "acceleration", "jerk"), uniform_differences(q, dt), (limits.v_max, limits.a_max, limits.j_max)):
        ratio = np.abs(d) / lim
        usage[name] = ratio.max(axis=0).tolist() if len(d) else [0.0] * q.shape[1]
        bad = np.argwhere(ratio > 1.0)
        out.add(name, bad[:, 0], d[bad[:, 0], bad[:, 1]], lim[bad[:, 1]], bad[:, 1])

    local = work_plane.to_plane(kinematics.fk(q)[:, :3, 3])
    drawn = {int(c): contours[int(c)].drawn_from(int(e), bool(r)) for c, e, r in zip(tour.order, tour.entries, tour.reversed)}
    max_dev = 0.0
    gaps = [0.0]
    rule = job_rule(params)
    for seg in traj.segments:
        idx = np.arange(seg.start - 1 if seg.start > 0 else 0, seg.end + 1)  # include the state it starts from
        if seg.kind == KIND_DRAW:
            poly = np.column_stack([drawn[seg.contour], np.full(len(drawn[seg.contour]), params.draw_height_mm)])
            dev = point_polyline_distance(local[idx], poly)
            max_dev = max(max_dev, float(dev.max()))
            bad = np.flatnonzero(dev > deviation_tol_mm)
            out.add("deviation", idx[bad], dev[bad], deviation_tol_mm)
            gaps.append(_coverage(out, poly, local[idx], idx, coverage_tol_mm))
            speed = np.linalg.norm(np.diff(local[idx], axis=0), axis=1) / dt
            cap = params.draw_speed_mm_s * (1.0 + TOOL_SPEED_TOL)
            bad = np.flatnonzero(speed > cap)
            out.add("tool_speed", idx[bad], speed[bad], cap)
        else:
            bad = move_violations(local[idx], rule, seg.kind != KIND_APPROACH, seg.kind != KIND_RETURN)
            out.add("transit_height", idx[bad], local[idx[bad], 2], params.clearance_mm)

    manip = kinematics.manipulability(q)
    bad = np.flatnonzero(manip < manipulability_min)
    out.add("manipulability", bad, manip[bad], manipulability_min)

    return ValidationReport(
        passed=not out.failures, failures=tuple(out.failures), failure_counts=out.counts,
        limit_usage=usage, max_deviation_mm=max_dev, min_manipulability=float(manip.min()),
        max_coverage_gap_mm=max(gaps),
    )


def _coverage(out: _Collector, contour: np.ndarray, path: np.ndarray, idx: np.ndarray, tol_mm: float) -> float:
    """Record contour vertices farther than ``tol_mm`` from the drawn ``path`` (reported at the
    nearest sample); returns the largest such distance, mm."""
    gap = point_polyline_distance(contour, path) if len(path) > 1 else np.linalg.norm(contour - path[0], axis=1)
    bad = np.flatnonzero(gap > tol_mm)
    if bad.size:
        nearest = np.array([int(np.argmin(np.linalg.norm(path - contour[b], axis=1))) for b in bad[:MAX_LISTED_PER_CHECK]])
        listed = np.r_[idx[nearest], np.full(bad.size - nearest.size, idx[-1], dtype=np.intp)]
        out.add("coverage", listed, gap[bad], tol_mm)
    return float(gap.max())
