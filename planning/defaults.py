"""Defaults that deliberately differ between offline planning and the cell daemon.

Offline planning (``tracecell plan``, :class:`planning.pipeline.PlanRequest`, the benches) plans
for the arm of the published method, a picture as wide as the paper's square; the cell daemon
(``config/cell.toml``, :mod:`cell.settings`) drives a JAKA arm. Both read their defaults here and
their ``--help`` / comments say which they use. Everything else (speeds, heights, limits of the
trajectory stage) has one default for both: :class:`planning.trajectory.params.TrajectoryParams`.
"""

from __future__ import annotations

OFFLINE_ROBOT = "paper-arm"
"""Robot of ``tracecell plan`` and ``PlanRequest``: the arm of the published method (bench/plan.py
reproduces its figures on it)."""

CELL_ROBOT = "jaka-zu7"
"""Robot of the cell daemon: the arm it drives (its simulated arm is one too)."""

OFFLINE_WIDTH_MM = 200.0
"""Picture width of ``tracecell plan`` when neither width nor scale is given, mm: the paper's
200 mm square."""

CELL_WIDTH_MM = 150.0
"""Picture width of a cell job that gives neither ``width_mm`` nor ``mm_per_px``, mm: 25 mm
inside each side of the 200 x 200 mm square the presets' work planes are checked to reach
(tests/test_robot_presets.py), so a picture of another aspect ratio or a small ``origin_mm``
offset stays reachable."""
