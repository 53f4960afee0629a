"""The data model every planning stage shares: a contour on the work plane.

Coordinates are millimetres in the work-plane frame (x right, y up). A closed contour does not
repeat its first point at the end; drawing it means going round back to the entry point.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Contour:
    """A polyline to trace with the tool down.

    Attributes:
        points: (n, 2) float64 array, mm, work-plane frame. n >= 2 (open) or n >= 3 (closed).
        closed: True if the tool returns to the entry point after the last point.
    """

    points: np.ndarray
    closed: bool = True
    _centroid: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        pts = np.ascontiguousarray(self.points, dtype=np.float64)
        pts.setflags(write=False)
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "_centroid", pts.mean(axis=0))

    @property
    def n_points(self) -> int:
        """Number of stored points (a closed contour's closing point is not stored)."""
        return int(self.points.shape[0])

    @property
    def centroid(self) -> np.ndarray:
        """Geometric centre (mean of the points), mm: the paper's "city"."""
        return self._centroid

    @property
    def length_mm(self) -> float:
        """Drawn length, mm, including the closing segment of a closed contour."""
        pts = self.points
        if self.closed:
            pts = np.vstack([pts, pts[:1]])
        return float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())

    def drawn_from(self, entry: int, reverse: bool = False) -> np.ndarray:
        """Points in drawing order starting at ``entry``.

        Closed contours are rolled to start at ``entry`` and end back on it (first point repeated).
        Open contours are drawn from their first point, or from their last when ``reverse``.
        """
        if self.closed:
            rolled = np.roll(self.points, -entry, axis=0)
            return np.vstack([rolled, rolled[:1]])
        return self.points[::-1].copy() if reverse else self.points.copy()
