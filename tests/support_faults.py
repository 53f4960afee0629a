"""Provoking a genuine bug inside planning: scipy itself raising on an input it must never get.

The planner must hand scipy only inputs that meet scipy's preconditions (e.g. strictly increasing
knots). To test how a violation is reported (``internal_error`` with its stage and contour, not
a user error), :func:`coincident_knots` wraps ``scipy.interpolate.make_interp_spline`` so that
one call made from :mod:`planning.trajectory.drawing` (the joint path of one contour) receives
two coincident knots -- the crash class of issue 10 -- and scipy raises its own ValueError.
Nothing of tracecell is replaced: the planner, the CLI and the daemon run as they are; only the
arguments of one third-party call are corrupted.

- In-process: :func:`install` (monkeypatches drawing's reference to scipy's function).
- Other processes (the CLI, the daemon and its spawned planner): :func:`site_dir` writes a
  ``sitecustomize.py`` that wraps scipy's function at interpreter start-up; put the folder first
  on ``PYTHONPATH``. Each process counts its own calls.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import pytest

SCIPY_MESSAGE = "Expect x to not have duplicates"
"""What scipy says when the knots given to make_interp_spline are not strictly increasing."""
_CALLER = "planning.trajectory.drawing"


def coincident_knots(real: Callable[..., Any], nth: int) -> Callable[..., Any]:
    """``real`` (scipy's ``make_interp_spline``), except that its ``nth`` call (1-based) from
    :mod:`planning.trajectory.drawing` in this process gets its second knot moved onto the first."""
    calls = 0

    def make_interp_spline(x: Any, y: Any, *args: Any, **kwargs: Any) -> Any:
        nonlocal calls
        if sys._getframe(1).f_globals.get("__name__") == _CALLER:
            calls += 1
            if calls == nth:
                x = x.copy()
                x[1] = x[0]
        return real(x, y, *args, **kwargs)

    return make_interp_spline


def install(monkeypatch: pytest.MonkeyPatch, nth: int) -> None:
    """Corrupt the ``nth`` joint-path spline call of the planning in this process."""
    from planning.trajectory import drawing

    monkeypatch.setattr(drawing, "make_interp_spline", coincident_knots(drawing.make_interp_spline, nth))


def site_dir(folder: Path, nth: int) -> Path:
    """``folder`` with a ``sitecustomize.py`` that corrupts the ``nth`` joint-path spline call of
    every Python process started with ``folder`` first on ``PYTHONPATH``; returns ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "sitecustomize.py").write_text(
        "import importlib.util\n"
        "import scipy.interpolate\n"
        f"spec = importlib.util.spec_from_file_location('support_faults', {str(Path(__file__).resolve())!r})\n"
        "faults = importlib.util.module_from_spec(spec)\n"
        "spec.loader.exec_module(faults)\n"
        "scipy.interpolate.make_interp_spline = faults.coincident_knots(\n"
        f"    scipy.interpolate.make_interp_spline, {int(nth)})\n"
    )
    return folder
