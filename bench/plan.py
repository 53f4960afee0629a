"""Whole-plan benchmark: the sample logo on the paper arm, picture -> validated trajectory.

    python bench/plan.py [--picture config/samples/logo.png] [--robot paper-arm,jaka-zu7]
        [--method aco] [--speed 50] [--out bench/results] [--plots] [--repeat 5]
        [--ref-grid 0.05] [--no-baseline] [--no-jerk-diagnostic]

Per robot: the plan with the default drawing law (``topp``), next to today's figures from the
same run (the same plan with the earlier ``windows`` law: drawing, moves, cycle, trajectory
stage wall and CPU time, the CPU time counting the forked half too); drawing is compared with
toppra's jerk-free time-optimal timing of the same paths (:mod:`bench.reference`: joint velocity
and acceleration limits and the tool speed), moves with the constrained bound below. What
binds the drawing is shown by a diagnostic plan of the same tour with the joint jerk limits
x 100 (velocity and acceleration unchanged; never streamed): its drawing time against toppra,
and both plans against toppra per third of the contours by length (``jerk_diagnostic`` in the
JSON).

Times each stage (contours, ordering, trajectory, validation; wall clock, one process; the first
plan cold, the median of the --repeat - 1 others warm, as in the daemon's long-lived planner), and
compares the cycle time with two lower bounds computed here (:mod:`bench.bounds`),
independently of the planner's choices:

``literal`` (the issue's target, "cycle <= 1.05 x this"):
  - drawing: each contour's rest-to-rest ruckig time law over its spline length at the requested
    speed and the job's tangential acceleration / jerk, no slow-downs;
  - moves: for each transit (and the approach from home and the return), the time-optimal
    rest-to-rest joint-space ruckig duration between its end states (exit -> next entry, at the
    contact height: no lift) under the joint limits.
Both bounds hold for this tour, this configuration and this spline under the planner's own
tangential limits (and its move rule), not for any plan (see bench/bounds.py).
``constrained`` (tighter):
  - drawing: per contour, the larger of the literal law and a time-optimal path
    parameterisation along the contour's joint path under the joint velocity / acceleration
    limits, the tangential acceleration and the requested speed (jerk ignored, except the
    tangential jerk envelope at the two rest ends);
  - moves: per move, the larger of the literal duration and the legs + reversal bound: the
    minimum over the top speeds v1, v2 of T_up(v1) + (vertical reversal) + T_down(v2), T_up(v)
    the least time to go straight along the normal from rest at the contact height to the
    leg top (leg_height_mm) above the exit arriving at upward speed v (T_down: onto the entry), the reversal
    the least time for the tool's vertical velocity to change by v1 + v2 under a bound on its
    vertical acceleration from the joint limits (Jacobian at the lifted points, curvature terms
    included; see bench/bounds.py). Approach and return (one leg, no reversal) keep T_lower /
    T_lift; the legs alone (T_lift + T_lower, any top speed) are reported too.
Prints a table per robot (both bounds, their components and cycle / bound ratios, the toppra
comparison) and writes ``plan.json`` (``{"robots": [...]}``, per robot ``reference_s``,
``draw_over_reference``, ``baseline``, ``lower_bound_s``: the literal ``draw_s``, ``moves_s``, ``total_s`` and ``constrained``, whose
``moves`` has ``legs_s``, ``legs_reversal_s``, ``reversal_s`` and ``per_move`` the per-move terms; and the
PNG plots with --plots) to --out.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.bounds import constrained_bound, contour_paths, literal_bound  # noqa: E402
from bench.reference import REF_GRID_MM, drawing_reference  # noqa: E402
from planning.contours import contours_from_picture  # noqa: E402
from planning.kinematics import Kinematics, load_robot  # noqa: E402
from planning.ordering import OrderingProblem, solve  # noqa: E402
from planning.placement import Placement  # noqa: E402
from planning.trajectory import TrajectoryParams, build_trajectory, clear_memo  # noqa: E402
from planning.trajectory.assemble import drawn_contours  # noqa: E402
from planning.trajectory.params import DRAW_LAW_TOPP, DRAW_LAW_WINDOWS  # noqa: E402
from planning.trajectory.samples import KIND_DRAW, Trajectory  # noqa: E402
from planning.validation import validate  # noqa: E402
from planning.workplane import WorkPlane  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def lower_bound(traj: Trajectory, drawn: list[np.ndarray], closed: list[bool], params: TrajectoryParams,
                kin: Kinematics, plane: WorkPlane) -> dict[str, Any]:
    """Both cycle-time lower bounds described in the module docstring, s: the literal one's
    ``draw_s``, ``moves_s``, ``total_s`` and the constrained one under ``constrained``."""
    t0 = time.perf_counter()
    paths = contour_paths(drawn, closed, params)
    literal = literal_bound(traj, paths, params, kin.model.limits)
    t_literal = time.perf_counter() - t0
    constrained = constrained_bound(traj, paths, kin, plane, params, literal)
    constrained["compute_s"]["splines_and_literal"] = t_literal
    return {"draw_s": literal["draw_s"], "moves_s": literal["moves_s"], "total_s": literal["total_s"],
            "constrained": constrained}


STAGES = ("contours", "ordering", "trajectory", "validation")


def cpu_seconds() -> float:
    """CPU time of this process and its reaped children (the trajectory stage's forked half), s:
    unlike wall time, it does not grow when other processes load the machine."""
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def plan_once(args: argparse.Namespace, robot: str, law: str) -> tuple[dict[str, float], dict[str, Any]]:
    """One whole plan of ``robot`` with drawing time law ``law``, picture -> validated
    trajectory: wall-clock seconds per stage (and ``total``), and what was made (contours,
    report, model, kin, plane, tour, params, traj, rep)."""
    timings: dict[str, float] = {}
    clear_memo()  # a repeated plan must not reuse the previous one's memoised segments
    t0 = time.perf_counter()
    contours, report = contours_from_picture(args.picture, Placement(width_mm=args.width_mm))
    timings["contours"] = time.perf_counter() - t0

    model = load_robot(robot)
    kin = Kinematics(model)
    plane = model.default_work_plane
    start = plane.to_plane(kin.fk(model.home_q[None])[:, :3, 3])[0, :2]
    t0 = time.perf_counter()
    tour = solve(OrderingProblem(contours, start, True), args.method, seed=args.seed)
    timings["ordering"] = time.perf_counter() - t0

    params = TrajectoryParams(draw_speed_mm_s=args.speed, draw_law=law)
    t0, cpu0 = time.perf_counter(), cpu_seconds()
    traj = build_trajectory(contours, tour, kin, plane, params, model.home_q)
    timings["trajectory"] = time.perf_counter() - t0
    timings["trajectory_cpu"] = cpu_seconds() - cpu0

    t0 = time.perf_counter()
    rep = validate(traj, kin, model.limits, contours, tour, plane, params)
    timings["validation"] = time.perf_counter() - t0
    timings["total"] = sum(timings[k] for k in STAGES)
    made = {"contours": contours, "report": report, "model": model, "kin": kin, "plane": plane,
            "tour": tour, "params": params, "traj": traj, "rep": rep}
    return timings, made


def repeated(args: argparse.Namespace, robot: str, law: str) -> tuple[dict[str, float], dict[str, float], dict[str, Any], int]:
    """``args.repeat`` whole plans in this process: the first is cold (imports and first calls
    warming up, as in a fresh ``tracecell plan``), the median of the others is warm (as in the
    daemon's long-lived planner process; the planner's memos are cleared before each plan, so a
    repeat does not reuse the previous plan's segments); the plans are identical
    (deterministic), so what the last one made is returned (cold timings, warm timings, made,
    number of plans)."""
    runs = [plan_once(args, robot, law) for _ in range(max(args.repeat, 1))]
    warm = [t for t, _ in runs[1:]] or [runs[0][0]]
    timings_warm = {k: float(np.median([t[k] for t in warm])) for k in runs[0][0]}
    return dict(runs[0][0]), timings_warm, runs[-1][1], len(runs)


JERK_RELAXED = 100.0
"""Factor on the joint jerk limits of the diagnostic plan that shows what the jerk costs."""


def jerk_diagnostic(made: dict[str, Any], reference: dict[str, Any]) -> dict[str, Any]:
    """What binds the drawing (module docstring): the same tour drawn by the same law with the
    joint jerk limits x ``JERK_RELAXED`` (velocity and acceleration as they are; diagnostic only,
    never streamed), and this plan's and that one's drawing time against toppra per third of
    the contours by length (shortest, middle, longest), s."""
    model = made["model"]
    limits = dataclasses.replace(model.limits, j_max=model.limits.j_max * JERK_RELAXED)
    clear_memo()
    traj = build_trajectory(made["contours"], made["tour"], Kinematics(dataclasses.replace(model, limits=limits)),
                            made["plane"], made["params"], model.home_q)
    clear_memo()
    lengths = np.array([made["contours"][i].length_mm for i in made["tour"].order])
    ref = np.array(reference["per_contour"])
    thirds = np.array_split(np.argsort(lengths, kind="stable"), 3)
    rows = []
    for name, sel in zip(("shortest", "middle", "longest"), thirds):
        plan_s, free_s = (float(draw_times(x)[sel].sum()) for x in (made["traj"], traj))
        rows.append({"third": name, "length_mm": float(lengths[sel].sum()), "reference_s": float(ref[sel].sum()),
                     "draw_s": plan_s, "jerk_relaxed_draw_s": free_s})
    return {"jerk_factor": JERK_RELAXED, "draw_time_s": traj.draw_time_s,
            "draw_over_reference": traj.draw_time_s / reference["draw_s"], "thirds": rows}


def draw_times(traj: Trajectory) -> np.ndarray:
    """(contours,) drawing time of each contour of ``traj`` in tour order, s."""
    return np.array([seg.t_end_s - seg.t_start_s for seg in traj.segments if seg.kind == KIND_DRAW])


def baseline(args: argparse.Namespace, robot: str, reference_s: float) -> dict[str, Any]:
    """Today's figures in the same run: the same plan with the earlier drawing law
    (``draw_law = "windows"``), its times and plan timings, s."""
    timings, timings_warm, made, _ = repeated(args, robot, DRAW_LAW_WINDOWS)
    traj, rep = made["traj"], made["rep"]
    return {"draw_law": DRAW_LAW_WINDOWS, "cycle_time_s": traj.cycle_time_s, "draw_time_s": traj.draw_time_s,
            "transit_time_s": traj.transit_time_s, "draw_over_reference": traj.draw_time_s / reference_s,
            "timings_s": timings, "timings_warm_s": timings_warm, "validation_passed": rep.passed,
            "max_deviation_mm": rep.max_deviation_mm}


def run(args: argparse.Namespace, robot: str) -> dict[str, Any]:
    """The benchmark of one robot (module docstring): the plan with the default drawing law,
    its bounds and toppra reference, and today's law as the baseline in the same run."""
    timings, timings_warm, made, repeats = repeated(args, robot, DRAW_LAW_TOPP)
    contours, report, kin, plane, tour, params, traj, rep = (
        made[k] for k in ("contours", "report", "kin", "plane", "tour", "params", "traj", "rep"))

    drawn = drawn_contours(contours, tour)
    closed = [contours[i].closed for i in tour.order]
    t0 = time.perf_counter()
    bound = lower_bound(traj, drawn, closed, params, kin, plane)
    timings["bounds"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    reference = drawing_reference(traj, contour_paths(drawn, closed, params), kin, plane, params, args.ref_grid)
    timings["reference"] = time.perf_counter() - t0
    con = bound["constrained"]
    result = {
        "picture": str(args.picture), "robot": robot, "method": args.method, "draw_law": params.draw_law,
        "speed_mm_s": params.draw_speed_mm_s,
        "draw_accel_mm_s2": params.draw_accel_mm_s2, "draw_jerk_mm_s3": params.draw_jerk_mm_s3,
        "contours": len(contours), "points": report.total_points, "samples": int(traj.t.size),
        "timings_s": timings, "timings_warm_s": timings_warm, "repeat": repeats,
        "reference_s": reference, "draw_over_reference": traj.draw_time_s / reference["draw_s"],
        "cycle_time_s": traj.cycle_time_s, "draw_time_s": traj.draw_time_s, "transit_time_s": traj.transit_time_s,
        "lower_bound_s": bound, "cycle_over_bound_pct": 100 * (traj.cycle_time_s / bound["total_s"] - 1),
        "cycle_over_bound": {
            name: {"cycle": traj.cycle_time_s / b["total_s"], "draw": traj.draw_time_s / b["draw_s"],
                   "moves": traj.transit_time_s / b["moves_s"]}
            for name, b in (("literal", bound), ("constrained", con))
        },
        "slowed_contours": len(traj.slowed),
        "validation": rep.to_dict(),
        "smoothness": [r.to_dict() for r in traj.smoothness],
        "smoothness_spline_samples": [r.to_dict() for r in traj.smoothness_spline_samples],
    }
    if not args.no_baseline:
        result["baseline"] = baseline(args, robot, reference["draw_s"])
    if not args.no_jerk_diagnostic:
        result["jerk_diagnostic"] = jerk_diagnostic(made, reference)
    if args.plots:
        from planning.plots.trajectory import plot_joint_motion, plot_tool_path

        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        plot_joint_motion(traj, out / f"plan_{robot}_joints.png")
        plot_tool_path(traj, kin, plane, out / f"plan_{robot}_tool_path.png")
    return result


def print_table(r: dict[str, Any]) -> None:
    t = r["timings_s"]
    print(f"{r['picture']}: {r['contours']} contours, {r['points']} points, robot {r['robot']}, ordering {r['method']}")
    w = r["timings_warm_s"]
    print(f"stage        cold (s)  warm (s, median of {max(r['repeat'] - 1, 1)})")
    for k in (*STAGES, "total"):
        print(f"{k:<12} {t[k]:8.3f}  {w[k]:8.3f}")
    b = r["lower_bound_s"]
    c = b["constrained"]
    ratio = r["cycle_over_bound"]
    print(f"bounds       {t['bounds']:8.3f}  (not in total)")
    print(f"reference    {t['reference']:8.3f}  (not in total)")
    print(f"cycle time   {r['cycle_time_s']:8.2f} s  (draw {r['draw_time_s']:.2f}, moves {r['transit_time_s']:.2f}); "
          f"{r['samples']} samples; {r['slowed_contours']} contours slowed")
    print("lower bounds (s)     plan   literal  constrained   plan/literal  plan/constrained")
    for key, name, plan in (("draw_s", "draw", r["draw_time_s"]), ("moves_s", "moves", r["transit_time_s"]),
                            ("total_s", "cycle", r["cycle_time_s"])):
        rk = "cycle" if name == "cycle" else name
        print(f"  {name:<14} {plan:8.2f}  {b[key]:8.2f}  {c[key]:11.2f}   {ratio['literal'][rk]:12.3f}  "
              f"{ratio['constrained'][rk]:16.3f}")
    d, m = c["draw"], c["moves"]
    accel = "the job's tangential a" if r["draw_accel_mm_s2"] is not None else "no tangential a (none set)"
    ends = ("the tangential jerk at the rest ends" if r["draw_accel_mm_s2"] is not None and r["draw_jerk_mm_s3"] is not None
            else "no tangential jerk envelope (none set)")
    print(f"  constrained draw: per contour max(literal law {d['literal_s']:.2f}, TOPP joint v/a + {accel} "
          f"{d['topp_s']:.2f} -> {d['topp_jerk_ends_s']:.2f} with {ends}); "
          f"TOPP wins on {d['contours_topp_binds']} contours")
    print(f"  constrained moves: per move max(direct rest-to-rest {m['direct_s']:.2f}, lift + reversal + lower "
          f"legs {m['legs_reversal_s']:.2f}); legs win on {m['moves_legs_reversal_bind']}; "
          f"(legs alone {m['legs_s']:.2f}, reversal adds {m['reversal_s']:.2f}); one {m['clearance_mm']:g} mm leg "
          f">= {m['leg_time_s'][0]:.4f}..{m['leg_time_s'][1]:.4f} s")
    print(f"cycle is {r['cycle_over_bound_pct']:.1f} % above the literal bound, "
          f"{100 * (ratio['constrained']['cycle'] - 1):.1f} % above the constrained one")
    print("  (both bounds hold for this tour, this configuration and this spline under the planner's own "
          "tangential limits and move rule, not for any plan)")
    print_comparison(r)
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


def print_comparison(r: dict[str, Any]) -> None:
    """Drawing against toppra's jerk-free time-optimal timing of the same paths, moves against
    their constrained bound, cycle and plan time: this plan next to today's law (same run)."""
    ref = r["reference_s"]
    moves_ref = r["lower_bound_s"]["constrained"]["moves_s"]
    cols = [(f"{r['draw_law']} (this plan)", r["draw_time_s"], r["transit_time_s"], r["cycle_time_s"],
             r["timings_warm_s"], r["validation"]["passed"])]
    if "baseline" in r:
        b = r["baseline"]
        cols.append((f"{b['draw_law']} (today)", b["draw_time_s"], b["transit_time_s"], b["cycle_time_s"],
                     b["timings_warm_s"], b["validation_passed"]))
    print(f"{r['robot']}: reference = toppra, joint v/a + {r['speed_mm_s']:g} mm/s tool speed, no jerk, "
          f"grid {ref['grid_mm']:g} mm: drawing {ref['draw_s']:.2f} s; moves reference = the constrained bound "
          f"{moves_ref:.2f} s")
    print("  law                      draw (s)  draw/toppra  moves (s)  moves/bound  cycle (s)  "
          "trajectory warm (s)  trajectory CPU (s)  plan warm (s)  valid")
    for name, draw, moves, cycle, warm, ok in cols:
        print(f"  {name:<24} {draw:8.2f}  {draw / ref['draw_s']:11.3f}  {moves:9.2f}  {moves / moves_ref:11.3f}  "
              f"{cycle:9.2f}  {warm['trajectory']:19.3f}  {warm['trajectory_cpu']:18.3f}  {warm['total']:13.3f}  {ok}")
    if "jerk_diagnostic" in r:
        jd = r["jerk_diagnostic"]
        print(f"  what binds the drawing: the same law with the joint jerk limits x{jd['jerk_factor']:g} draws in "
              f"{jd['draw_time_s']:.2f} s ({jd['draw_over_reference']:.3f} x toppra); "
              "per third of the contours by length:")
        print("    third      length (mm)  toppra (s)  draw (s)  draw/toppra  jerk relaxed (s)  relaxed/toppra")
        for row in jd["thirds"]:
            print(f"    {row['third']:<9} {row['length_mm']:12.1f}  {row['reference_s']:10.2f}  {row['draw_s']:8.2f}  "
                  f"{row['draw_s'] / row['reference_s']:11.3f}  {row['jerk_relaxed_draw_s']:16.2f}  "
                  f"{row['jerk_relaxed_draw_s'] / row['reference_s']:14.3f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--picture", default=str(ROOT / "config" / "samples" / "logo.png"))
    ap.add_argument("--robot", default="paper-arm,jaka-zu7", help="robot preset(s), comma separated")
    ap.add_argument("--method", default="aco")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--speed", type=float, default=50.0, help="drawing speed, mm/s")
    ap.add_argument("--width-mm", type=float, default=200.0)
    ap.add_argument("--out", default=str(ROOT / "bench" / "results"))
    ap.add_argument("--plots", action="store_true", help="write PNG plots (needs matplotlib)")
    ap.add_argument("--repeat", type=int, default=5, help="whole plans timed (1 cold + the rest warm)")
    ap.add_argument("--ref-grid", type=float, default=REF_GRID_MM, help="toppra reference grid, mm")
    ap.add_argument("--no-baseline", action="store_true", help="skip today's law (draw_law = windows)")
    ap.add_argument("--no-jerk-diagnostic", action="store_true",
                    help="skip the diagnostic plan with the joint jerk limits relaxed")
    logging.basicConfig(level=logging.WARNING)
    args = ap.parse_args()
    results = []
    for robot in args.robot.split(","):
        results.append(run(args, robot.strip()))
        print_table(results[-1])
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "plan.json").write_text(json.dumps({"robots": results}, indent=2))


if __name__ == "__main__":
    main()
