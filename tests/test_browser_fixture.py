"""The browser tests' set-up (tests/support_browser.py ``ensure_browser``): nothing runs when the
browser is there; otherwise the installer runs, and its failure, or binaries still missing after
it, fail (``pytest.fail``: in the session fixture a test error), never skip. Stand-in installers
and binary paths in a temporary folder: the real browser is left alone."""

from __future__ import annotations

from pathlib import Path

import pytest
from support_browser import ensure_browser


def installer(folder: Path, body: str) -> Path:
    """A Python script in ``folder`` with ``body``."""
    script = folder / "setup.py"
    script.write_text(body)
    return script


def test_present_binaries_run_no_installer(tmp_path: Path) -> None:
    binaries = (tmp_path / "chromium", tmp_path / "chromedriver")
    for b in binaries:
        b.touch()
    marker = tmp_path / "ran"
    ensure_browser(tuple(map(str, binaries)), installer(tmp_path, f"open({str(marker)!r}, 'w')\n"))
    assert not marker.exists()


def test_a_missing_binary_runs_the_installer(tmp_path: Path) -> None:
    binaries = (tmp_path / "chromium", tmp_path / "chromedriver")
    binaries[0].touch()
    ensure_browser(tuple(map(str, binaries)), installer(tmp_path, f"open({str(binaries[1])!r}, 'w')\n"))
    assert binaries[1].exists()


def test_a_failing_installer_fails_with_its_output(tmp_path: Path) -> None:
    setup = installer(tmp_path, "import sys\nprint('E: unable to locate package chromium', file=sys.stderr)\nsys.exit(1)\n")
    with pytest.raises(pytest.fail.Exception, match=r"(?s)exit 1.*unable to locate package chromium"):
        ensure_browser((str(tmp_path / "chromium"),), setup)


def test_binaries_still_missing_after_the_installer_fail(tmp_path: Path) -> None:
    with pytest.raises(pytest.fail.Exception, match="still missing: .*chromedriver"):
        ensure_browser((str(tmp_path / "chromedriver"),), installer(tmp_path, "pass\n"))


class _Session:
    """What ``pytest_collection_finish`` reads of a session: its items' fixture names, the
    collect-only option and the terminal writer."""

    def __init__(self, fixturenames: list[tuple[str, ...]], collect_only: bool = False) -> None:
        self.items = [type("Item", (), {"fixturenames": names})() for names in fixturenames]
        self.lines: list[str] = []
        writer = type("Writer", (), {"line": lambda _, text, **__: self.lines.append(text)})()
        self.config = type("Config", (), {"option": type("Option", (), {"collectonly": collect_only})(),
                                          "get_terminal_writer": lambda _: writer})()


@pytest.mark.parametrize(("names", "collect_only", "installs"), [
    ([("tmp_path",), ("system_browser", "tmp_path")], False, True),  # a browser test is collected
    ([("tmp_path",)], False, False),  # none is
    ([("system_browser",)], True, False),  # --collect-only installs nothing
])
def test_the_browser_is_installed_before_the_tests_only_when_one_needs_it(
        monkeypatch: pytest.MonkeyPatch, names: list[tuple[str, ...]], collect_only: bool, installs: bool) -> None:
    import conftest
    import support_browser

    calls: list[int] = []
    monkeypatch.setattr(support_browser, "ensure_browser", lambda: calls.append(1))
    conftest.pytest_collection_finish(_Session(names, collect_only))
    assert calls == ([1] if installs else [])


def test_a_failed_install_before_the_tests_is_reported_and_left_to_the_fixture(monkeypatch: pytest.MonkeyPatch) -> None:
    import conftest
    import support_browser

    def failing() -> None:
        pytest.fail("apt-get: no network")

    monkeypatch.setattr(support_browser, "ensure_browser", failing)
    session = _Session([("system_browser",)])
    conftest.pytest_collection_finish(session)  # does not raise: each browser test's fixture fails
    assert len(session.lines) == 1 and "apt-get: no network" in session.lines[0]
