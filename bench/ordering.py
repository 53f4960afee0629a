"""Ordering benchmark: every method on the bundled pictures and random instances, vs references.

    python bench/ordering.py [--quick] [--out bench/results/ordering.json]
        [--instances logo,rand100] [--methods aco,greedy] [--no-paper-table]

Prints a table and writes JSON (and PNG plots when matplotlib is installed).

Instances: the bundled pictures (``config/samples/*.png`` at 200 mm width, when
``planning.contours`` is present), two open-stroke sets (:func:`stroke_instances`: text as
centre-line strokes, the logo's fill hatch) and random uniform instances of N = 20, 100, 500, 2000 contours:
small closed polygons (12-40 points, radius 2-6 mm) and 20 % open arcs, scattered uniformly over a
square of side 200 mm * sqrt(N / 100) (constant density), the tool starting and returning at the
square's lower-left corner. Pictures: start/return at the lower-left corner of the bounding box.

Reference (when elkai (LKH) and/or OR-Tools are importable): a TSP over *fixed* entry points,
alternated with the exact entry DP of :mod:`planning.ordering.entry_dp` (16 spread candidates per
closed contour + the current entry, then all-point refinement):
  entry set E_0 -> LKH (open contours as two end nodes joined by a forced edge; start node; a
  dummy node for "no return") -> order -> DP + refinement -> E_1 -> LKH -> ... (``REF_ROUNDS``),
started from two entry sets (our ``aco`` tour's and the ``greedy`` tour's), keeping the best;
OR-Tools (guided local search, time limit) solves the same matrix on the best entry set, + DP.
This is an *upper* bound on the true optimum (entries are a hard generalised TSP): the gap is
measured against the best tour these strong solvers find, not against a proven optimum.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import logging
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.distance import cdist

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from planning.contour import Contour  # noqa: E402
from planning.ordering import METHODS, OrderingProblem, Tour, random_baseline, solve  # noqa: E402
from planning.ordering.entry_dp import improve_entries  # noqa: E402
from planning.ordering.problem import free_travel_length  # noqa: E402

log = logging.getLogger("bench.ordering")

ROOT = Path(__file__).resolve().parents[1]
REF_ROUNDS = 3
"""LKH -> DP alternations per starting entry set."""
SCALE = 100.0
"""Integer cost units per mm handed to the reference solvers (0.01 mm)."""
PAPER_METHODS = ("aco-paper", "ga", "pso")
PAPER_MAX_N = 500
"""The paper's centroid methods are skipped above this N (aco-paper ~27 s per run at N=1000)."""


# ---------------------------------------------------------------- instances


