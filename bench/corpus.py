"""The picture corpus through the real planner: every picture, robot and width, and how it ended.

    python bench/corpus.py [--pictures NAME ...] [--robots paper-arm jaka-zu7]
        [--widths 60 150 300] [--quick] [--out bench/results/corpus.json]

Each run is one :func:`planning.pipeline.plan` (what ``tracecell plan`` does) of a generated
picture (:mod:`bench.corpus_pictures`) placed ``width`` mm wide. Its outcome is ``planned`` (a
plan that passed validation), ``refused:<code>`` (a :class:`~planning.errors.PlanningError`
with its documented code), ``invalid_plan`` (a plan that FAILED validation) or
``crash:<exception>`` (anything else: a bug). Prints a table (picture, robot, width, contours,
outcome, plan time (wall and CPU), cycle time, plan time / cycle time, drawing length), the
outcome counts, the
worst plan-time ratio, and how each stage's CPU time grows with the contour count and the drawing
length (the log-log slope over the planned runs: 1 = linear; above ~1.2 is named as growing
faster than linearly), and writes it all as JSON to ``--out`` (after every run, so a run cut
short keeps what it did). Wall-clock figures are noisy when other work shares the cores; the
CPU time (this process and the planner's forked worker) is not, and the ratios use it too.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
import traceback
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.corpus_pictures import NASTY, PICTURES, picture_bytes  # noqa: E402
from bench.report import report  # noqa: E402
from planning.errors import PlanningError  # noqa: E402
from planning.pipeline import PlanRequest, cpu_time_s, plan  # noqa: E402
from planning.placement import Placement  # noqa: E402

log = logging.getLogger("bench.corpus")
ROOT = Path(__file__).resolve().parents[1]
ROBOTS = ("paper-arm", "jaka-zu7")
WIDTHS_MM = (150.0, 60.0, 300.0)
"""Picture widths, mm, in the order the corpus runs them (the middle one first: a run cut short
has every picture at one width)."""
STAGES = ("contours", "ordering", "trajectory", "validation")
SUPERLINEAR_SLOPE = 1.2
"""A stage whose log-log slope of time against size exceeds this is reported as growing faster
than linearly (the fit's noise on a shared machine is about +-0.1)."""
RATIO_TARGET = 0.03
"""Target plan time / cycle time per picture (issue 10)."""


def plan_picture(name: str, robot: str, width_mm: float) -> dict[str, Any]:
    """Plan corpus picture ``name`` on ``robot`` placed ``width_mm`` wide; one table row (see
    the module docstring for ``outcome``; times s, lengths mm)."""
    data = picture_bytes(name)
    row: dict[str, Any] = {"picture": name, "robot": robot, "width_mm": width_mm, "contours": None,
                           "outcome": None, "message": "", "plan_s": None, "cycle_s": None,
                           "ratio": None, "draw_length_mm": None, "stage_s": {}, "cleaned": None}
    t0, cpu0 = time.perf_counter(), cpu_time_s()
    try:
        result = plan(PlanRequest(picture=data, placement=Placement(width_mm=width_mm), robot=robot))
    except PlanningError as exc:
        row.update(outcome=f"refused:{exc.code}", message=str(exc))
    except Exception as exc:  # a bug: recorded with its traceback, the corpus goes on
        row.update(outcome=f"crash:{type(exc).__name__}", message=f"{exc}\n{traceback.format_exc()}")
    else:
        row.update(
            outcome="planned" if result.validation.passed else "invalid_plan",
            message="" if result.validation.passed else str(dict(result.validation.failure_counts)),
            contours=len(result.contours), cycle_s=result.trajectory.cycle_time_s,
            draw_length_mm=float(sum(c.length_mm for c in result.contours)),
            stage_s=dict(result.timings_s), stage_cpu_s=dict(result.cpu_s), cleaned=result.contour_report.cleaned,
            max_deviation_mm=result.validation.max_deviation_mm,
        )
    row["plan_s"] = time.perf_counter() - t0
    row["plan_cpu_s"] = cpu_time_s() - cpu0
    if row["cycle_s"]:
        row["ratio"] = row["plan_s"] / row["cycle_s"]
        row["cpu_ratio"] = row["plan_cpu_s"] / row["cycle_s"]
    return row


def growth(rows: list[dict[str, Any]]) -> dict[str, dict[str, float]]:
    """Log-log slope of each stage's CPU time (its wall time in runs saved before stages had CPU
    times) and of the whole plan's CPU time against the contour count and against the drawing
    length, over the planned runs (least squares; 1 = linear)."""
    planned = [r for r in rows if r["outcome"] == "planned" and r["contours"] > 1]
    out: dict[str, dict[str, float]] = {}
    if len(planned) < 3:
        return out
    for size in ("contours", "draw_length_mm"):
        x = np.log([r[size] for r in planned])
        if np.ptp(x) == 0:
            continue
        out[size] = {}
        for stage in (*STAGES, "total"):
            t = [r["plan_cpu_s"] if stage == "total" else r.get("stage_cpu_s", r["stage_s"])[stage] for r in planned]
            out[size][stage] = float(np.polyfit(x, np.log(np.maximum(t, 1e-6)), 1)[0])
    return out


def summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Outcome counts, the worst plan-time ratio, the 2,000-contour figure and the growth."""
    planned = [r for r in rows if r["outcome"] == "planned"]
    worst = max(planned, key=lambda r: r["ratio"], default=None)
    worst_cpu = max(planned, key=lambda r: r["cpu_ratio"], default=None)
    big = [r for r in planned if r["contours"] >= 1900]
    slopes = growth(rows)
    return {
        "runs": len(rows),
        "outcomes": dict(sorted(Counter(r["outcome"] for r in rows).items())),
        "worst_ratio": None if worst is None else
        {k: worst[k] for k in ("picture", "robot", "width_mm", "contours", "plan_s", "cycle_s", "ratio")},
        "worst_cpu_ratio": None if worst_cpu is None else
        {k: worst_cpu[k] for k in ("picture", "robot", "width_mm", "contours", "plan_cpu_s", "cycle_s", "cpu_ratio")},
        "over_ratio_target": [f"{r['picture']}/{r['robot']}/{r['width_mm']:g}" for r in planned
                              if r["cpu_ratio"] > RATIO_TARGET],
        "contours_2000": [{k: r.get(k) for k in ("picture", "robot", "width_mm", "contours", "plan_s", "plan_cpu_s",
                                                 "stage_s", "stage_cpu_s")}
                          for r in big],
        "growth_slopes": slopes,
        "superlinear_stages": sorted({f"{stage} vs {size}" for size, st in slopes.items()
                                      for stage, v in st.items() if v > SUPERLINEAR_SLOPE}),
    }


def print_row(r: dict[str, Any]) -> None:
    """One line of the table."""
    def f(v: Any, fmt: str) -> str:
        width = int("".join(ch for ch in fmt.split(".")[0] if ch.isdigit()))
        return "-".rjust(width) if v is None else format(v, fmt)
    print(f"{r['picture']:<22} {r['robot']:<10} {r['width_mm']:5.0f} {f(r['contours'], '6d')} "
          f"{r['outcome']:<30} {r['plan_s']:7.2f} {r['plan_cpu_s']:7.2f} {f(r['cycle_s'], '8.1f')} "
          f"{f(r['ratio'], '7.2%')} {f(r.get('cpu_ratio'), '7.2%')} "
          f"{f(r['draw_length_mm'], '9.0f')}", flush=True)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--pictures", nargs="*", default=None, help="corpus picture names (default all)")
    parser.add_argument("--robots", nargs="*", default=list(ROBOTS))
    parser.add_argument("--widths", nargs="*", type=float, default=list(WIDTHS_MM),
                        help="picture widths, mm (each over all pictures in turn)")
    parser.add_argument("--quick", action="store_true", help="only the nasty slice the tests plan (at each of its widths)")
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "corpus.json")
    parser.add_argument("--merge", nargs="*", type=Path, default=None,
                        help="plan nothing: table and summary of the runs saved in these JSON files (a run in a "
                             "later file replaces the same picture, robot and width in an earlier one)")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    names = list(NASTY) if args.quick else (args.pictures or list(PICTURES))
    widths = sorted(set(NASTY.values())) if args.quick else args.widths
    print(f"{'picture':<22} {'robot':<10} {'width':>5} {'contours':>6} {'outcome':<30} {'plan s':>7} "
          f"{'cpu s':>7} {'cycle s':>8} {'plan/cyc':>7} {'cpu/cyc':>7} {'draw mm':>9}")
    rows = []
    args.out.parent.mkdir(parents=True, exist_ok=True)
    if args.merge is not None:
        latest = {(r["picture"], r["robot"], r["width_mm"]): r  # a later file's rerun wins
                  for path in args.merge for r in json.loads(path.read_text())["runs"]}
        rows = list(latest.values())
        for row in rows:
            print_row(row)
    for width in [] if args.merge is not None else widths:  # each width over all pictures in turn
        for name in names:
            for robot in args.robots:
                rows.append(plan_picture(name, robot, width))
                print_row(rows[-1])
                if not rows[-1]["outcome"].startswith(("planned", "refused")):
                    print(f"    {rows[-1]['message']}", flush=True)
                args.out.write_text(json.dumps({"summary": None, "runs": rows}, indent=1) + "\n")
    figures = summary(rows)
    print()
    report({k: v for k, v in figures.items() if k != "contours_2000"} | {
        "contours_2000": [f"{r['picture']}/{r['robot']}/{r['width_mm']:g}: {r['contours']} contours in "
                          f"{r['plan_s']:.1f} s wall, {r['plan_cpu_s']:.1f} s CPU" for r in figures["contours_2000"]]},
           args.out.with_suffix(".summary.json"))
    args.out.write_text(json.dumps({"summary": figures, "runs": rows}, indent=1) + "\n")
    bad = [r for r in rows if r["outcome"].startswith(("crash", "invalid_plan"))]
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
