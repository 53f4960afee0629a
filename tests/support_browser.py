"""Helpers for the dashboard's browser tests: headless Chromium (the system's ``chromium`` and
``chromedriver``, installed by scripts/browser_setup.py) driven by Selenium, its console errors,
waiting on a page. A missing browser fails, never skips."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

from selenium import webdriver
from selenium.webdriver.chrome.service import Service
from support_daemon import ROOT

SCREENSHOTS = ROOT / "bench" / "results" / "dashboard"
CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"
T = TypeVar("T")


def chrome() -> webdriver.Chrome:
    """Headless system Chromium with its browser log kept (quit it)."""
    for path in (CHROMIUM, CHROMEDRIVER):
        assert Path(path).exists(), f"{path} is missing: run python scripts/browser_setup.py"
    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--window-size=1280,1100"):
        options.add_argument(arg)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)


def console_errors(driver: webdriver.Chrome) -> list[dict[str, Any]]:
    """The browser log's errors (SEVERE) since the last call."""
    return [entry for entry in driver.get_log("browser") if entry["level"] == "SEVERE"]


def until(probe: Callable[[], T | None], timeout_s: float, what: str, poll_s: float = 0.05) -> T:
    """``probe()``'s first truthy value within ``timeout_s``; AssertionError naming ``what`` if none."""
    deadline = time.monotonic() + timeout_s
    while True:
        value = probe()
        if value:
            return value
        assert time.monotonic() < deadline, f"not within {timeout_s} s: {what}"
        time.sleep(poll_s)
