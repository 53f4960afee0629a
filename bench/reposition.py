"""The move to a plan's start after a job interrupted mid-contour: its lift and its validation.

    python -m bench.reposition [--robot paper-arm] [--fraction 0.25] [--out bench/results/reposition.json]

Plans the bundled logo, stops it in the middle of its middle contour with the stream's own stop
profile (``drivers/stop_profile.py``: the three-point motion estimate and the jerk-limited
deceleration a cancel or a fault applies), and plans the move from where the arm comes to rest
back to the plan's first setpoint as the executor does (``planning/reposition.py``, at the
cell's ``driver.reposition_speed_fraction``). Reports where the tool stopped (height above the
work plane, mm), the straight lift (length, mm, and how far the tool strays in the plane on it),
the move's length and duration, the validator's verdict and the joint limit usage (fractions of
the arm's v/a/j limits). Prints a table and writes JSON.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from bench.report import report
from cell.robot import arm_limits
from config import config_path
from drivers.stop_profile import deceleration_setpoints, estimate_motion
from planning.kinematics import Kinematics
from planning.pipeline import PlanRequest, plan
from planning.reposition import plan_reposition
from planning.trajectory.samples import KIND_DRAW

ROOT = Path(__file__).resolve().parents[1]


def measure(robot: str, fraction: float) -> dict[str, object]:
    """The figures of the module docstring for ``robot`` at speed ``fraction`` of its limits."""
    result = plan(PlanRequest(picture=str(config_path("samples", "logo.png")), robot=robot, seed=3))
    traj, plane, params = result.trajectory, result.work_plane, result.request.trajectory
    kin = Kinematics(result.robot)
    draws = [s for s in traj.segments if s.kind == KIND_DRAW]
    contour = len(draws) // 2
    k = (draws[contour].start + draws[contour].end) // 2
    p, v, a = estimate_motion(traj.q[k - 2:k + 1], traj.period_s)
    stop = deceleration_setpoints(p, v, a, arm_limits(result.robot), traj.period_s)
    move = plan_reposition(kin, plane, params, stop[-1], traj.q[0], fraction)
    local = plane.to_plane(kin.fk(np.vstack([stop[-1], move.q]))[:, :3, 3])
    top = int(np.argmax(local[:, 2] >= params.clearance_mm - params.height_tol_mm))
    at_stop = plane.to_plane(kin.fk(traj.q[k - 1:k + 1])[:, :3, 3])
    usage = move.validation.limit_usage if move.validation else {}
    return {
        "robot": robot,
        "interrupted_contour": f"{contour} of {len(draws)} (sample {k})",
        "tool_speed_at_stop_mm_s": round(float(np.linalg.norm(np.diff(at_stop, axis=0)) / traj.period_s), 2),
        "stop_duration_s": round(len(stop) * traj.period_s, 3),
        "stopped_height_mm": round(move.start_height_mm, 4),
        "lift_mm": round(move.lift_mm, 3),
        "lift_in_plane_drift_mm": float(np.abs(local[:top + 1, :2] - local[0, :2]).max()),
        "lowest_height_mm": round(float(local[:, 2].min()), 4),
        "move_setpoints": len(move.q),
        "move_duration_s": round(move.duration_s, 3),
        "validation_passed": move.passed,
        "failed_checks": dict(move.validation.failure_counts) if move.validation else None,
        "limit_usage_v_a_j": [round(float(np.max(usage[key])), 3) for key in usage],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", default="paper-arm")
    parser.add_argument("--fraction", type=float, default=0.25, help="share of the joint limits the move may use")
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "reposition.json")
    args = parser.parse_args()
    report(measure(args.robot, args.fraction), args.out)


if __name__ == "__main__":
    main()
