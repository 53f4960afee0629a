"""The dashboard's pieces that need no browser: its copy of the final states, the HTTP address
rules (loopback unless --allow-remote), and the pages shipped as package data."""

from __future__ import annotations

import subprocess
import sys
import tomllib
from fnmatch import fnmatch

import pytest
from support_daemon import ROOT

from cell.cmd_dashboard import is_loopback, parse_listen
from cell.dashboard.fleet import FINAL_STATES
from cell.dashboard.server import STATIC
from cell.jobs import FINAL_STATES as JOB_FINAL_STATES


def test_final_states_are_the_job_models() -> None:
    assert FINAL_STATES == {s.value for s in JOB_FINAL_STATES}


@pytest.mark.parametrize(("text", "expected"), [
    ("127.0.0.1:8080", ("127.0.0.1", 8080)), ("localhost:0", ("localhost", 0)), ("[::1]:9000", ("::1", 9000)),
    (":8081", ("127.0.0.1", 8081)), ("0.0.0.0:80", ("0.0.0.0", 80)),
])
def test_listen_addresses_parse(text: str, expected: tuple[str, int]) -> None:
    assert parse_listen(text) == expected


@pytest.mark.parametrize("text", ["8080", "127.0.0.1", "127.0.0.1:http", "127.0.0.1:70000"])
def test_bad_listen_addresses_are_refused(text: str) -> None:
    with pytest.raises(ValueError, match="HOST:PORT"):
        parse_listen(text)


@pytest.mark.parametrize(("host", "loopback"), [
    ("127.0.0.1", True), ("127.8.9.10", True), ("::1", True), ("localhost", True),
    ("0.0.0.0", False), ("192.0.2.7", False), ("::", False), ("cellpc.example", False),
])
def test_loopback_hosts(host: str, loopback: bool) -> None:
    assert is_loopback(host) is loopback


def test_a_non_loopback_address_needs_allow_remote() -> None:
    done = subprocess.run([sys.executable, "-m", "cell.cli", "dashboard", "--listen", "0.0.0.0:0"], cwd=ROOT, check=False,
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2, done
    assert "--allow-remote" in done.stderr and "reverse proxy" in done.stderr


def test_every_page_file_is_package_data() -> None:
    patterns = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]["cell.dashboard"]
    shipped = [p.relative_to(STATIC.parent).as_posix() for p in STATIC.iterdir()]
    assert {"static/fleet.html", "static/cell.html", "static/job.html", "static/kinematics.js"} <= set(shipped)
    assert [f for f in shipped if not any(fnmatch(f, pattern) for pattern in patterns)] == []
