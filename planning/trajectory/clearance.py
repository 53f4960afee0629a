"""The rule that keeps a move's tool off the work (shared by planner and validator).

A move starts at a contour exit (or home) and ends at the next entry (or home); heights are
above the work plane, in-plane distances in the plane, mm. Where a move leaves the surface (a
contour exit) or meets it (an entry):

- **Legs along the tool axis**: from the exit until the tool first reaches ``leg_height_mm``
  above the contact height, it stays on the plane normal through the exit (in-plane distance
  from the exit within the tolerance); likewise from the last sample below that height to the
  entry. The tool leaves and meets the surface straight, never dragged sideways over it.
- **Between the legs** the tool stays at or above the leg height (it does not come back down
  towards the work), and anywhere farther than ``clearance_radius_mm`` in the plane from both
  the move's start and end points it is at or above ``clearance_mm``. Inside those discs it may
  blend the rise into the travel, so a hop between close points need not climb to the
  clearance, and a long move need not stop at the top of a straight leg.
- Never below the contact height.

A move that never reaches the leg height (or, from home, never gets within reach of its rules)
counts as violating on every sample that breaks them. Today's straight legs to the clearance
with the travel above it keep this rule (it is weaker than the earlier "legs to the clearance").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planning.trajectory.params import TrajectoryParams


@dataclass(frozen=True)
class MoveRule:
    """The heights and distances of the rule (module docstring), mm.

    Attributes:
        clearance_mm: travel height above the plane.
        draw_height_mm: contact height above the plane.
        leg_height_mm: length of the straight legs above the contact height.
        radius_mm: in-plane radius around the move's ends inside which the clearance is not
            required.
        tol_mm: numerical tolerance of every check.
    """

    clearance_mm: float
    draw_height_mm: float
    leg_height_mm: float
    radius_mm: float
    tol_mm: float


def job_rule(params: TrajectoryParams) -> MoveRule:
    """The rule of a job's parameters (legs no higher than the clearance)."""
    leg = min(params.leg_height_mm, params.clearance_mm - params.draw_height_mm)
    return MoveRule(params.clearance_mm, params.draw_height_mm, leg,
                    params.clearance_radius_mm, params.height_tol_mm)


def move_violations(local: np.ndarray, rule: MoveRule, from_surface: bool, to_surface: bool) -> np.ndarray:
    """Indices of samples that break the rule.

    Args:
        local: (N, 3) tool positions in the work-plane frame along one move, first = the state
            it starts from, last = the state it ends in, mm.
        from_surface, to_surface: whether the move leaves a contour exit (a lift leg is
            required) and meets a contour entry (a lower leg is required).
    """
    n = len(local)
    h = local[:, 2]
    top = rule.draw_height_mm + rule.leg_height_mm
    d_start = np.linalg.norm(local[:, :2] - local[0, :2], axis=1)
    d_end = np.linalg.norm(local[:, :2] - local[-1, :2], axis=1)
    up = np.flatnonzero(h >= top - rule.tol_mm)
    if up.size == 0 and (from_surface or to_surface):
        return np.arange(n)
    bad = h < rule.draw_height_mm - rule.tol_mm
    first = int(up[0]) if from_surface else 0
    last = int(up[-1]) if to_surface else n - 1
    bad[:first] |= d_start[:first] > rule.tol_mm  # the lift leg: on the normal through the exit
    bad[last + 1:] |= d_end[last + 1:] > rule.tol_mm  # the lower leg: on the normal through the entry
    middle = np.zeros(n, dtype=bool)
    middle[first: last + 1] = True
    if from_surface or to_surface:
        bad |= middle & (h < top - rule.tol_mm)
    away = np.minimum(d_start, d_end) > rule.radius_mm + rule.tol_mm
    bad |= middle & away & (h < rule.clearance_mm - rule.tol_mm)
    return np.flatnonzero(bad)
