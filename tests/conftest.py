"""Session set-up shared by the whole suite."""

from __future__ import annotations

import pytest


def pytest_collection_finish(session: pytest.Session) -> None:
    """Install the system browser once, before the first test, when a collected test needs it:
    outside any test, so the per-test timeout never cuts an apt-get install short. A failed
    install is reported by the ``system_browser`` fixture of every browser test (an error, never a
    skip), which tries once more."""
    if session.config.option.collectonly:
        return  # listing tests installs nothing
    if not any("system_browser" in getattr(item, "fixturenames", ()) for item in session.items):
        return
    from support_browser import ensure_browser  # selenium only when browser tests run

    try:
        ensure_browser()
    except pytest.fail.Exception as exc:
        session.config.get_terminal_writer().line(f"browser set-up failed before the tests: {exc}", red=True)
