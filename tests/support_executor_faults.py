"""Provoking exceptions inside the daemon (its executor, its intake), through third-party calls only.

Nothing of tracecell is replaced and nothing in the package reads a switch: a ``sitecustomize.py``
written by :func:`site_dir` into a test folder, put first on the daemon's ``PYTHONPATH``, wraps
one library entry point at interpreter start-up in every process of that daemon (the daemon, its
stream process, its planner). Production never has that folder on its path, so users cannot
reach the hook.

- ``"stop_profile"``: in the stream process, the first ruckig stop profile
  (:mod:`drivers.stop_profile`) fails to plan (ruckig answers ``ErrorInvalidInput``), so the
  stop raises the module's ``ValueError`` mid-stream and the stream process re-raises it on the
  daemon's executor thread (the issue's example of an exception the executor did not handle).
- ``"reposition_abort"``: in the daemon process itself, the first quintic spline of a move's lift
  leg (:mod:`planning.trajectory.transitions`, used there only for the move to a plan's start)
  raises :class:`InjectedAbort`, a ``BaseException``: the stand-in for whatever escapes the
  executor's per-job handler and ends its thread.
- ``"intake_json"``: in the daemon process, ``json.loads`` raises a ``RuntimeError`` when the
  intake's submission handler (:meth:`cell.intake.Intake._submit`) parses a payload naming the
  job :data:`FAILING_JOB`: a bug in the intake, on that job alone.
"""

from __future__ import annotations

import multiprocessing
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

INJECTED = "injected by the test's sitecustomize"
"""Part of every injected exception's message."""


class InjectedAbort(BaseException):
    """Not an ``Exception``: escapes ``except Exception`` handlers (as SystemExit would)."""


def failing_stop_profile(real: Callable[..., Any], nth: int) -> Callable[..., Any]:
    """``ruckig.Ruckig``, except that the ``nth`` instance (1-based) made by
    :mod:`drivers.stop_profile` in this process answers every ``calculate`` with an error."""
    import ruckig

    made = 0

    class _Refusing:
        def calculate(self, *_args: Any) -> Any:
            return ruckig.Result.ErrorInvalidInput

    def factory(*args: Any, **kwargs: Any) -> Any:
        nonlocal made
        if sys._getframe(1).f_globals.get("__name__") == "drivers.stop_profile":
            made += 1
            if made == nth:
                return _Refusing()
        return real(*args, **kwargs)

    return factory


def aborting_leg_spline(real: Callable[..., Any], nth: int) -> Callable[..., Any]:
    """scipy's ``make_interp_spline``, except that its ``nth`` call from
    :mod:`planning.trajectory.transitions` in the daemon process (not in a spawned planner)
    raises :class:`InjectedAbort`."""
    calls = 0

    def make_interp_spline(*args: Any, **kwargs: Any) -> Any:
        nonlocal calls
        if (sys._getframe(1).f_globals.get("__name__") == "planning.trajectory.transitions"
                and multiprocessing.parent_process() is None):
            calls += 1
            if calls == nth:
                raise InjectedAbort(f"leg spline {nth} {INJECTED}")
        return real(*args, **kwargs)

    return make_interp_spline


FAILING_JOB = "intake-bug"
"""The job id whose submissions the ``intake_json`` fault makes the intake fail on."""


def failing_intake_parse(real: Callable[..., Any]) -> Callable[..., Any]:
    """``json.loads``, except that it raises ``RuntimeError`` when the intake's submission
    handler parses a payload naming :data:`FAILING_JOB`."""

    def loads(text: Any, *args: Any, **kwargs: Any) -> Any:
        caller = sys._getframe(1)
        if (caller.f_globals.get("__name__") == "cell.intake" and caller.f_code.co_name == "_submit"
                and FAILING_JOB.encode() in (text if isinstance(text, bytes) else str(text).encode())):
            raise RuntimeError(f"intake parse {INJECTED}")
        return real(text, *args, **kwargs)

    return loads


_INSTALL = {
    "stop_profile": "import ruckig\nruckig.Ruckig = faults.failing_stop_profile(ruckig.Ruckig, {nth})\n",
    "reposition_abort": (
        "import scipy.interpolate\n"
        "scipy.interpolate.make_interp_spline = faults.aborting_leg_spline(scipy.interpolate.make_interp_spline, {nth})\n"
    ),
    "intake_json": "import json\njson.loads = faults.failing_intake_parse(json.loads)\n",
}


def site_dir(folder: Path, fault: str, nth: int = 1) -> Path:
    """``folder`` with a ``sitecustomize.py`` installing ``fault`` (see the module docstring) in
    every Python process started with ``folder`` first on ``PYTHONPATH``; returns ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "sitecustomize.py").write_text(
        "import importlib.util\n"
        f"spec = importlib.util.spec_from_file_location('support_executor_faults', {str(Path(__file__).resolve())!r})\n"
        "faults = importlib.util.module_from_spec(spec)\n"
        "spec.loader.exec_module(faults)\n"
        + _INSTALL[fault].format(nth=int(nth))
    )
    return folder
