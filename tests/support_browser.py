"""Helpers for the dashboard's browser tests: headless Chromium (the system's ``chromium`` and
``chromedriver``) driven by Selenium, its console errors. The session fixture
:func:`system_browser` installs the browser on a machine that lacks it (scripts/browser_setup.py);
a browser that cannot be installed is a test error, never a skip."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from selenium import webdriver
from selenium.webdriver.chrome.service import Service
from support_daemon import ROOT

SCREENSHOTS = ROOT / "bench" / "results" / "dashboard"
CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"
SETUP = ROOT / "scripts" / "browser_setup.py"


def ensure_browser(binaries: tuple[str, ...] = (CHROMIUM, CHROMEDRIVER), setup: Path = SETUP) -> None:
    """When any of ``binaries`` is missing, run the installer ``setup``; ``pytest.fail`` (in a
    fixture: a test error, never a skip) when it fails or the binaries are still missing."""
    if all(Path(path).exists() for path in binaries):
        return
    ran = subprocess.run([sys.executable, str(setup)], cwd=ROOT, capture_output=True, text=True, timeout=1800)
    if ran.returncode != 0:
        pytest.fail(f"{setup.name} could not install the browser (exit {ran.returncode}):\n{ran.stdout}{ran.stderr}")
    missing = [path for path in binaries if not Path(path).exists()]
    if missing:
        pytest.fail(f"{setup.name} ran, still missing: {', '.join(missing)}")


@pytest.fixture(scope="session")
def system_browser() -> None:
    """Chromium and chromedriver are there: when either is missing, scripts/browser_setup.py
    installs them (apt-get); its failure fails every browser test (an error, not a skip)."""
    ensure_browser()


def chrome() -> webdriver.Chrome:
    """Headless system Chromium with its browser log kept (quit it); the test uses :func:`system_browser`."""
    for path in (CHROMIUM, CHROMEDRIVER):
        assert Path(path).exists(), f"{path} is missing: the test must use the system_browser fixture"
    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--window-size=1280,1100"):
        options.add_argument(arg)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)


def console_errors(driver: webdriver.Chrome) -> list[dict[str, Any]]:
    """The browser log's errors (SEVERE) since the last call."""
    return [entry for entry in driver.get_log("browser") if entry["level"] == "SEVERE"]
