"""Which samples of a transit are its lift and lower legs (shared by planner and validator).

A transit starts at a contour exit (or home) and ends at the next entry (or home). Its lift leg
runs from the start up to the first sample at or above the clearance height; its lower leg from
the last such sample to the end. Everything between must stay at or above the clearance; the
legs themselves must not go below the contact height. A transit that never reaches the
clearance has no travel part: every sample counts as violating.
"""

from __future__ import annotations

import numpy as np


def clearance_violations(
    height_mm: np.ndarray, clearance_mm: float, draw_height_mm: float, tol_mm: float
) -> np.ndarray:
    """Indices of samples that break the height rules.

    Args:
        height_mm: (N,) tool height above the plane along one transit (first = start), mm.
        clearance_mm, draw_height_mm: the travel and contact heights, mm.
        tol_mm: numerical tolerance, mm.
    """
    first, last = leg_bounds(height_mm, clearance_mm, tol_mm)
    if last < 0:
        return np.arange(height_mm.size)
    middle = np.zeros(height_mm.size, dtype=bool)
    middle[first: last + 1] = True
    low_travel = middle & (height_mm < clearance_mm - tol_mm)
    below_contact = height_mm < draw_height_mm - tol_mm
    return np.flatnonzero(low_travel | below_contact)


def leg_bounds(height_mm: np.ndarray, clearance_mm: float, tol_mm: float) -> tuple[int, int]:
    """(first, last) index at or above the clearance; (len, -1) if none."""
    up = np.flatnonzero(height_mm >= clearance_mm - tol_mm)
    return (int(up[0]), int(up[-1])) if up.size else (height_mm.size, -1)
