"""``tracecell demo`` next to a running cell service: the demo's daemon is private (its own
port, cell id, simulated arm and state folder) and the service receives nothing.

The service is a real daemon as an installed one runs: the shipped zenoh.json5 (peer on
``tcp/127.0.0.1:7447``) and cell id ``cell1``. If another program already holds that port,
the service cannot start there; the tests then watch whatever answers on 7447 instead (nothing
of the demo may reach it), and still check the demo itself.
"""

from __future__ import annotations

import json
import re
import socket
import subprocess
import sys
import threading
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import zenoh

from support_daemon import KEYS, ROOT, Daemon

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
DEMO_TIMEOUT_S = 300


class Service:
    """The service on the default endpoint (None if the port is taken by another program), and
    a session on that endpoint recording every publication and liveliness token under
    ``tracecell/**``."""

    def __init__(self, daemon: Daemon | None) -> None:
        self.daemon = daemon
        config = zenoh.Config()
        config.insert_json5("mode", '"peer"')
        config.insert_json5("connect/endpoints", json.dumps([DEFAULT_ENDPOINT]))
        config.insert_json5("listen/endpoints", "[]")
        config.insert_json5("scouting/multicast/enabled", "false")
        self.session = zenoh.open(config)
        self.lock = threading.Lock()
        self.keys: list[str] = []
        self.docs: list[dict[str, Any]] = []
        self._subs = [
            self.session.declare_subscriber("tracecell/**", self._on_sample),
            self.session.liveliness().declare_subscriber("tracecell/**", self._on_token, history=True),
        ]

    def _on_sample(self, sample: zenoh.Sample) -> None:
        with self.lock:
            self.keys.append(str(sample.key_expr))
            try:
                self.docs.append(json.loads(sample.payload.to_string()))
            except ValueError:
                pass

    def _on_token(self, sample: zenoh.Sample) -> None:
        with self.lock:
            self.keys.append(str(sample.key_expr))

    def seen(self) -> tuple[list[str], list[dict[str, Any]]]:
        with self.lock:
            return list(self.keys), list(self.docs)

    def close(self) -> None:
        for sub in self._subs:
            sub.undeclare()
        self.session.close()


def _port_free(port: int) -> bool:
    with socket.socket() as probe:
        try:
            probe.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


@pytest.fixture(scope="module")
def service(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Service]:
    daemon = None
    if _port_free(7447):
        folder = tmp_path_factory.mktemp("service")
        daemon = Daemon(folder, endpoint=DEFAULT_ENDPOINT)
        toml = daemon.config.read_text()
        # the shipped zenoh.json5's endpoint and cell id, as an installed service has them
        daemon.config.write_text(re.sub(r'^listen = \[.*\]\n', "", toml, flags=re.M))
        daemon.start()
    else:
        warnings.warn(f"{DEFAULT_ENDPOINT} is taken by another program: the tests watch it instead of a service of their own")
    watcher = Service(daemon)
    try:
        yield watcher
    finally:
        watcher.close()
        if daemon is not None:
            assert daemon.stop() == 0, daemon.log.read_text()


def _demo(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "cell.cli", "demo", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=DEMO_TIMEOUT_S)


def _service_got_nothing(service: Service) -> None:
    keys, docs = service.seen()
    assert not [k for k in keys if "/demo-" in k], keys
    if service.daemon is None:
        return
    assert service.daemon.process is not None
    with service.daemon.client() as c:
        listed = c.list()
    assert listed["jobs"] == [] and not any(listed["counts"].values()), listed
    assert not [k for k in keys if k.startswith(f"{KEYS.root}/jobs/")], keys
    assert {d["instance"]["pid"] for d in docs if "instance" in d} <= {service.daemon.process.pid}


def test_demo_runs_its_own_job_to_done_and_the_service_receives_nothing(service: Service) -> None:
    done = _demo("--width-mm", "25", "--speed", "150")
    assert done.returncode == 0, (done.stdout, done.stderr)
    header = re.search(r"demo daemon: cell (demo-\d+), pid (\d+), tcp/127\.0\.0\.1:(\d+), simulated arm", done.stdout)
    assert header is not None, done.stdout
    assert int(header.group(3)) != 7447
    assert re.search(r"^job +\S+: done$", done.stdout, re.M), done.stdout
    sent = re.search(r"^execution +completed: (\d+) setpoints sent", done.stdout, re.M)
    assert sent is not None and int(sent.group(1)) > 0, done.stdout
    _service_got_nothing(service)
    if service.daemon is not None:
        assert service.daemon.alive()


def test_demo_whose_daemon_cannot_start_says_why_and_submits_nothing(service: Service) -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        failed = _demo("--listen", f"tcp/127.0.0.1:{taken.getsockname()[1]}")
    assert failed.returncode == 1, (failed.stdout, failed.stderr)
    assert "its daemon exited with status 1 before it was up" in failed.stderr, failed.stderr
    assert "Address already in use" in failed.stderr  # its log, printed
    assert "submitted" not in failed.stdout
    _service_got_nothing(service)


def test_summary_of_a_stream_that_ended_before_two_setpoints() -> None:
    """An interrupted job with no send intervals is summarised, not a TypeError."""
    from cell.cmd_demo import _summary

    info = {"id": "j", "state": "interrupted", "error": {"error": "shutting_down", "message": "SIGTERM"},
            "execution": {"reason": "shutting_down", "sent": 1, "started_at": 12.0,
                          "interval_p50_s": None, "interval_p99_s": None, "late_cycles": 0}}
    text = _summary(info, {"metrics": {}}, submitted_at=10.0)
    assert "1 setpoints sent, first at +2.00 s" in text
    assert "p50 n/a / p99 n/a" in text
