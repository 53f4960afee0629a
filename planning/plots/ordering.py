"""Ordering plots: convergence (paper Fig. 8) and the drawing order (paper Fig. 9).

matplotlib is imported lazily with the Agg backend (the ``plots`` extra); units mm.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from planning.ordering.problem import OrderingProblem, Tour, exit_index


def _pyplot():  # noqa: ANN202 - matplotlib is optional
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_convergence(histories: Mapping[str, Sequence[float]], path: str | Path, title: str = "") -> Path:
    """Best length (mm) per iteration for each labelled run; writes a PNG and returns its path."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for label, hist in histories.items():
        ax.plot(np.arange(1, len(hist) + 1), hist, label=label)
    ax.set_xlabel("iteration")
    ax.set_ylabel("best length (mm)")
    ax.set_title(title or "convergence")
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return Path(path)


def free_travel_legs(problem: OrderingProblem, tour: Tour) -> np.ndarray:
    """(n or n+1, 2, 2) free-travel legs of a tour as [from, to] points, mm."""
    pos = problem.start
    legs = []
    for i, e in zip(tour.order, tour.entries):
        c = problem.contours[int(i)]
        legs.append([pos, c.points[int(e)]])
        pos = c.points[exit_index(c, int(e))]
    if problem.return_to_start:
        legs.append([pos, problem.start])
    return np.array(legs)


def plot_order(problem: OrderingProblem, tours: Mapping[str, Tour], path: str | Path) -> Path:
    """Contours with each tour's free-travel legs drawn over them (one panel per tour)."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, len(tours), figsize=(6 * len(tours), 5), squeeze=False)
    for ax, (label, tour) in zip(axes[0], tours.items()):
        for c in problem.contours:
            pts = np.vstack([c.points, c.points[:1]]) if c.closed else c.points
            ax.plot(pts[:, 0], pts[:, 1], color="0.3", lw=0.8)
        for (a, b) in free_travel_legs(problem, tour):
            ax.annotate("", xy=b, xytext=a, arrowprops={"arrowstyle": "->", "color": "tab:red", "lw": 0.8})
        ax.plot(*problem.start, "go")
        ax.set_aspect("equal")
        ax.set_title(f"{label}: free travel {tour.free_travel_mm:.0f} mm")
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("y (mm)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return Path(path)
