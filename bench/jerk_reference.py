"""How far the drawing law is from a jerk-limited optimum: a direct search for the fewest servo
periods in which each of a plan's shorter contours can be drawn on its own joint path under the
validator's own checks; units mm, rad, s.

    python bench/jerk_reference.py [--robot jaka-zu7,paper-arm] [--contours 12]
        [--max-samples 120] [--json bench/results/jerk_reference.json]

Per robot the sample logo is planned as :mod:`bench.plan` plans it (the ``topp`` law). Of its
contours, the ``--contours`` shortest whose law takes at most ``--max-samples`` periods are
taken (the search is a dense SLSQP, cubic in the samples). For each, with the planner's own joint
path q(s) (the contour's clamped quintic, drawn from the joint state the plan reaches it in):

- ``law``: the planner's drawing time (its fitted time law), s;
- ``toppra``: the jerk-free time-optimal reference of :mod:`bench.reference`, s;
- ``jerk-limited``: the fewest periods N for which SLSQP (scipy) finds arc lengths s_0..s_N,
  rest at both ends (three rest copies padded each side, as the limit fit and the validator's
  stencils across a contour's ends see them), with every 8 ms finite difference of q(s_k)
  within the joint velocity, acceleration and jerk limits and every step within the requested
  tool speed. Bisection on N between toppra's time and the law's. Each solution found is checked
  again here by plain differences. A found N is a constructive upper bound of the jerk-limited
  optimum on that path (the samples exist and pass); a failed search proves nothing, so the
  figure may be above the optimum, never below what the samples allow.

Prints a table per robot (per contour and the sums, with ratios to toppra) and writes the JSON.
It answers one question of issue 12: is the gap between the law and toppra's jerk-free timing
the joint jerk itself, or the law? The planner cannot use this search (a fraction of a second
per short contour, against the whole plan's 2 s).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from scipy.interpolate import make_interp_spline
from scipy.optimize import minimize

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.reference import REF_GRID_MM, toppra_time  # noqa: E402
from planning.contours import contours_from_picture  # noqa: E402
from planning.kinematics import JointLimits, Kinematics, load_robot  # noqa: E402
from planning.ordering import OrderingProblem, solve  # noqa: E402
from planning.placement import Placement  # noqa: E402
from planning.trajectory import TrajectoryParams, build_trajectory, clear_memo  # noqa: E402
from planning.trajectory.assemble import drawn_contours  # noqa: E402
from planning.trajectory.drawing import ContourDrawer  # noqa: E402
from planning.trajectory.differences import limit_ratios  # noqa: E402
from planning.trajectory.limits_fit import fit_contour  # noqa: E402
from planning.trajectory.samples import KIND_DRAW  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
REST_PAD = 3
"""Rest copies padded at each end of a contour's samples (as the limit fit pads them)."""
FEASIBLE_TOL = 1e-6
"""Largest excess of a finite difference over its limit (as a fraction of it) still counted as
inside, for SLSQP's own feasibility tolerance."""


def usage(s: np.ndarray, path: Any, limits: JointLimits, speed_mm_s: float, period_s: float) -> float:
    """Worst ratio of a finite difference to its limit over the padded samples ``s`` (mm): joint
    velocity, acceleration and jerk of q(s) by plain differences, and the tool's step over
    ``speed_mm_s``; also 2 if ``s`` ever goes backwards."""
    worst = float(limit_ratios(path(s), period_s, limits.v_max, limits.a_max, limits.j_max).max())
    steps = np.diff(s)
    return max(worst, float(steps.max() / period_s / speed_mm_s), 2.0 if steps.min() < -1e-9 else 0.0)


def padded(inner: np.ndarray, length: float) -> np.ndarray:
    """Arc lengths of a contour's samples with the rest copies: 0 (pad + 1 times), the inner
    samples, then the length (pad + 1 times), mm."""
    return np.r_[np.zeros(REST_PAD + 1), inner, np.full(REST_PAD + 1, length)]


def feasible(n: int, guess: np.ndarray, length: float, path: Any, limits: JointLimits, speed_mm_s: float,
             period_s: float) -> np.ndarray | None:
    """Inner samples (n - 1,) of an n-period drawing that pass :func:`usage` <= 1, found by SLSQP
    from ``guess`` (the law's samples resampled to n periods), or None if the search fails."""
    t_guess = np.linspace(0.0, 1.0, len(guess))
    x0 = np.interp(np.linspace(0.0, 1.0, n + 1), t_guess, guess)[1:-1]

    def margins(x: np.ndarray) -> np.ndarray:
        s = padded(x, length)
        q = path(s)
        out = [1.0 - np.abs(np.diff(q, order, axis=0)).ravel() / period_s**order / np.tile(lim, len(q) - order)
               for order, lim in ((1, limits.v_max), (2, limits.a_max), (3, limits.j_max))]
        steps = np.diff(s)
        return np.concatenate([*out, 1.0 - steps / period_s / speed_mm_s, steps])

    res = minimize(lambda x: 0.0, x0, method="SLSQP", constraints=[{"type": "ineq", "fun": margins}],
                   options={"maxiter": 300, "ftol": 1e-10})
    if usage(padded(res.x, length), path, limits, speed_mm_s, period_s) <= 1.0 + FEASIBLE_TOL:
        return res.x
    return None


