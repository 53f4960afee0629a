"""The :class:`Trajectory` data type: one joint trajectory sampled at the servo period."""

from __future__ import annotations

import csv
import os
from dataclasses import dataclass
from typing import Any

import numpy as np

from planning.trajectory.joint_smoothing import SmoothnessRow

KIND_APPROACH = "approach"
KIND_DRAW = "draw"
KIND_TRANSIT = "transit"
KIND_RETURN = "return"
KIND_RETRACT = "retract"
"""The end of a job that does not return to its start: straight up off the last exit to the
clearance, at rest there."""


@dataclass(frozen=True)
class SegmentInfo:
    """One labelled part of the trajectory.

    Attributes:
        kind: "approach", "draw", "transit", "return" or "retract".
        contour: index into the job's contours for "draw" (None otherwise).
        start, end: first and last sample index (inclusive); consecutive parts share no sample,
            the first sample of a part follows the last of the previous one by one period.
        t_start_s, t_end_s: times of the part's boundary states, s (t_start = time of the state
            it starts from, i.e. the previous part's last sample, or 0).
        speed_mm_s: drawing cruise speed used (draw only), mm/s.
        speed_factor: used / requested drawing speed (1.0 = not slowed; draw only).
        blend: pass-through fraction chosen (moves only).
        extra_lift_mm: lift above the clearance added to keep the travel above it (moves only;
            negative for a hop that stays below the clearance near its ends), mm.
    """

    kind: str
    contour: int | None
    start: int
    end: int
    t_start_s: float
    t_end_s: float
    speed_mm_s: float | None = None
    speed_factor: float | None = None
    blend: float | None = None
    extra_lift_mm: float | None = None

    @property
    def label(self) -> str:
        """Segment label as written in the CSV: ``draw:<contour>`` or the kind."""
        return f"{KIND_DRAW}:{self.contour}" if self.kind == KIND_DRAW else self.kind

    @property
    def duration_s(self) -> float:
        """t_end - t_start, s."""
        return self.t_end_s - self.t_start_s

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (None fields dropped)."""
        out = {k: v for k, v in self.__dict__.items() if v is not None}
        out["label"] = self.label
        return out


@dataclass(frozen=True)
class Trajectory:
    """Joint trajectory at a uniform period, from the start state back to it (or lifted above
    the last exit: see :func:`planning.trajectory.assemble.build_trajectory`).

    Attributes:
        t: (N,) s, t_k = k * period.
        q: (N, 6) joint angles, rad. Sample 0 is the start state (home, or the job's start point
            lifted to the clearance; at rest).
        segment: (N,) labels: "approach", "draw:<contour index>", "transit", "return" or
            "retract"; sample 0
            carries the first part's label.
        period_s: sample period, s.
        segments: the labelled parts in time order.
        smoothness: Table 4 rows per joint (see :mod:`planning.trajectory.joint_smoothing`):
            raw = IK of the contours' own points.
        smoothness_spline_samples: the same rows with the paper's raw = IK of the Cartesian
            spline samples.
        requested_speed_mm_s: the job's drawing speed, mm/s.
    """

    t: np.ndarray
    q: np.ndarray
    segment: np.ndarray
    period_s: float
    segments: tuple[SegmentInfo, ...]
    smoothness: tuple[SmoothnessRow, ...]
    smoothness_spline_samples: tuple[SmoothnessRow, ...]
    requested_speed_mm_s: float

    @property
    def cycle_time_s(self) -> float:
        """Whole motion, s."""
        return float(self.t[-1])

    def _time_of(self, kinds: tuple[str, ...]) -> float:
        return float(sum(s.duration_s for s in self.segments if s.kind in kinds))

    @property
    def draw_time_s(self) -> float:
        """Time spent drawing, s."""
        return self._time_of((KIND_DRAW,))

    @property
    def transit_time_s(self) -> float:
        """Time spent moving without drawing (approach, transits, return or retract), s."""
        return self._time_of((KIND_APPROACH, KIND_TRANSIT, KIND_RETURN, KIND_RETRACT))

    @property
    def slowed(self) -> tuple[SegmentInfo, ...]:
        """Drawing parts slowed below the requested speed to fit the joint limits."""
        return tuple(s for s in self.segments if s.kind == KIND_DRAW and (s.speed_factor or 1.0) < 1.0)

    def to_csv(self, path: str | os.PathLike[str]) -> None:
        """Write ``t,q1,..,q6,segment`` (s, rad, label) with full float precision."""
        with open(path, "w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            w.writerow(["t", "q1", "q2", "q3", "q4", "q5", "q6", "segment"])
            for t, q, lab in zip(self.t, self.q, self.segment):
                w.writerow([repr(float(t)), *(repr(float(x)) for x in q), lab])

    def summary(self) -> dict[str, Any]:
        """JSON-ready metrics: times, slowed contours, smoothness, parts."""
        return {
            "period_s": self.period_s,
            "samples": int(self.t.size),
            "cycle_time_s": self.cycle_time_s,
            "draw_time_s": self.draw_time_s,
            "transit_time_s": self.transit_time_s,
            "requested_speed_mm_s": self.requested_speed_mm_s,
            "slowed_contours": [
                {"contour": s.contour, "speed_mm_s": s.speed_mm_s, "speed_factor": s.speed_factor} for s in self.slowed
            ],
            "smoothness": [r.to_dict() for r in self.smoothness],
            "smoothness_spline_samples": [r.to_dict() for r in self.smoothness_spline_samples],
            "segments": [s.to_dict() for s in self.segments],
        }
