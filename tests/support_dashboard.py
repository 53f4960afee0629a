"""The processes around a dashboard in tests and benches: ``tracecell dashboard`` on a free
loopback port, and a plain Zenoh router (``tracecell router``, no security) on another."""

from __future__ import annotations

import json
import os
import re
import select
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path
from typing import Any

from support_daemon import ROOT, free_port, terminate


class DashboardProcess:
    """``python -m cell.cli dashboard`` on a free loopback port; ``args`` are its options."""

    def __init__(self, folder: Path, *args: str) -> None:
        self.log = folder / "dashboard.log"
        env = {**os.environ, "PYTHONPATH": str(ROOT)}
        self._stderr = self.log.open("ab")
        self.process = subprocess.Popen(
            [sys.executable, "-m", "cell.cli", "dashboard", "--listen", "127.0.0.1:0", *args],
            cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=self._stderr,
        )
        try:
            self.url = self._wait_url(30.0)
        except BaseException:
            self.process.kill()  # never left running by a failed start
            self.process.wait(10)
            self._stderr.close()
            raise

    def _wait_url(self, timeout_s: float) -> str:
        """The URL the process prints once it serves."""
        assert self.process.stdout is not None
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            ready, _, _ = select.select([self.process.stdout], [], [], 0.2)
            if ready:
                line = self.process.stdout.readline().decode()
                found = re.search(r"(http://127\.0\.0\.1:\d+)/", line)
                if found:
                    return found.group(1)
            assert self.process.poll() is None, self.log.read_text()
        raise AssertionError(f"the dashboard did not come up: {self.log.read_text()}")

    def get(self, path: str) -> Any:
        """GET ``path`` as JSON."""
        with urllib.request.urlopen(self.url + path, timeout=10) as reply:
            return json.load(reply)

    def post(self, path: str, headers: dict[str, str], body: bytes = b"") -> tuple[int, Any]:
        """POST ``path``; (status, JSON body)."""
        request = urllib.request.Request(self.url + path, data=body, headers=headers, method="POST")
        try:
            with urllib.request.urlopen(request, timeout=30) as reply:
                return reply.status, json.load(reply)
        except urllib.error.HTTPError as exc:
            return exc.code, json.load(exc)

    def stop(self) -> int:
        """SIGTERM (kill after 10 s); the exit code."""
        code = terminate(self.process)
        self._stderr.close()
        return code


class PlainRouter:
    """A Zenoh router process (``tracecell router``) on a free loopback TCP port, no security."""

    def __init__(self, folder: Path) -> None:
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        config = folder / "router.json5"
        config.write_text(json.dumps({
            "mode": "router", "listen": {"endpoints": [self.endpoint]}, "connect": {"endpoints": []},
            "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        }))
        self.log = folder / "router.log"
        with self.log.open("ab") as log:
            self.process = subprocess.Popen(
                [sys.executable, "-m", "cell.cli", "router", "--config", str(config)],
                cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)}, stdout=log, stderr=subprocess.STDOUT,
            )

    def stop(self) -> int:
        """SIGTERM (kill after 10 s); the exit code."""
        return terminate(self.process)
