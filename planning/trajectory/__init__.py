"""From ordered contours to one timed, jerk-limited joint trajectory at the servo period.

Modules, one job each (toppra-like: geometry, constraints, time laws, joint interpolation and
the algorithm that strings them together are kept apart):

- :mod:`.params` -- :class:`TrajectoryParams`, every tunable of this stage.
- :mod:`.cartesian` -- knots (corner-preserving de-quantisation) and the natural cubic spline
  through a contour, placed by arc length.
- :mod:`.joint_smoothing` -- the paper's clamped quintic B-spline and its Table 4 metric.
- :mod:`.speed_limits` -- constraints: path speed and tangential limits from the joint limits.
- :mod:`.profiles` -- ruckig segments (state to state) and their vectorised evaluation.
- :mod:`.timing` -- the drawing time law in arc length (rest to rest, capped windows).
- :mod:`.drawing` -- one contour: spline -> raw IK -> joint path -> timed samples.
- :mod:`.limits_fit` -- slow a contour down where its joint motion exceeds a limit.
- :mod:`.clearance` -- which move samples are lift / lower legs (shared with the validator).
- :mod:`.transitions` -- lift, travel, lower (and approach / return).
- :mod:`.differences` -- finite differences of sampled joint motion (shared definition).
- :mod:`.samples` -- the :class:`Trajectory` data type.
- :mod:`.assemble` -- :func:`build_trajectory`.
"""

from planning.trajectory.assemble import build_trajectory
from planning.trajectory.params import TrajectoryParams
from planning.trajectory.samples import SegmentInfo, SmoothnessRow, Trajectory
from planning.trajectory.timing import clear_window_memo
from planning.trajectory.transitions import clear_leg_memo


def clear_memo() -> None:
    """Forget the memoised time-law windows and leg height profiles. They are kept across jobs
    within one process, so planning the same job again is faster; a benchmark calls this before
    each timed plan so that a warm run times the work, not the memo."""
    clear_window_memo()
    clear_leg_memo()


__all__ = ["SegmentInfo", "SmoothnessRow", "Trajectory", "TrajectoryParams", "build_trajectory", "clear_memo"]
