"""How instant the command line feels: wall time of ``tracecell --help`` and of planning a
one-contour icon, against baselines measured in the same run.

    python bench/cli.py [--runs 7] [--root DIR] [--compare DIR] [--json bench/results/cli.json]

Each command runs ``--runs`` times as a fresh process (``python -m cell.cli ...`` with the
checkout ``--root`` first on PYTHONPATH, default this one). ``--compare DIR`` times the two
tracecell commands of another checkout too, in the same rounds (e.g. an older commit unpacked
with ``git archive REV | tar -x -C DIR``), and reports root / compared ratios. The commands, in
rounds (one run of each per round, so machine noise hits them alike):

- ``python -c pass``: the interpreter's own start-up (the floor of any command);
- ``import deps``: importing what planning cannot do without (numpy, scipy.interpolate,
  scipy.ndimage, scipy.spatial, pinocchio, ruckig, cv2): the floor of a plan;
- ``tracecell --help``;
- ``tracecell plan icon.png``: a 40 mm ring (one contour) on the paper arm, written to a
  temporary folder (plots are not written unless asked for with ``--plots``).

Prints median / min / max wall time (s) per command and its ratio to each baseline (median over
median), and writes the figures as JSON. Targets (issue 10): ``--help`` < 0.3 s, a one-contour
plan < 1 s. Wall times depend on the machine and its load; the ratios to the baselines of the
same run are the comparable figures.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.report import report  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
PLANNING_DEPS = "numpy, scipy.interpolate, scipy.ndimage, scipy.spatial, pinocchio, ruckig, cv2"
TARGETS_S = {"tracecell --help": 0.3, "tracecell plan icon.png": 1.0}


def write_icon(path: Path) -> Path:
    """A 64 x 64 px PNG of a dark ring on white: one contour (its outer edge) once filled."""
    import cv2
    import numpy as np

    img = np.full((64, 64), 255, np.uint8)
    cv2.circle(img, (32, 32), 20, 0, -1)
    cv2.imwrite(str(path), img)
    return path


COMPARED = " (compared)"
"""Suffix of the names of the compared checkout's commands."""


def commands(root: Path, work: Path, compare: Path | None) -> dict[str, tuple[list[str], Path]]:
    """The timed commands (argv, checkout), by name."""
    icon = write_icon(work / "icon.png")
    cli = [sys.executable, "-m", "cell.cli"]
    tracecell = {
        "tracecell --help": [*cli, "--help"],
        "tracecell plan icon.png": [*cli, "plan", str(icon), "--out", str(work / "out"), "--width-mm", "40"],
    }
    out = {
        "python -c pass": ([sys.executable, "-c", "pass"], root),
        "import deps": ([sys.executable, "-c", f"import {PLANNING_DEPS}"], root),
        **{name: (argv, root) for name, argv in tracecell.items()},
    }
    if compare is not None:
        out |= {name + COMPARED: (argv, compare) for name, argv in tracecell.items()}
    return out


def time_once(argv: list[str], root: Path) -> float:
    """Wall time (s) of one run of ``argv``, which must exit 0."""
    env = {**os.environ, "PYTHONPATH": str(root)}
    t0 = time.perf_counter()
    proc = subprocess.run(argv, cwd=root, env=env, capture_output=True, text=True)
    elapsed = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(argv)} exited {proc.returncode}: {proc.stderr[-2000:]}")
    return elapsed


def measure(runs: int, root: Path, compare: Path | None) -> dict[str, list[float]]:
    """Wall times (s) of every command, ``runs`` rounds after one untimed warm-up round (file
    caches, compiled bytecode)."""
    with tempfile.TemporaryDirectory(prefix="bench-cli-") as tmp:
        timed = commands(root, Path(tmp), compare)
        for argv, checkout in timed.values():
            time_once(argv, checkout)
        times: dict[str, list[float]] = {name: [] for name in timed}
        for _ in range(runs):
            for name, (argv, checkout) in timed.items():
                times[name].append(time_once(argv, checkout))
    return times


def figures(times: dict[str, list[float]], root: Path, compare: Path | None, runs: int) -> dict[str, Any]:
    """The table: per command median / min / max (s), ratios to the baselines (and to the
    compared checkout), target verdicts."""
    median = {name: statistics.median(t) for name, t in times.items()}
    out: dict[str, Any] = {"root": str(root), "compared": str(compare) if compare else None,
                           "runs": runs, "cpus": os.cpu_count(), "load_1min": round(os.getloadavg()[0], 1)}
    for name, t in times.items():
        out[f"{name}: median_s"] = round(median[name], 3)
        out[f"{name}: min_s"] = round(min(t), 3)
        out[f"{name}: max_s"] = round(max(t), 3)
    for name in TARGETS_S:
        out[f"{name}: x python -c pass"] = round(median[name] / median["python -c pass"], 2)
        out[f"{name}: x import deps"] = round(median[name] / median["import deps"], 2)
        out[f"{name}: target_s"] = TARGETS_S[name]
        out[f"{name}: meets target"] = median[name] < TARGETS_S[name]
        if name + COMPARED in median:
            out[f"{name}: x compared"] = round(median[name] / median[name + COMPARED], 3)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=7, help="timed runs of each command (default 7)")
    parser.add_argument("--root", type=Path, default=ROOT, help="checkout to time (default: this one)")
    parser.add_argument("--compare", type=Path, default=None, help="another checkout to time in the same rounds")
    parser.add_argument("--json", type=Path, default=None, help="output (default bench/results/cli.json)")
    args = parser.parse_args()
    root = args.root.resolve()
    compare = args.compare.resolve() if args.compare else None
    times = measure(args.runs, root, compare)
    report(figures(times, root, compare, args.runs), args.json or ROOT / "bench" / "results" / "cli.json")


if __name__ == "__main__":
    main()
