"""How each planning stage grows with the job: the same kind of job at 125 .. 2,000 contours.

    python bench/scaling.py [--sizes 125 250 500 1000 2000] [--robot jaka-zu7]
        [--out bench/results/scaling.json]

The job at size n is n small shapes scattered over a 150 x 120 mm field (seeded; the first n of
one fixed layout of 2,000, so a larger job contains the smaller ones): four in five closed
rings 0.8 .. 1.4 mm in radius (24 points), one in five an open stroke 2 .. 4 mm long (8 points),
given as polylines (no picture: the contours stage is the polyline check only). Each size is one
:func:`planning.pipeline.plan`. Prints per size the CPU time of every stage (this process and
the trajectory stage's forked worker; ``other``: the rest of the call, loading the robot model),
the whole plan's wall and CPU time, the cycle time and plan / cycle (wall and CPU), then per
stage the log-log slope of CPU time against n (least squares over all sizes, and between
the two largest: 1 = linear, above ~1.2 faster than linearly), and writes it all as JSON to
``--out``. Wall-clock figures are noisy when other work shares the cores: compare slopes and
ratios taken in the same run.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from planning.kinematics import load_robot  # noqa: E402
from planning.pipeline import PlanRequest, cpu_time_s, plan  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SIZES = (125, 250, 500, 1000, 2000)
STAGES = ("contours", "ordering", "trajectory", "validation", "other")
FIELD_MM = (150.0, 120.0)
"""The field the shapes are scattered over, mm (x, y), centred on the work plane's origin."""


def scattered_shapes(n: int, seed: int = 0) -> list[dict[str, Any]]:
    """The first ``n`` shapes of the fixed layout (module docstring) as polylines, mm."""
    rng = np.random.default_rng(seed)
    total = max(n, max(SIZES))
    cols = int(np.ceil(np.sqrt(total * FIELD_MM[0] / FIELD_MM[1])))
    pitch = FIELD_MM[0] / cols
    cells = rng.permutation(cols * int(np.ceil(total / cols)))[:total]
    shapes = []
    for cell in cells[:n]:
        centre = (np.array([cell % cols, cell // cols]) + 0.5 + rng.uniform(-0.2, 0.2, 2)) * pitch
        centre -= np.array(FIELD_MM) / 2.0
        if rng.random() < 0.8:
            a = np.linspace(0.0, 2.0 * np.pi, 24, endpoint=False)
            pts = centre + rng.uniform(0.8, 1.4) * np.c_[np.cos(a), np.sin(a)]
            shapes.append({"points": pts.tolist(), "closed": True})
        else:
            d = rng.uniform(2.0, 4.0) * np.array([np.cos(t := rng.uniform(0, np.pi)), np.sin(t)])
            pts = centre + np.linspace(-0.5, 0.5, 8)[:, None] * d
            shapes.append({"points": pts.tolist(), "closed": False})
    return shapes


def plan_size(n: int, robot: Any) -> dict[str, Any]:
    """Plan the size-``n`` job; stage wall times, whole wall / CPU times and cycle time, s."""
    request = PlanRequest(polylines=scattered_shapes(n), robot=robot)
    t0, cpu0 = time.perf_counter(), cpu_time_s()
    result = plan(request)
    wall, cpu = time.perf_counter() - t0, cpu_time_s() - cpu0
    result.require_valid()
    stages, stages_cpu = dict(result.timings_s), dict(result.cpu_s)
    stages["other"] = max(wall - sum(stages.values()), 0.0)
    stages_cpu["other"] = max(cpu - sum(stages_cpu.values()), 0.0)
    return {"contours": n, "stage_s": stages, "stage_cpu_s": stages_cpu, "plan_s": wall, "plan_cpu_s": cpu,
            "cycle_s": result.trajectory.cycle_time_s, "ratio": wall / result.trajectory.cycle_time_s,
            "free_travel_mm": result.tour.free_travel_mm}


def slopes(rows: list[dict[str, Any]]) -> dict[str, dict[str, float]]:
    """Per stage (and the whole plan): the log-log slope of CPU time against the contour count
    over all sizes (``fit``) and between the two largest (``top``)."""
    n = np.log([r["contours"] for r in rows])
    out = {}
    for stage in (*STAGES, "plan_cpu"):
        t = np.log(np.maximum([r["plan_cpu_s"] if stage == "plan_cpu" else r["stage_cpu_s"][stage] for r in rows], 1e-6))
        out[stage] = {"fit": float(np.polyfit(n, t, 1)[0]), "top": float((t[-1] - t[-2]) / (n[-1] - n[-2]))}
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sizes", nargs="*", type=int, default=list(SIZES))
    parser.add_argument("--robot", default="jaka-zu7")
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "scaling.json")
    args = parser.parse_args(argv)
    if len(args.sizes) < 2:
        parser.error("give at least two sizes")
    robot = load_robot(args.robot)
    print("CPU s per stage, then the whole plan's wall and CPU time")
    print(f"{'contours':>8} " + " ".join(f"{s:>10}" for s in STAGES)
          + f" {'plan s':>8} {'cpu s':>8} {'cycle s':>8} {'plan/cyc':>8} {'cpu/cyc':>8}")
    rows = []
    for n in sorted(args.sizes):
        rows.append(plan_size(n, robot))
        r = rows[-1]
        print(f"{n:8d} " + " ".join(f"{r['stage_cpu_s'][s]:10.3f}" for s in STAGES)
              + f" {r['plan_s']:8.2f} {r['plan_cpu_s']:8.2f} {r['cycle_s']:8.1f} {r['ratio']:8.2%}"
              f" {r['plan_cpu_s'] / r['cycle_s']:8.2%}", flush=True)
    growth = slopes(rows)
    print("\nlog-log slope of CPU time against contours (1 = linear)")
    for stage, s in growth.items():
        print(f"  {stage:<11} fit {s['fit']:5.2f}   two largest {s['top']:5.2f}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"robot": args.robot, "runs": rows, "slopes": growth}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
