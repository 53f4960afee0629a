"""The trajectory stage's own singularity check: a job whose motion would come near a singularity
is refused with :class:`~planning.errors.SingularityError` where the motion is made, naming what
and where, instead of ending as a plan the validator rejects.

Same measure, same threshold and same samples as the validator's ``manipulability`` check
(planning/validation.py): :meth:`Kinematics.manipulability` >= :data:`MIN_MANIPULABILITY` on
every sample of every contour and move.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from planning.errors import SingularityError
from planning.kinematics import MIN_MANIPULABILITY, Kinematics
from planning.kinematics.ik_spherical import branch_label
from planning.workplane import WorkPlane


def check_manipulability(kinematics: Kinematics, work_plane: WorkPlane, parts: Sequence[tuple[str, np.ndarray]]) -> None:
    """Raise SingularityError if a joint state of ``parts`` (what, as messages name it: a contour
    or a move; its samples (N, 6) rad), in their order, has manipulability below
    :data:`MIN_MANIPULABILITY`; for a move whose two ends are in different arm configurations
    the message says so (a configuration change always passes a singularity). One
    manipulability call for all parts."""
    arrays = [np.atleast_2d(np.asarray(q, dtype=np.float64)) for _, q in parts]
    values = kinematics.manipulability(np.vstack(arrays))
    low = np.flatnonzero(values < MIN_MANIPULABILITY)
    if not low.size:
        return
    bad, manipulability = int(low[0]), float(values[low[0]])
    ends = np.cumsum([len(q) for q in arrays])
    part = int(np.searchsorted(ends, bad, side="right"))
    what, q, bad = parts[part][0], arrays[part], bad - (ends[part - 1] if part else 0)
    position = kinematics.fk(q[bad])[:3, 3]
    x, y, height = work_plane.to_plane(position[None])[0]
    place = f"at ({x:.1f}, {y:.1f}) mm on the plane"
    if abs(height) >= 0.05:
        place = f"{height:.1f} mm above ({x:.1f}, {y:.1f}) mm on the plane"
    configurations = [kinematics.configuration_of(q[0]), kinematics.configuration_of(q[-1])]
    change = ""
    if None not in configurations and configurations[0] != configurations[1]:
        change = (f"; it changes the arm's configuration from {branch_label(configurations[0])} to "
                  f"{branch_label(configurations[1])}, which always passes a singularity")
    raise SingularityError(
        position, manipulability,
        f"{what} passes near a singularity of the arm {place} (manipulability {manipulability:.2g}, "
        f"the least allowed {MIN_MANIPULABILITY:g}){change}; "
        "move or shrink the picture, or move the work plane",
    )
