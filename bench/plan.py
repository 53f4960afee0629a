"""Whole-plan benchmark: the sample logo on the paper arm, picture -> validated trajectory.

    python bench/plan.py [--picture config/samples/logo.png] [--robot paper-arm]
        [--method aco] [--speed 50] [--out bench/results] [--plots]

Times each stage (contours, ordering, trajectory, validation; wall clock, one process), and
compares the cycle time with a lower bound computed here, independently of the planner's
choices:
  - drawing: each contour's rest-to-rest ruckig time law over its spline length at the requested
    speed and the job's tangential acceleration / jerk, no slow-downs;
  - moves: for each transit (and the approach from home and the return), the time-optimal
    rest-to-rest joint-space ruckig duration between its end states (exit -> next entry, at the
    contact height: no lift) under the joint limits.
Prints a table and writes ``plan.json`` (and the PNG plots with --plots) to --out.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from planning.contours import contours_from_picture  # noqa: E402
from planning.kinematics import Kinematics, load_robot  # noqa: E402
from planning.ordering import OrderingProblem, solve  # noqa: E402
from planning.placement import Placement  # noqa: E402
from planning.trajectory import TrajectoryParams, build_trajectory  # noqa: E402
from planning.trajectory.assemble import drawn_contours  # noqa: E402
from planning.trajectory.cartesian import ContourPath  # noqa: E402
from planning.trajectory.profiles import plan_segment  # noqa: E402
from planning.trajectory.samples import KIND_DRAW, Trajectory  # noqa: E402
from planning.trajectory.timing import rest_to_rest_law  # noqa: E402
from planning.validation import validate  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def lower_bound(traj: Trajectory, drawn: list[np.ndarray], closed: list[bool], params: TrajectoryParams, limits) -> dict[str, float]:
    """The cycle-time lower bound described in the module docstring, s."""
    draw = 0.0
    for pts, is_closed in zip(drawn, closed):
        path = ContourPath(pts, is_closed, smoothing_mm=params.smoothing_mm, spacing_mm=params.knot_spacing_mm,
                           corner_scale_mm=params.corner_scale_mm, corner_angle_deg=params.corner_angle_deg,
                           deviation_budget_mm=params.deviation_budget_mm)
        draw += rest_to_rest_law(path.length_mm, params.draw_speed_mm_s, params.draw_accel_mm_s2,
                                 params.draw_jerk_mm_s3, params.period_s).duration_s
    moves = 0.0
    for seg in traj.segments:
        if seg.kind != KIND_DRAW:
            q0, q1 = traj.q[max(seg.start - 1, 0)], traj.q[seg.end]
            moves += plan_segment(q0, q1, limits.v_max, limits.a_max, limits.j_max, params.period_s).duration_s
    return {"draw_s": draw, "moves_s": moves, "total_s": draw + moves}


def run(args: argparse.Namespace) -> dict[str, Any]:
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    contours, report = contours_from_picture(args.picture, Placement(width_mm=args.width_mm))
    timings["contours"] = time.perf_counter() - t0

    model = load_robot(args.robot)
    kin = Kinematics(model)
    plane = model.default_work_plane
    start = plane.to_plane(kin.fk(model.home_q[None])[:, :3, 3])[0, :2]
    t0 = time.perf_counter()
    tour = solve(OrderingProblem(contours, start, True), args.method, seed=args.seed)
    timings["ordering"] = time.perf_counter() - t0

    params = TrajectoryParams(draw_speed_mm_s=args.speed)
    t0 = time.perf_counter()
    traj = build_trajectory(contours, tour, kin, plane, params, model.home_q)
    timings["trajectory"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    rep = validate(traj, kin, model.limits, contours, tour, plane, params)
    timings["validation"] = time.perf_counter() - t0
    timings["total"] = sum(timings.values())

    drawn = drawn_contours(contours, tour)
    bound = lower_bound(traj, drawn, [contours[i].closed for i in tour.order], params, model.limits)
    result = {
        "picture": str(args.picture), "robot": args.robot, "method": args.method,
        "contours": len(contours), "points": report.total_points, "samples": int(traj.t.size),
        "timings_s": timings,
        "cycle_time_s": traj.cycle_time_s, "draw_time_s": traj.draw_time_s, "transit_time_s": traj.transit_time_s,
        "lower_bound_s": bound, "cycle_over_bound_pct": 100 * (traj.cycle_time_s / bound["total_s"] - 1),
        "slowed_contours": len(traj.slowed),
        "validation": rep.to_dict(),
        "smoothness": [r.to_dict() for r in traj.smoothness],
        "smoothness_spline_samples": [r.to_dict() for r in traj.smoothness_spline_samples],
    }
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "plan.json").write_text(json.dumps(result, indent=2))
    if args.plots:
        from planning.plots.trajectory import plot_joint_motion, plot_tool_path

        plot_joint_motion(traj, out / "plan_joints.png")
        plot_tool_path(traj, kin, plane, out / "plan_tool_path.png")
    return result


def print_table(r: dict[str, Any]) -> None:
    t = r["timings_s"]
    print(f"{r['picture']}: {r['contours']} contours, {r['points']} points, robot {r['robot']}, ordering {r['method']}")
    print("stage        time (s)")
    for k in ("contours", "ordering", "trajectory", "validation", "total"):
        print(f"{k:<12} {t[k]:8.3f}")
    b = r["lower_bound_s"]
    print(f"cycle time   {r['cycle_time_s']:8.2f} s  (draw {r['draw_time_s']:.2f}, moves {r['transit_time_s']:.2f}); "
          f"{r['samples']} samples")
    print(f"lower bound  {b['total_s']:8.2f} s  (draw {b['draw_s']:.2f}, moves {b['moves_s']:.2f}); "
          f"cycle is {r['cycle_over_bound_pct']:.1f} % above; {r['slowed_contours']} contours slowed")
    v = r["validation"]
    print(f"validation   passed={v['passed']} failures={v['failure_counts']} max deviation {v['max_deviation_mm']:.4f} mm, "
          f"min manipulability {v['min_manipulability']:.4f}")
    print("limit usage  " + "  ".join(f"{k} {max(x):.3f}" for k, x in v["limit_usage"].items()))
    for key, what in (("smoothness", "raw = IK of the contour's own points"),
                      ("smoothness_spline_samples", "paper protocol: raw = IK of the Cartesian spline samples")):
        print(f"Table 4 ({what}; both sides by divided differences at their own times)")
        print("joint  acc std raw -> smooth (impr %)   jerk std raw -> smooth (impr %)")
        for s in r[key]:
            if not s["moving"]:
                print(f"q{s['joint']}     (does not move while drawing)")
                continue
            print(f"q{s['joint']}     {s['raw_accel_std']:.4g} -> {s['smooth_accel_std']:.4g} "
                  f"({s['accel_improvement_pct']:.1f})      {s['raw_jerk_std']:.4g} -> {s['smooth_jerk_std']:.4g} "
                  f"({s['jerk_improvement_pct']:.1f})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--picture", default=str(ROOT / "config" / "samples" / "logo.png"))
    ap.add_argument("--robot", default="paper-arm")
    ap.add_argument("--method", default="aco")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--speed", type=float, default=50.0, help="drawing speed, mm/s")
    ap.add_argument("--width-mm", type=float, default=200.0)
    ap.add_argument("--out", default=str(ROOT / "bench" / "results"))
    ap.add_argument("--plots", action="store_true", help="write PNG plots (needs matplotlib)")
    logging.basicConfig(level=logging.WARNING)
    print_table(run(ap.parse_args()))


if __name__ == "__main__":
    main()