def fewest_periods(law_s: np.ndarray, length: float, path: Any, limits: JointLimits, speed_mm_s: float,
                   period_s: float, lower_s: float) -> tuple[int, np.ndarray, float]:
    """Fewest periods found feasible by bisection between ``lower_s`` (toppra's time) and the
    law's own count, that solution's inner samples (mm) and its :func:`usage` (1 = some limit
    reached)."""
    hi = len(law_s) - 1
    lo = max(int(math.floor(lower_s / period_s)) - 1, REST_PAD)
    best = law_s[1:-1]
    while hi - lo > 1:
        mid = (lo + hi) // 2
        found = feasible(mid, np.r_[0.0, best, length], length, path, limits, speed_mm_s, period_s)
        if found is None:
            lo = mid
        else:
            hi, best = mid, found
    return hi, best, usage(padded(best, length), path, limits, speed_mm_s, period_s)


def robot_reference(robot: str, contours_wanted: int, max_samples: int) -> dict[str, Any]:
    """The table of one robot (module docstring)."""
    contours, _ = contours_from_picture(ROOT / "config" / "samples" / "logo.png", Placement(width_mm=200.0))
    model = load_robot(robot)
    kin = Kinematics(model)
    plane = model.default_work_plane
    start = plane.to_plane(kin.fk(model.home_q[None])[:, :3, 3])[0, :2]
    tour = solve(OrderingProblem(contours, start, True), "aco", seed=0)
    params = TrajectoryParams()
    clear_memo()
    traj = build_trajectory(contours, tour, kin, plane, params, model.home_q)
    drawn = drawn_contours(contours, tour)
    closed = [contours[i].closed for i in tour.order]
    seeds = [traj.q[seg.start - 1] for seg in traj.segments if seg.kind == KIND_DRAW]
    drawer = ContourDrawer(kin, plane, model.limits, params)
    order = np.argsort([contours[i].length_mm for i in tour.order], kind="stable")
    rows = []
    for k in order:
        if len(rows) == contours_wanted:
            break
        prepared = drawer.prepare(drawn[k], closed[k], seeds[k])
        fitted = fit_contour(drawer, prepared, model.limits, params, f"contour {k}")
        if len(fitted.sampled.s) - 1 > max_samples:
            continue
        length = prepared.path.length_mm
        s_ref = np.linspace(0.0, length, max(int(math.ceil(length / REF_GRID_MM)), 5) + 1)
        free = make_interp_spline(prepared.s_raw, prepared.q_raw, k=5)
        ref = toppra_time(s_ref, free(s_ref), model.limits.v_max, model.limits.a_max, params.draw_speed_mm_s)
        t0 = time.perf_counter()
        n, _, used = fewest_periods(fitted.sampled.s, length, prepared.joint_path, model.limits,
                                 params.draw_speed_mm_s, params.period_s, ref)
        rows.append({"contour": int(tour.order[k]), "length_mm": length, "law_s": fitted.sampled.duration_s,
                     "toppra_s": ref, "jerk_limited_s": n * params.period_s, "jerk_limited_usage": used,
                     "search_s": time.perf_counter() - t0})
    sums = {key: float(sum(r[key] for r in rows)) for key in ("length_mm", "law_s", "toppra_s", "jerk_limited_s")}
    return {"robot": robot, "contours": rows, "sum": sums}


def print_table(result: dict[str, Any]) -> None:
    """One robot's table: per contour and the sums, ratios to toppra."""
    print(f"{result['robot']}: the shortest contours of the logo, drawing time (s) and / toppra")
    print(f"  {'contour':>7} {'mm':>7} {'toppra':>7} {'law':>7} {'x':>6} {'jerk-lim':>8} {'x':>6} {'usage':>6}")
    for r in result["contours"]:
        print(f"  {r['contour']:>7} {r['length_mm']:7.2f} {r['toppra_s']:7.3f} {r['law_s']:7.3f} "
              f"{r['law_s'] / r['toppra_s']:6.3f} {r['jerk_limited_s']:8.3f} {r['jerk_limited_s'] / r['toppra_s']:6.3f} "
              f"{r['jerk_limited_usage']:6.3f}")
    s = result["sum"]
    print(f"  {'sum':>7} {s['length_mm']:7.1f} {s['toppra_s']:7.3f} {s['law_s']:7.3f} {s['law_s'] / s['toppra_s']:6.3f} "
          f"{s['jerk_limited_s']:8.3f} {s['jerk_limited_s'] / s['toppra_s']:6.3f}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", default="jaka-zu7,paper-arm", help="robot preset(s), comma separated")
    ap.add_argument("--contours", type=int, default=12, help="how many of the shortest contours")
    ap.add_argument("--max-samples", type=int, default=120, help="skip contours the law draws in more periods")
    ap.add_argument("--json", default=str(ROOT / "bench" / "results" / "jerk_reference.json"))
    args = ap.parse_args(argv)
    results = [robot_reference(r, args.contours, args.max_samples) for r in args.robot.split(",")]
    for result in results:
        print_table(result)
    out = Path(args.json)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"robots": results}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
