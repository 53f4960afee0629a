"""Bugs named as such: an exception inside planning that is not a :class:`PlanningError`.

A :class:`~planning.errors.PlanningError` is about the job (bad input, an unreachable placement,
...): the user can act on its message. Any other exception raised while planning is a bug in
tracecell, or a library call given inputs that break its preconditions (e.g. scipy's "`x` must be
strictly increasing sequence"). :func:`where` marks the stage boundaries of the pipeline and the
per-contour loop of the trajectory stage; an unexpected exception leaving one of them becomes an
:class:`InternalError` that says what failed, in which stage and on which contour, and carries the
original traceback as text (it crosses process boundaries: the forked contour worker, the
daemon's planner process, where the original traceback object does not survive pickling).
"""

from __future__ import annotations

import traceback
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from planning.errors import PlanningError

_REPO_ROOT = Path(__file__).resolve().parents[1]
_OWN_PACKAGES = ("planning", "cell", "drivers", "config")
"""tracecell's packages (folders of the repository root): where ``raised_at`` points."""


def _own_location(filename: str) -> str | None:
    """``filename`` relative to the repository if it is in one of tracecell's packages (this
    module excepted: its :func:`where` frames are on every wrapped traceback)."""
    path = Path(filename).resolve()
    if not path.is_relative_to(_REPO_ROOT) or path == Path(__file__).resolve():
        return None
    relative = path.relative_to(_REPO_ROOT)
    return relative.as_posix() if relative.parts[0] in _OWN_PACKAGES else None


class InternalError(Exception):
    """A bug met while planning (deliberately not a :class:`PlanningError`).

    Attributes:
        exception: the original exception's type name, e.g. ``"ValueError"``.
        message: the original exception's message.
        raised_at: ``"path/in/repo.py:123 in function"``: the innermost frame in tracecell's own
            code (the library frames below it are in ``traceback_text``), or "" if unknown.
        traceback_text: the original formatted traceback.
        stage: the pipeline stage it happened in (``contours``, ``ordering``, ``trajectory``,
            ...), or None.
        contour: index (in the plan's ``contours``) of the contour being drawn, or None.
    """

    code = "internal_error"

    def __init__(self, exception: str, message: str, raised_at: str, traceback_text: str,
                 stage: str | None = None, contour: int | None = None) -> None:
        self.exception = exception
        self.message = message
        self.raised_at = raised_at
        self.traceback_text = traceback_text
        self.stage = stage
        self.contour = contour
        super().__init__(exception, message)

    @classmethod
    def from_exception(cls, exc: BaseException, stage: str | None = None, contour: int | None = None) -> InternalError:
        """Wrap ``exc`` (with its traceback) as raised in ``stage`` on ``contour``."""
        ours = [(where_, f) for f in traceback.extract_tb(exc.__traceback__)
                if (where_ := _own_location(f.filename)) is not None]
        raised_at = f"{ours[-1][0]}:{ours[-1][1].lineno} in {ours[-1][1].name}" if ours else ""
        shown = traceback.TracebackException.from_exception(exc)
        shown.stack = traceback.StackSummary.from_list(
            [f for f in shown.stack if Path(f.filename).resolve() != Path(__file__).resolve()])
        text = "".join(shown.format())
        return cls(type(exc).__name__, str(exc), raised_at, text, stage, contour)

    def locate(self, stage: str | None, contour: int | None) -> None:
        """Fill in the stage and contour where still unknown (the innermost tag wins)."""
        if self.stage is None:
            self.stage = stage
        if self.contour is None:
            self.contour = contour

    def __str__(self) -> str:
        where_ = [f"in the {self.stage} stage" if self.stage else "outside any stage"]
        if self.contour is not None:
            where_.append(f"on contour {self.contour}")
        if self.raised_at:
            where_.append(f"at {self.raised_at}")
        return f"{self.exception} {', '.join(where_)}: {self.message}"

    def details(self) -> dict[str, Any]:
        """JSON-ready location: ``stage``, ``contour``, ``exception``, ``raised_at``."""
        return {"stage": self.stage, "contour": self.contour, "exception": self.exception,
                "raised_at": self.raised_at}

    def __reduce__(self) -> tuple[type, tuple[Any, ...]]:
        """Pickle by the constructor's arguments (the error crosses process boundaries)."""
        return self.__class__, (self.exception, self.message, self.raised_at, self.traceback_text,
                                self.stage, self.contour)


@contextmanager
def where(stage: str | None = None, contour: int | None = None) -> Iterator[None]:
    """Tag the block as ``stage`` / ``contour``: a :class:`PlanningError` passes unchanged, an
    :class:`InternalError` from an inner block gets the tags it lacks, and any other
    :class:`Exception` leaves as an :class:`InternalError` (chained to it)."""
    try:
        yield
    except PlanningError:
        raise
    except InternalError as exc:
        exc.locate(stage, contour)
        raise
    except Exception as exc:
        raise InternalError.from_exception(exc, stage, contour) from exc
