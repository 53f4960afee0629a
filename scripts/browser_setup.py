"""Install what the browser tests need: Chromium and its WebDriver from the system's packages.

Run by the browser tests' session fixture (``system_browser`` in tests/support_browser.py) on a
machine that lacks ``/usr/bin/chromium`` or ``/usr/bin/chromedriver``, or by hand: quick when
``chromium`` and ``chromedriver`` are already on PATH; otherwise installs the Debian packages
``chromium`` and ``chromium-driver`` with apt-get (as root, or through sudo) and fails loudly
(exit 1) when it cannot: the browser tests then fail, never skip.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys

PACKAGES = ("chromium", "chromium-driver")
BINARIES = ("chromium", "chromedriver")


def missing() -> list[str]:
    """The binaries of :data:`BINARIES` not on PATH."""
    return [name for name in BINARIES if shutil.which(name) is None]


def install() -> None:
    """apt-get update and install :data:`PACKAGES`; raises CalledProcessError or OSError."""
    sudo = [] if os.geteuid() == 0 else ["sudo", "-n"]
    env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
    subprocess.run([*sudo, "apt-get", "update", "-q"], check=True, env=env)
    subprocess.run([*sudo, "apt-get", "install", "-y", "-q", *PACKAGES], check=True, env=env)


def main() -> int:
    """Exit code 0 when both binaries are there (after installing them if needed)."""
    if not missing():
        return 0
    print(f"browser tests: installing {' '.join(PACKAGES)} (missing: {', '.join(missing())})", flush=True)
    try:
        install()
    except (OSError, subprocess.CalledProcessError) as exc:
        print(f"browser_setup: cannot install {' '.join(PACKAGES)}: {exc}", file=sys.stderr)
        return 1
    if missing():
        print(f"browser_setup: still missing after install: {', '.join(missing())}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
