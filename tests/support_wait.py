"""Waiting on events in tests: :func:`until` polls a probe until it reports the event, with a
deadline (:func:`within`: the same, a missed deadline answered with None instead of a failure).
The poll interval is only how often the probe is asked; it never stands for the event (a sleep
never proves that something did not happen)."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TypeVar

T = TypeVar("T")


def within(probe: Callable[[], T | None], timeout_s: float, poll_s: float = 0.05) -> T | None:
    """``probe()``'s first truthy value within ``timeout_s`` (s), asked every ``poll_s`` (s), and
    once more at the deadline; None if none (``timeout_s = 0``: asked once)."""
    deadline = time.monotonic() + timeout_s
    while True:
        value = probe()
        if value:
            return value
        if time.monotonic() >= deadline:
            return None
        time.sleep(min(poll_s, max(0.0, deadline - time.monotonic())))


def until(probe: Callable[[], T | None], timeout_s: float, what: object, poll_s: float = 0.05) -> T:
    """:func:`within`'s value; AssertionError naming ``what`` if none. ``what`` may be a callable,
    called only on failure (e.g. to show the last state or a log)."""
    value = within(probe, timeout_s, poll_s)
    if not value:
        raise AssertionError(f"not within {timeout_s} s: {what() if callable(what) else what}")
    return value
