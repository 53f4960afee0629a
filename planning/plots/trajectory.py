"""Trajectory plots (paper Fig. 11 and the tool path), PNG via matplotlib's Agg backend.

matplotlib is optional (the ``plots`` extra) and imported only when a plot is drawn.
"""

from __future__ import annotations

import os

import numpy as np

from planning.trajectory.differences import uniform_differences
from planning.trajectory.samples import KIND_DRAW, Trajectory
from planning.workplane import WorkPlane


def _pyplot():  # noqa: ANN202 - matplotlib is optional
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_joint_motion(traj: Trajectory, path: str | os.PathLike[str]) -> None:
    """Joint position, velocity, acceleration and jerk over time (paper Fig. 11), one panel each;
    derivatives are the uniform finite differences the validator checks (rad, rad/s, ...)."""
    plt = _pyplot()
    v, a, j = uniform_differences(traj.q, traj.period_s)
    series = [(traj.q, "position (rad)"), (v, "velocity (rad/s)"), (a, "acceleration (rad/s²)"), (j, "jerk (rad/s³)")]
    fig, axes = plt.subplots(4, 1, figsize=(11, 10), sharex=True)
    for ax, (data, label) in zip(axes, series):
        for k in range(data.shape[1]):
            ax.plot(traj.t[: len(data)], data[:, k], lw=0.7, label=f"q{k + 1}")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(ncol=6, fontsize=8, loc="upper right")
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(f"joint motion, {traj.t.size} samples every {traj.period_s * 1000:.0f} ms")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_tool_path(traj: Trajectory, kinematics, work_plane: WorkPlane, path: str | os.PathLike[str]) -> None:
    """The tool path in the work plane (FK of the samples, mm): drawing solid, moves dashed."""
    plt = _pyplot()
    xy = work_plane.to_plane(kinematics.fk(traj.q)[:, :3, 3])[:, :2]
    fig, ax = plt.subplots(figsize=(11, 6))
    for seg in traj.segments:
        idx = np.arange(max(seg.start - 1, 0), seg.end + 1)
        if seg.kind == KIND_DRAW:
            ax.plot(xy[idx, 0], xy[idx, 1], "k-", lw=0.8)
        else:
            ax.plot(xy[idx, 0], xy[idx, 1], "--", color="tab:red", lw=0.6)
    ax.set_aspect("equal")
    ax.set_xlabel("plane x (mm)")
    ax.set_ylabel("plane y (mm)")
    ax.set_title(f"tool path: drawing {traj.draw_time_s:.1f} s (solid), moves {traj.transit_time_s:.1f} s (dashed)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