def random_instance(n: int, seed: int, open_fraction: float = 0.2) -> OrderingProblem:
    """N small contours uniform over a square of side 200 mm * sqrt(N / 100); start at (0, 0)."""
    rng = np.random.default_rng(seed)
    side = 200.0 * np.sqrt(n / 100.0)
    contours = []
    for _ in range(n):
        centre = rng.uniform(0.0, side, 2)
        radius = rng.uniform(2.0, 6.0)
        k = int(rng.integers(12, 41))
        angles = np.sort(rng.uniform(0.0, 2.0 * np.pi, k))
        pts = centre + radius * np.column_stack([np.cos(angles), np.sin(angles)])
        if rng.random() < open_fraction:
            contours.append(Contour(pts[: max(2, k // 2)], closed=False))
        else:
            contours.append(Contour(pts, closed=True))
    return OrderingProblem(contours, np.zeros(2), return_to_start=True)


def picture_instances() -> dict[str, OrderingProblem]:
    """The bundled sample pictures at 200 mm width (empty if contour extraction is missing)."""
    if importlib.util.find_spec("planning.contours") is None:
        return {}
    from planning.contours import contours_from_picture
    from planning.placement import Placement

    out = {}
    for path in sorted((ROOT / "config" / "samples").glob("*.png")):
        contours, _ = contours_from_picture(str(path), Placement(width_mm=200))
        lo = np.vstack([c.points for c in contours]).min(axis=0)
        out[path.stem] = OrderingProblem(contours, lo.copy(), return_to_start=True)
    return out


TEXT_LINES = ("tracecell draws", "open strokes", "as centre lines")
"""The text of the ``text-strokes`` instance (OpenCV's Hershey simplex font)."""


def stroke_instances() -> dict[str, OrderingProblem]:
    """Open-stroke sets: ``text-strokes`` (three lines of text drawn 3 px wide at 900 x 330 px,
    traced as centre lines at 200 mm: text as strokes, each drawable from either end) and
    ``logo-fill`` (the logo's fill hatch at 1.5 mm, 45 degrees: long zig-zag strokes).
    Start/return at the lower-left corner of the bounding box."""
    if importlib.util.find_spec("planning.raster_modes") is None:
        return {}
    import cv2

    from planning.contours import ExtractionOptions
    from planning.picture import binarise, load_grey
    from planning.placement import Placement
    from planning.raster_modes.centerline import contours_from_centerline
    from planning.raster_modes.fill import contours_from_fill

    canvas = np.zeros((330, 900), np.uint8)
    for k, line in enumerate(TEXT_LINES):
        cv2.putText(canvas, line, (20, 90 + 100 * k), cv2.FONT_HERSHEY_SIMPLEX, 2.2, 255, 3)
    sets = {"text-strokes": contours_from_centerline(canvas, Placement(width_mm=200), ExtractionOptions())[0]}
    logo = binarise(load_grey(str(ROOT / "config" / "samples" / "logo.png")))
    sets["logo-fill"] = contours_from_fill(logo, Placement(width_mm=200), ExtractionOptions(), 1.5, 45.0)[0]
    out = {}
    for name, contours in sets.items():
        lo = np.vstack([c.points for c in contours]).min(axis=0)
        out[name] = OrderingProblem(contours, lo.copy(), return_to_start=True)
    return out


# ---------------------------------------------------------------- references


def _fixed_point_matrix(problem: OrderingProblem, order: np.ndarray, entries: np.ndarray
                        ) -> tuple[np.ndarray, list[tuple[int, int]]]:
    """Integer TSP matrix over the fixed entry points and the node -> (contour, end) map.

    Nodes: the start, one per closed contour (its entry), two per open contour (its ends, joined
    by a forced zero edge; every other edge costs + M), and a dummy when the tour does not return.
    """
    entry_of = {int(c): int(e) for c, e in zip(order, entries)}
    pts, nodes = [problem.start], [(-1, -1)]
    for c, contour in enumerate(problem.contours):
        if contour.closed:
            pts.append(contour.points[entry_of[c]])
            nodes.append((c, entry_of[c]))
        else:
            for end in (0, contour.n_points - 1):
                pts.append(contour.points[end])
                nodes.append((c, end))
    xy = np.array(pts)
    real = np.rint(cdist(xy, xy) * SCALE)
    big = float(real.max()) * 2.0 + 1.0
    cost = real + big
    for a in range(len(nodes)):
        for b in (a - 1, a + 1):
            if 0 <= b < len(nodes) and nodes[a][0] == nodes[b][0] >= 0:
                cost[a, b] = 0.0
    np.fill_diagonal(cost, 0.0)
    if not problem.return_to_start:
        row = np.full(len(nodes) + 1, big)
        row[0] = 0.0
        row[-1] = 0.0
        cost = np.block([[cost, row[:-1, None]], [row[None, :]]])
        nodes.append((-2, -2))
    return cost.astype(np.int64), nodes


def _decode(problem: OrderingProblem, cycle: list[int], nodes: list[tuple[int, int]]
            ) -> tuple[np.ndarray, np.ndarray]:
    """Order and entries from a solver's cycle of matrix nodes (started anywhere)."""
    k = cycle.index(0)
    seq = cycle[k:] + cycle[:k]
    if not problem.return_to_start and nodes[seq[1]][0] == -2:
        seq = [seq[0]] + seq[1:][::-1]  # leave the start away from the dummy
    order, entries = [], []
    for v in seq[1:]:
        c, end = nodes[v]
        if c >= 0 and (not order or order[-1] != c):
            order.append(c)
            entries.append(end)
    return np.array(order), np.array(entries)


def _lkh(cost: np.ndarray) -> list[int]:
    import elkai

    return list(elkai.DistanceMatrix(cost.tolist()).solve_tsp(runs=10))[:-1]


def _ortools(cost: np.ndarray, time_limit_s: float) -> list[int]:
    from ortools.constraint_solver import pywrapcp, routing_enums_pb2

    n = len(cost)
    manager = pywrapcp.RoutingIndexManager(n, 1, 0)
    routing = pywrapcp.RoutingModel(manager)
    mat = cost.tolist()
    cb = routing.RegisterTransitCallback(
        lambda i, j: mat[manager.IndexToNode(i)][manager.IndexToNode(j)])
    routing.SetArcCostEvaluatorOfAllVehicles(cb)
    params = pywrapcp.DefaultRoutingSearchParameters()
    params.first_solution_strategy = routing_enums_pb2.FirstSolutionStrategy.PATH_CHEAPEST_ARC
    params.local_search_metaheuristic = routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH
    params.time_limit.FromMilliseconds(int(time_limit_s * 1000))
    sol = routing.SolveWithParameters(params)
    idx, cycle = routing.Start(0), []
    while not routing.IsEnd(idx):
        cycle.append(manager.IndexToNode(idx))
        idx = sol.Value(routing.NextVar(idx))
    return cycle


def _round(problem: OrderingProblem, order: np.ndarray, entries: np.ndarray, solver: str,
           time_limit_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """One reference round: TSP on the fixed entry points, then the exact entry DP."""
    cost, nodes = _fixed_point_matrix(problem, order, entries)
    cycle = _lkh(cost) if solver == "lkh" else _ortools(cost, time_limit_s)
    o, e = _decode(problem, cycle, nodes)
    e, r = improve_entries(problem, o, e)
    return o, e, r, free_travel_length(problem, o, e, r)


def reference(problem: OrderingProblem, seeds: list[Tour], ortools_s: float) -> dict[str, Any]:
    """Best reference length (mm) by LKH and OR-Tools (see the module docstring)."""
    out: dict[str, Any] = {}
    t0 = time.perf_counter()
    best: tuple[float, np.ndarray, np.ndarray] | None = None
    if importlib.util.find_spec("elkai") is not None:
        for tour in seeds:
            order, entries = tour.order, tour.entries
            for _ in range(REF_ROUNDS):
                order, entries, _, length = _round(problem, order, entries, "lkh", 0.0)
                if best is None or length < best[0] - 1e-9:
                    best = (length, order, entries)
        out["lkh_mm"] = best[0] if best else None
        out["lkh_s"] = time.perf_counter() - t0
    if importlib.util.find_spec("ortools") is not None:
        t1 = time.perf_counter()
        order, entries = (best[1], best[2]) if best else (seeds[0].order, seeds[0].entries)
        _, _, _, length = _round(problem, order, entries, "ortools", ortools_s)
        out["ortools_mm"] = length
        out["ortools_s"] = time.perf_counter() - t1
    lengths = [v for k, v in out.items() if k.endswith("_mm") and v is not None]
    out["best_mm"] = min(lengths) if lengths else None
    return out


# ---------------------------------------------------------------- benchmark


def run_instance(name: str, problem: OrderingProblem, quick: bool, ref_max_n: int,
                 methods: list[str]) -> dict[str, Any]:
    """``methods`` once (seed 0) on one instance, with the random baseline and the reference."""
    n = problem.n
    mean, std = random_baseline(problem, seed=0, shuffles=20)
    row: dict[str, Any] = {"instance": name, "n": n, "random_mean_mm": mean, "random_std_mm": std,
                           "methods": {}, "skipped": []}
    tours: dict[str, Tour] = {}
    for method in methods:
        if method in PAPER_METHODS and n > (200 if quick else PAPER_MAX_N):
            row["skipped"].append(method)
            continue
        tour = solve(problem, method, seed=0)
        tours[method] = tour
        row["methods"][method] = {"free_travel_mm": tour.free_travel_mm,
                                  "centroid_path_mm": tour.centroid_path_mm,
                                  "ratio_to_random": tour.free_travel_mm / mean,
                                  "time_s": tour.runtime_s}
    row["aco_le_greedy"] = tours["aco"].free_travel_mm <= tours["greedy"].free_travel_mm + 1e-9
    if n <= ref_max_n:
        ref = reference(problem, [tours["aco"], tours["greedy"]],
                        ortools_s=1.0 if quick else min(10.0, max(2.0, n / 50.0)))
        row["reference"] = ref
        if ref.get("best_mm"):
            for m in row["methods"].values():
                m["gap_to_reference"] = m["free_travel_mm"] / ref["best_mm"] - 1.0
    return row


def paper_table(problem: OrderingProblem, runs: int = 4) -> tuple[dict[str, Any], dict[str, list[Tour]]]:
    """The paper's Table 3/5 shape: per method, 4 seeded runs: max/min/mean/std, convergence."""
    mean, _ = random_baseline(problem, seed=0, shuffles=20)
    table: dict[str, Any] = {"random_mean_mm": mean, "rows": {}}
    all_tours: dict[str, list[Tour]] = {}
    for method in ("aco-paper", "ga", "pso", "random", "greedy", "aco"):
        tours = [solve(problem, method, seed=s) for s in range(runs)]
        all_tours[method] = tours
        ft = np.array([t.free_travel_mm for t in tours])
        cp = np.array([t.centroid_path_mm for t in tours])
        table["rows"][method] = {
            "free_max_mm": float(ft.max()), "free_min_mm": float(ft.min()),
            "free_mean_mm": float(ft.mean()), "free_std_mm": float(ft.std()),
            "centroid_mean_mm": float(cp.mean()),
            "iterations_to_converge": float(np.mean([t.iterations_to_converge for t in tours])),
            "min_over_random": float(ft.min() / mean),
            "time_mean_s": float(np.mean([t.runtime_s for t in tours])),
        }
    return table, all_tours


def format_rows(rows: list[dict[str, Any]]) -> str:
    """The instance table as text."""
    lines = [f"{'instance':<10}{'N':>6} {'method':<10}{'free mm':>10}{'/random':>9}"
             f"{'time s':>9}{'gap ref':>9}"]
    for row in rows:
        for method, m in row["methods"].items():
            gap = m.get("gap_to_reference")
            lines.append(f"{row['instance']:<10}{row['n']:>6} {method:<10}{m['free_travel_mm']:>10.1f}"
                         f"{m['ratio_to_random']:>9.3f}{m['time_s']:>9.3f}"
                         f"{'' if gap is None else f'{100 * gap:>8.2f}%':>9}")
        ref = row.get("reference")
        if ref and ref.get("best_mm") is not None:  # None: neither reference solver installed
            lines.append(f"{'':<17}reference {ref['best_mm']:>10.1f}  (LKH {ref.get('lkh_mm')}, "
                         f"OR-Tools {ref.get('ortools_mm')})")
        if row["skipped"]:
            lines.append(f"{'':<17}skipped at this N: {', '.join(row['skipped'])}")
    return "\n".join(lines)


def format_paper(name: str, table: dict[str, Any]) -> str:
    """The Table 3/5 shape as text."""
    lines = [f"paper table on {name} (4 runs; random mean L0 = {table['random_mean_mm']:.1f} mm)",
             f"{'method':<10}{'max':>9}{'min':>9}{'mean':>9}{'std':>8}{'iter':>7}{'min/L0':>8}{'time s':>8}"]
    for method, r in table["rows"].items():
        lines.append(f"{method:<10}{r['free_max_mm']:>9.1f}{r['free_min_mm']:>9.1f}{r['free_mean_mm']:>9.1f}"
                     f"{r['free_std_mm']:>8.1f}{r['iterations_to_converge']:>7.1f}"
                     f"{r['min_over_random']:>8.3f}{r['time_mean_s']:>8.3f}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; print the tables; write JSON and plots."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="CI-sized: N = 20, 100; short references")
    ap.add_argument("--out", default=str(ROOT / "bench" / "results" / "ordering.json"))
    ap.add_argument("--ref-max-n", type=int, default=None, help="largest N given a reference")
    ap.add_argument("--instances", default=None,
                    help="comma-separated instance names (default: all), e.g. logo,rand100")
    ap.add_argument("--methods", default=None,
                    help="comma-separated methods (default: all; aco and greedy always run)")
    ap.add_argument("--no-paper-table", action="store_true", help="skip the 4-run paper table")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    sizes = (20, 100) if args.quick else (20, 100, 500, 2000)
    ref_max_n = args.ref_max_n if args.ref_max_n is not None else (150 if args.quick else 500)
    instances = dict(picture_instances())
    instances.update(stroke_instances())
    instances.update({f"rand{n}": random_instance(n, seed=n) for n in sizes})
    if args.instances:
        wanted = args.instances.split(",")
        unknown = sorted(set(wanted) - set(instances))
        if unknown:
            ap.error(f"unknown instance(s) {', '.join(unknown)}; choose from {', '.join(instances)}")
        instances = {name: instances[name] for name in wanted}
    methods = list(METHODS)
    if args.methods:
        chosen = set(args.methods.split(",")) | {"aco", "greedy"}
        if chosen - set(METHODS):
            ap.error(f"unknown method(s) {', '.join(sorted(chosen - set(METHODS)))}")
        methods = [m for m in METHODS if m in chosen]
    rows = [run_instance(name, p, args.quick, ref_max_n, methods) for name, p in instances.items()]
    print(format_rows(rows))
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    if args.no_paper_table:
        out.write_text(json.dumps({"instances": rows, "quick": args.quick}, indent=1))
        print(f"\nwrote {out}")
        return 0
    paper_name = "logo" if "logo" in instances else "rand100"
    table, tours = paper_table(instances[paper_name])
    print()
    print(format_paper(paper_name, table))
    out.write_text(json.dumps({"instances": rows, "paper_table": {paper_name: table},
                               "quick": args.quick}, indent=1))
    if importlib.util.find_spec("matplotlib") is not None:
        from planning.plots.ordering import plot_convergence, plot_order

        problem = instances[paper_name]
        plot_convergence({f"{m} (centroid tour S)" if m in PAPER_METHODS else f"{m} (free travel)":
                          tours[m][0].history for m in ("aco-paper", "ga", "pso", "aco")},
                         out.parent / "ordering_convergence.png", f"convergence on {paper_name}")
        plot_order(problem, {m: tours[m][0] for m in ("random", "aco-paper", "aco")},
                   out.parent / "ordering_order.png")
    print(f"\nwrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
